"""Rigidity of a simulated tissue: its linear shear modulus and its T1 rate under weak motility.

**Shear modulus** (:func:`shear_modulus`), the standard protocol of Bi et al. (2015) and Merkel et
al. (2019): minimise the energy at fixed box (FIRE, :mod:`sim.engine.minimize`; T1s as in the
simulator), apply a small affine simple shear ``±γ`` to the box and every vertex (``x += γ y``,
box tilt ``xy += γ Ly``), minimise again at the fixed sheared box (a T1 there is a plastic
event, counted; linear response has none), and read the shear stress ``σ_xy = (1/V) dE/dγ``
from the virial. Then

    G = [σ_xy(+γ) − σ_xy(−γ)] / (2γ)

(the prestress ``σ_xy(0)`` cancels), reported in units of ``K_A A0`` (mean ``a0``). Two
independent numbers come with it: ``G_energy``, the second difference of the relaxed energies
``[E(+γ) + E(−γ) − 2 E(0)] / (V γ²)``, and ``G_affine``, the modulus of the affine shear without
relaxation (analytic; an upper bound on ``G``). An ordered honeycomb has the closed form
:func:`honeycomb_shear_modulus`. Relaxations stop on the force (``ftol``) or at zero energy; a
saddle (energy falling under the shear) is relaxed again from below; a fluid whose T1s flicker
at the threshold is finished at fixed topology (``docs/rigidity.md``).

**T1 rate** (:func:`t1_rate`): the tissue is run for a while with weak self-propulsion (no
stretch, ζ = 1); the rate is the number of T1 transitions (and the crossing repairs, which are
T1s an edge skipped within one step) per cell per unit time.

**Which state.** A library tissue is measured in the state its cells *feel* at the end of the
protocol (:func:`felt_state`): a static stretch is held (the tissue is used as simulated); a
cyclic stretch ends unstretched but is felt as the static stretch ``sqrt(1 + e)`` (the tissue is
scaled to it); a quench's lowered targets are used. :func:`library_columns` also measures the
*same tissue with the protocol undone* (:func:`unstretched_state`: scaled back to the unstretched
box, targets at the scene's ``p0``), the reference for ``shear_modulus_rel``.

Examples
--------
>>> import sim
>>> from sim.rigidity import honeycomb_shear_modulus, shear_modulus
>>> t = sim.simulate(sim.scenes.none(p0=3.5, n_cells=16, prep_motility_steps=0, prep_relax_steps=0))
>>> r = shear_modulus(t, 3.5)
>>> round(r.G, 5), round(honeycomb_shear_modulus(3.5), 5)
(0.41397, 0.41397)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .box import Box
from .errors import SimulationError
from .scene import Scene
from .tissue import Tissue

__all__ = ["ShearModulus", "T1Rate", "relax", "shear_modulus", "t1_rate", "honeycomb_shear_modulus",
           "felt_state", "unstretched_state", "library_columns", "P_HONEYCOMB", "FLUID_G"]

#: shape index of the regular hexagon, sqrt(8 sqrt 3)
P_HONEYCOMB = math.sqrt(8.0 * math.sqrt(3.0))
#: below this G (units K_A A0) a tissue counts as fluid: ``shear_modulus_rel`` is undefined there
FLUID_G = 1e-4
#: force tolerance of :func:`library_columns` (G to about 1e-5 K_A A0; :func:`shear_modulus` defaults to 1e-9)
LIBRARY_FTOL = 1e-8
#: FIRE iterations per relaxation in :func:`library_columns` (the unstretched reference gets fewer: it
#: only serves ``shear_modulus_rel``)
LIBRARY_MAX_ITER = 50_000
LIBRARY_MAX_ITER_UNSTRETCHED = 20_000
#: defaults of the T1-rate probe
PROBE_V0 = 0.1
PROBE_DR = 1.0
PROBE_STEPS = 2000

#: energy per cell (units K_A A0²) below which a relaxed tissue counts as a zero-energy state
ZERO_ENERGY = 1e-14
_MAX_STEP = 0.05
#: shortest edge (units sqrt(a0)) a relaxation finished at fixed topology may leave
_MIN_EDGE = 1e-4
C_T1 = 0  # sim.engine.kernels.C_T1 (kept here so that importing this module does not load numba)
#: a relaxation that runs out of iterations is accepted when its largest force is below this many ftol
_ACCEPT = 1000.0
#: a negative energy second difference below -_SADDLE K_A A0 means the relaxed state was a saddle
_SADDLE = 1e-4
#: restarts allowed from below a saddle
_ATTEMPTS = 4
_FIRE_MESSAGES = {1: "did not converge (raise max_iter or ftol)", 2: "a cell inverted",
                  3: "non-finite energy"}


@dataclass(frozen=True)
class ShearModulus:
    """Result of :func:`shear_modulus` (moduli and stresses in units of ``K_A A0``).

    Attributes
    ----------
    G : float
        Relaxed linear shear modulus from the virial stress at ``±strain`` (for a zero-energy
        tissue, whose cells reach their targets at either shear, the energy second difference:
        below ``2 ZERO_ENERGY / strain²`` ≈ 2·10⁻⁷, i.e. floppy).
    G_energy : float
        The same from the second difference of the relaxed energies (a check on ``G``).
    G_affine : float
        Modulus of the affine shear of the relaxed tissue, without relaxation (``>= G``).
    stress_xy : float
        Residual shear stress of the relaxed tissue (prestress, removed by ``±strain``).
    pressure : float
        ``-(σ_xx + σ_yy)/2`` of the relaxed tissue.
    energy : float
        Relaxed energy per cell (units ``K_A A0²``).
    strain : float
        The shear ``γ`` used.
    n_t1 : int
        T1 transitions during the first relaxation (and during any restart: a relaxed state that
        turns out to be a saddle, whose energy falls under the shear, is relaxed again from the
        lower sheared state).
    n_t1_sheared : int
        T1 transitions during the two sheared relaxations (plastic events; 0 in linear response,
        which is what ``G`` assumes).
    iterations : int
        FIRE iterations in all three relaxations.
    max_force : float
        Largest residual vertex force after the three relaxations.
    tissue : Tissue
        The relaxed (unsheared) tissue.
    """

    G: float
    G_energy: float
    G_affine: float
    stress_xy: float
    pressure: float
    energy: float
    strain: float
    n_t1: int
    n_t1_sheared: int
    iterations: int
    max_force: float
    tissue: Tissue


@dataclass(frozen=True)
class T1Rate:
    """Result of :func:`t1_rate`.

    Attributes
    ----------
    rate : float
        Topological changes (T1s + crossing repairs) per cell per unit time.
    n_t1, n_repairs : int
        T1 transitions and crossing repairs during the probe.
    time : float
        Duration of the probe (``steps * dt``, ζ = 1).
    n_cells : int
    """

    rate: float
    n_t1: int
    n_repairs: int
    time: float
    n_cells: int


def _per_cell(value, C: int, name: str) -> np.ndarray:
    v = np.asarray(value, dtype=np.float64)
    if v.ndim > 1 or (v.ndim == 1 and len(v) != C):
        raise ValueError(f"{name} must be a number or one value per cell ({C}), got shape {v.shape}")
    v = np.ascontiguousarray(np.broadcast_to(v, (C,)).copy())
    if not np.all(np.isfinite(v)) or np.any(v <= 0):
        raise ValueError(f"{name} must be positive and finite")
    return v


def _check_modulus(name, v, *, positive=True):
    if isinstance(v, bool) or not isinstance(v, (int, float, np.floating)) or not math.isfinite(v) or \
            (v <= 0 if positive else v < 0):
        raise ValueError(f"{name} must be a {'positive' if positive else 'non-negative'} number, got {v!r}")
    return float(v)


def _relax(st, ka, kp, a0v, P0v, *, ftol, max_iter, t1_threshold, t1_length, what):
    from .engine import minimize as M

    out = np.zeros(4)
    # a vertex moves at most half the T1 threshold per iteration, so an edge that is longer than
    # the threshold cannot pass through zero before the T1 check sees it
    max_step = 0.5 * t1_threshold if t1_threshold > 0 else _MAX_STEP
    e_stop = ZERO_ENERGY * len(a0v) * ka * float(np.mean(a0v)) ** 2
    try:
        M.fire(st.kernel_state(a0v, P0v), ka, kp, float(ftol), int(max_iter),
               0.02, 0.2, float(min(max_step, _MAX_STEP)), float(t1_threshold), float(t1_length), e_stop, out)
    except ZeroDivisionError:  # numba's float division: an edge of exactly zero length
        raise SimulationError("energy minimisation: an edge collapsed to zero length (keep T1s on: "
                              "t1_threshold > 0)", phase=what) from None
    code = int(out[3])
    if code == 1 and out[1] < _ACCEPT * ftol:
        code = 0  # slow (near the rigidity transition) but close: accepted, max_force says how close
    if code == 1 and t1_threshold > 0 and st.counters[C_T1] > len(a0v) // 2:
        # T1s flickering at the threshold (a fluid whose edges wander through it): finish at fixed
        # topology, and keep the result only if no edge collapsed and no cell tangled
        code = _finish_fixed_topology(st, ka, kp, a0v, P0v, ftol, max_iter, e_stop, out)
    if code:
        raise SimulationError(f"energy minimisation {_FIRE_MESSAGES.get(code, f'failed ({code})')} "
                              f"after {int(out[2])} iterations (largest force {out[1]:.3g})", phase=what)
    return float(out[0]), float(out[1]), int(out[2])


def _finish_fixed_topology(st, ka, kp, a0v, P0v, ftol, max_iter, e_stop, out) -> int:
    from .engine import kernels as K
    from .engine import minimize as M

    pos, box = st.pos.copy(), st.box.copy()
    try:
        M.fire(st.kernel_state(a0v, P0v), ka, kp, float(ftol), int(max_iter), 0.02, 0.2,
               _MAX_STEP, 0.0, 0.0, e_stop, out)
    except ZeroDivisionError:
        out[3] = 1
    ok = int(out[3]) == 0 or out[1] < _ACCEPT * ftol
    if ok and (M.min_edge_length(st.pos, st.cv, st.cn, st.box) < _MIN_EDGE * np.sqrt(np.mean(a0v))
               or K.count_self_intersecting(st.pos, st.cv, st.cn, st.box) > 0):
        ok = False
    if not ok:
        st.pos[:] = pos
        st.box[:] = box
        out[3] = 1
        return 1
    return 0


def _stress(st, ka, kp, a0v, P0v) -> np.ndarray:
    from .engine import minimize as M

    out = np.zeros(4)
    M.stress(st.pos, st.cv, st.cn, st.box, ka, kp, a0v, P0v, out)
    return out


def relax(tissue: Tissue, p0, *, ka: float = 1.0, kp: float = 1.0, a0=1.0, ftol: float = 1e-9,
          max_iter: int = 100_000, t1_threshold: float = 0.01, t1_length: float = 0.02) -> tuple[Tissue, float, float]:
    """Minimise the energy of ``tissue`` at its own box (FIRE; T1s as in the simulator).

    Parameters are those of :func:`shear_modulus`.

    Returns
    -------
    tissue : Tissue
        The relaxed tissue.
    energy : float
        Its energy (units ``K_A A0²``, not per cell).
    max_force : float
        Largest residual vertex force.
    """
    from .engine.run import Arrays

    if not isinstance(tissue, Tissue):
        raise TypeError(f"relax() needs a sim.Tissue, got {type(tissue).__name__}")
    ka = _check_modulus("ka", ka)
    kp = _check_modulus("kp", kp, positive=False)
    C = tissue.n_cells
    a0v = _per_cell(a0, C, "a0")
    P0v = np.ascontiguousarray(_per_cell(p0, C, "p0") * np.sqrt(a0v))
    st = Arrays.from_tissue(tissue)
    e, f, _ = _relax(st, ka, kp, a0v, P0v, ftol=ftol, max_iter=max_iter, t1_threshold=t1_threshold,
                     t1_length=t1_length, what="relax")
    return st.tissue(dict(tissue.meta)), e, f


def shear_modulus(tissue: Tissue, p0, *, ka: float = 1.0, kp: float = 1.0, a0=1.0, strain: float = 3e-4,
                  ftol: float = 1e-9, max_iter: int = 100_000, t1_threshold: float = 0.01,
                  t1_length: float = 0.02) -> ShearModulus:
    """Linear shear modulus of ``tissue`` relaxed at its own box (see the module docstring).

    Parameters
    ----------
    tissue : Tissue
        A periodic tissue (any state: it is relaxed first).
    p0 : float or (C,) array
        Target shape index, one for all cells or one per cell (``P0 = p0 sqrt(a0)``).
    ka, kp : float, optional
        Area and perimeter moduli (``ka > 0``: the result is in units of ``ka * mean(a0)``).
    a0 : float or (C,) array, optional
        Target areas.
    strain : float, optional
        Simple shear ``γ`` applied in both directions (default 3e-4: linear response, and large enough that
        the residual forces of the relaxations do not matter).
    ftol : float, optional
        Convergence: largest vertex force (units ``K_A A0^{3/2}``).
    max_iter : int, optional
        FIRE iterations allowed per relaxation; one that runs out with its largest force below
        ``1000 ftol`` is accepted (this happens close to the rigidity transition, where the
        relaxation is slow; ``max_force`` reports it).
    t1_threshold, t1_length : float, optional
        T1 rule of the relaxations (the simulator's: an edge shorter than the threshold flips);
        ``t1_threshold=0`` keeps the topology fixed, at the risk of edges collapsing in a fluid.
        T1s in the sheared relaxations are plastic events, counted in ``n_t1_sheared``.

    Returns
    -------
    ShearModulus

    Raises
    ------
    ValueError
        On bad parameters.
    SimulationError
        If a relaxation does not converge (largest force above ``1000 ftol``) or a cell inverts.
    """
    from .engine.run import Arrays
    from .engine import minimize as M

    if not isinstance(tissue, Tissue):
        raise TypeError(f"shear_modulus() needs a sim.Tissue, got {type(tissue).__name__}")
    ka = _check_modulus("ka", ka)
    kp = _check_modulus("kp", kp, positive=False)
    strain = _check_modulus("strain", strain)
    if strain > 0.05:
        raise ValueError(f"strain must be small (linear response), got {strain}; use <= 0.05")
    C = tissue.n_cells
    a0v = _per_cell(a0, C, "a0")
    P0v = np.ascontiguousarray(_per_cell(p0, C, "p0") * np.sqrt(a0v))
    st = Arrays.from_tissue(tissue)
    V = float(st.box[0] * st.box[1])
    unit = ka * float(np.mean(a0v))
    fmax, its, n_t1 = 0.0, 0, 0
    for attempt in range(_ATTEMPTS):
        n_plastic = 0
        st.counters[:] = 0
        e0, f0, it0 = _relax(st, ka, kp, a0v, P0v, ftol=ftol, max_iter=max_iter, t1_threshold=t1_threshold,
                             t1_length=t1_length, what="relax")
        n_t1 += int(st.counters[0])
        s0 = _stress(st, ka, kp, a0v, P0v)
        relaxed = st.tissue(dict(tissue.meta))
        sig, en, sheared = {}, {}, {}
        fmax, its = max(fmax, f0), its + it0
        for sign in (1, -1):
            sh = Arrays.from_tissue(relaxed)
            M.affine_shear(sh.pos, sh.box, sign * strain)
            e, f, it = _relax(sh, ka, kp, a0v, P0v, ftol=ftol, max_iter=max_iter, t1_threshold=t1_threshold,
                              t1_length=t1_length, what=f"relax at strain {sign * strain:+g}")
            n_plastic += int(sh.counters[0])
            sig[sign] = _stress(sh, ka, kp, a0v, P0v)[2]
            en[sign] = e
            sheared[sign] = sh
            fmax = max(fmax, f)
            its += it
        G = (sig[1] - sig[-1]) / (2.0 * strain * V)
        G_e = (en[1] + en[-1] - 2.0 * e0) / (strain * strain * V)
        e_zero = ZERO_ENERGY * C * ka * float(np.mean(a0v)) ** 2
        if max(e0, en[1], en[-1]) <= e_zero:
            # cells reach their targets at either shear: floppy. The relaxations stopped on the
            # energy, where stresses are only ~sqrt(energy); the energy difference bounds G instead
            G = G_e
        if G_e >= -_SADDLE * unit:
            break
        # the relaxed state was a saddle (e.g. a perfect honeycomb above P_hex): the shear found
        # a way down; start again from the lower sheared minimum, sheared back
        low = min(en, key=en.get)
        st = sheared[low]
        M.affine_shear(st.pos, st.box, -low * strain)
        st.box[2] = relaxed.space.xy  # exactly the box the tissue came with
    else:
        raise SimulationError(f"no minimum found in {_ATTEMPTS} attempts: the energy keeps falling under "
                              f"shear (second difference {G_e / unit:.3g} K_A A0)", phase="relax")
    return ShearModulus(G=float(G / unit), G_energy=float(G_e / unit), G_affine=float(s0[3] / V / unit),
                        stress_xy=float(s0[2] / V / unit), pressure=float(-0.5 * (s0[0] + s0[1]) / V / unit),
                        energy=e0 / C, strain=strain, n_t1=n_t1, n_t1_sheared=n_plastic, iterations=its,
                        max_force=fmax, tissue=relaxed)


def honeycomb_shear_modulus(p0: float, *, ka: float = 1.0, kp: float = 1.0) -> float:
    """Shear modulus of the regular honeycomb at unit cell area, in units of ``K_A A0``.

    All cells stay congruent under a homogeneous strain, so only the perimeter changes: the
    relaxed (Fermat-point) perimeter of a sheared hexagon is ``P_hex (1 + γ²/8 + O(γ⁴))``, hence
    ``G = kp P_hex (P_hex − P0) / (2 A0)`` for ``p0 < P_hex = sqrt(8 sqrt 3)`` (the line-tension
    network result ``G = T / (2 sqrt 3 l)`` of Staple et al. 2010 with junction tension
    ``T = 4 kp (P − P0)`` and side ``l``), and 0 for ``p0 >= P_hex`` (the honeycomb is then not a
    minimum; cells reach ``P = P0`` by deforming).

    Parameters
    ----------
    p0 : float
        Target shape index.
    ka, kp : float, optional
        Moduli (the result is ``G / (ka A0)``).

    Returns
    -------
    float
    """
    ka = _check_modulus("ka", ka)
    kp = _check_modulus("kp", kp, positive=False)
    if p0 >= P_HONEYCOMB:
        return 0.0
    return kp * P_HONEYCOMB * (P_HONEYCOMB - float(p0)) / 2.0 / ka


# ---------------------------------------------------------------------------------- states
def _targets(scene: Scene, n_cells: int, *, final: bool) -> tuple[np.ndarray, np.ndarray]:
    """Every cell's (a0, p0) at the start of the protocol (after the tissue effects) or, with
    ``final``, at its end (after what each phase leaves behind, e.g. a quench's lowered p0)."""
    from .engine.run import PhaseContext, _active

    rng = np.random.default_rng(scene.seed)
    ctx = PhaseContext(scene=scene, rng=rng, a0=np.full(n_cells, scene.a0), p0=np.full(n_cells, scene.p0),
                       p0_nominal=scene.p0)
    for eff in _active(scene.tissue):
        eff.initial_targets(ctx)
    if final:
        for phase in scene.phases:
            if phase.steps == 0:
                continue
            ctx.phase = phase
            for eff in _active(scene.tissue + phase.effects):
                eff.end_phase(ctx)
    return ctx.a0.copy(), ctx.p0.copy()


def _scaled(tissue: Tissue, f: float) -> Tissue:
    if abs(f - 1.0) < 1e-12:
        return tissue
    box = Box.from_array(tissue.box)
    new = Box(box.lx * f, box.ly * f, box.xy * f)
    return Tissue(vertices=new.wrap(tissue.vertices * f), cell_vertices=tissue.cell_vertices,
                  cell_offsets=tissue.cell_offsets, box=new.to_array(), meta=dict(tissue.meta))


def _geometric_stretch(tissue: Tissue, a0: np.ndarray) -> float:
    """Linear stretch of the tissue's geometry: sqrt(box area / sum of target areas)."""
    return math.sqrt(Box.from_array(tissue.box).area / float(np.sum(a0)))


def felt_state(tissue: Tissue, scene: Scene) -> tuple[Tissue, np.ndarray, np.ndarray]:
    """The tissue in the state its cells feel at the end of ``scene``, with its targets.

    The geometry is scaled so that its linear stretch (``sqrt(box area / Σ a0)``) is the stretch
    the cells feel at measurement (``Scene.meaning``: a held static stretch ``1 + e``; ``sqrt(1 + e)``
    for a cyclic stretch, whose tissue ends unstretched; 1 for a quench), and the targets are
    those at the end of the protocol (a quench's lowered ``p0``).

    Returns
    -------
    tissue : Tissue
    a0, p0 : (C,) ndarray
        Every cell's target area and target shape index.
    """
    a0, p0 = _targets(scene, tissue.n_cells, final=True)
    felt = scene.meaning().felt
    return _scaled(tissue, felt / _geometric_stretch(tissue, a0)), a0, p0


def unstretched_state(tissue: Tissue, scene: Scene) -> tuple[Tissue, np.ndarray, np.ndarray]:
    """The same tissue with the protocol undone: scaled to the unstretched box (``Σ a0``), targets
    as at the start of the protocol (the scene's ``p0``, before any quench).

    Returns
    -------
    tissue : Tissue
    a0, p0 : (C,) ndarray
    """
    a0, p0 = _targets(scene, tissue.n_cells, final=False)
    return _scaled(tissue, 1.0 / _geometric_stretch(tissue, a0)), a0, p0


# ---------------------------------------------------------------------------------- T1 rate
def t1_rate(tissue: Tissue, scene: Scene, *, v0: float = PROBE_V0, dr: float = PROBE_DR,
            steps: int = PROBE_STEPS, seed: int | None = None, state: str = "felt") -> T1Rate:
    """T1 transitions per cell per unit time of ``tissue`` under weak self-propulsion.

    The tissue (in its :func:`felt_state`, or as given with ``state="as_is"`` and the scene's
    initial targets) runs ``steps`` steps of the scene's time step at ζ = 1 with motility
    ``v0``, ``dr`` (random initial polarities) and nothing else: no stretch, the box fixed.

    Parameters
    ----------
    tissue : Tissue
    scene : Scene
        The scene that made it (model constants, T1 rule and targets).
    v0, dr : float, optional
        Self-propulsion speed and rotational diffusion of the probe (default 0.1, 1: weak; the
        preparation uses 0.5).
    steps : int, optional
        Length of the probe (default 2 000 steps = 20 time units at dt = 0.01).
    seed : int, optional
        Seed of the polarities (default: the scene's seed).
    state : {"felt", "as_is"}

    Returns
    -------
    T1Rate
    """
    from .effects.motility import Motility, MotilityParams
    from .engine import kernels as K
    from .engine.compose import phase_kernel
    from .engine.run import MAX_DISP, Arrays, _message

    if state not in ("felt", "as_is"):
        raise ValueError(f"state must be 'felt' or 'as_is', got {state!r}")
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
        raise ValueError(f"steps must be a positive whole number, got {steps!r}")
    _check_modulus("v0", v0, positive=False)
    _check_modulus("dr", dr, positive=False)
    if state == "felt":
        t, a0, p0 = felt_state(tissue, scene)
    else:
        t = tissue
        a0, p0 = _targets(scene, tissue.n_cells, final=False)
    st = Arrays.from_tissue(t)
    C = st.n_cells
    s = st.kernel_state(np.ascontiguousarray(a0), np.ascontiguousarray(p0 * np.sqrt(a0)))
    rng = np.random.default_rng(scene.seed if seed is None else seed)
    theta = rng.uniform(0.0, 2.0 * np.pi, C)
    pol = np.ascontiguousarray(np.stack([np.cos(theta), np.sin(theta)], axis=1))
    rec = MotilityParams(pol=pol, third=float(v0) / 3.0, sth=float(np.sqrt(2.0 * dr * scene.dt)), dr=float(dr))
    e_limit = 1e4 * C * (scene.ka * float(np.mean(a0)) ** 2 + scene.kp * float(np.max(p0)) ** 2 * float(np.mean(a0)))
    core = K.Core(dt=float(scene.dt), zeta=1.0, ka=scene.ka, kp=scene.kp, t1_threshold=scene.t1_threshold,
                  t1_length=scene.t1_length, max_disp=MAX_DISP * math.sqrt(float(np.mean(a0))), e_limit=e_limit,
                  max_repairs=max(16, C // 8))
    kernel = phase_kernel((Motility,) if v0 > 0 else ())
    records = (rec,) if v0 > 0 else ()
    kernel(s, core, 0, int(steps), rng, *records)
    if st.info[0]:
        raise SimulationError(_message(int(st.info[0]), st.info, scene, 1.0), step=int(st.info[1]),
                              phase="t1_probe", scene=scene.name)
    n_t1 = int(st.counters[K.C_T1])
    n_rep = int(st.counters[K.C_REPAIR])
    time = steps * scene.dt
    return T1Rate(rate=(n_t1 + n_rep) / (C * time), n_t1=n_t1, n_repairs=n_rep, time=time, n_cells=C)


# ---------------------------------------------------------------------------------- library
def library_columns(tissue: Tissue, scene: Scene) -> dict:
    """The rigidity columns of one library row.

    Returns
    -------
    dict
        ``shear_modulus``: G of the tissue in its :func:`felt_state`, units ``K_A A0``;
        ``shear_modulus_unstretched``: G of the same tissue with the protocol undone
        (:func:`unstretched_state`); ``shear_modulus_rel``: their ratio, NaN where the undone
        tissue is fluid (``G < FLUID_G``: stretch made a fluid solid, no finite ratio);
        ``t1_rate``: :func:`t1_rate` in the felt state (per cell per unit time).
        A measurement that fails (relaxation not converged, probe unstable) gives NaN and its
        reason in ``rigidity_error`` (empty when all went well). Relaxations use
        ``ftol = LIBRARY_FTOL`` (1e-8) and at most ``LIBRARY_MAX_ITER`` (50 000) FIRE iterations
        (20 000 for the unstretched reference).
    """
    out = {"shear_modulus": float("nan"), "shear_modulus_unstretched": float("nan"),
           "shear_modulus_rel": float("nan"), "t1_rate": float("nan"), "rigidity_error": ""}
    errors = []
    # ftol 1e-8 (not 1e-9): G to ~1e-5 K_A A0, at half the cost close to the transition
    kw = dict(ka=scene.ka, kp=scene.kp, t1_threshold=scene.t1_threshold, t1_length=scene.t1_length, ftol=LIBRARY_FTOL,
              max_iter=LIBRARY_MAX_ITER)
    t, a0, p0 = felt_state(tissue, scene)
    tu, a0u, p0u = unstretched_state(tissue, scene)
    try:
        out["shear_modulus"] = shear_modulus(t, p0, a0=a0, **kw).G
    except SimulationError as exc:
        errors.append(f"G: {exc}")
    same = (abs(_geometric_stretch(t, a0) - _geometric_stretch(tu, a0u)) < 1e-12 and np.array_equal(a0, a0u)
            and np.array_equal(p0, p0u))
    if same:  # the protocol left nothing to undo (no stretch felt, no quench)
        out["shear_modulus_unstretched"] = out["shear_modulus"]
    else:
        try:
            out["shear_modulus_unstretched"] = shear_modulus(tu, p0u, a0=a0u,
                                                             **dict(kw, max_iter=LIBRARY_MAX_ITER_UNSTRETCHED)).G
        except SimulationError as exc:
            errors.append(f"G unstretched: {exc}")
    g, g0 = out["shear_modulus"], out["shear_modulus_unstretched"]
    if math.isfinite(g) and math.isfinite(g0) and g0 >= FLUID_G:
        out["shear_modulus_rel"] = g / g0
    try:
        out["t1_rate"] = t1_rate(tissue, scene).rate
    except SimulationError as exc:
        errors.append(f"T1 rate: {exc}")
    out["rigidity_error"] = "; ".join(errors)
    return out
