"""The driver: turns a :class:`~sim.scene.Scene` into calls of the compiled phase loops."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from ..box import Box
from ..effects import ORDER
from ..errors import SimulationError
from ..scene import Scene
from .._start import honeycomb, voronoi
from ..tissue import Tissue
from . import kernels as K
from .compose import phase_kernel

__all__ = ["Arrays", "PhaseContext", "run", "initial_arrays", "MAXN"]

MAXN = K.MAXN             # capacity of a cell's vertex row
CHUNK = 5000              # steps per kernel call (progress granularity)
VORONOI_RELAX_STEPS = 500  # gentle elastic relaxation of a Voronoi start, at dt / 10
MAX_DISP = 0.5            # largest allowed vertex displacement per step, in sqrt(a0)


class Arrays:
    """The topology and geometry of a tissue as the kernels hold them (private).

    Parameters
    ----------
    pos : (V, 2) array
    cells : list of (n,) int arrays
        Every cell's counter-clockwise vertex loop.
    box : (2,) or (3,) array
        ``(Lx, Ly)`` or ``(Lx, Ly, xy)``.
    """

    def __init__(self, pos, cells, box):
        C = len(cells)
        V = len(pos)
        self.pos = np.ascontiguousarray(pos, dtype=np.float64).copy()
        self.box = Box.from_array(box).kernel_array()
        self.cv = np.full((C, MAXN), -1, dtype=np.int64)
        self.cn = np.zeros(C, dtype=np.int64)
        self.vc = np.full((V, 3), -1, dtype=np.int64)
        fill = np.zeros(V, dtype=np.int64)
        for c, idx in enumerate(cells):
            if len(idx) > MAXN:
                raise ValueError(f"cell {c} has {len(idx)} vertices; at most {MAXN} are supported")
            self.cv[c, :len(idx)] = idx
            self.cn[c] = len(idx)
            for v in idx:
                if fill[v] >= 3:
                    raise ValueError(f"vertex {v} belongs to more than three cells")
                self.vc[v, fill[v]] = c
                fill[v] += 1
        if np.any(fill != 3):
            raise ValueError("every vertex must belong to exactly three cells")
        self.counters = np.zeros(K.N_COUNTERS, dtype=np.int64)
        self.info = np.zeros(3, dtype=np.int64)

    @classmethod
    def from_tissue(cls, tissue: Tissue) -> "Arrays":
        return cls(tissue.vertices, tissue.cells(), tissue.box)

    @property
    def n_cells(self) -> int:
        return len(self.cn)

    def kernel_state(self, a0: np.ndarray, P0: np.ndarray) -> K.State:
        """The kernels' record over these arrays (shared, not copied) with work arrays."""
        C, V = self.n_cells, len(self.pos)
        return K.State(pos=self.pos, cv=self.cv, cn=self.cn, vc=self.vc, box=self.box, box_ref=self.box.copy(),
                       a0=a0, P0=P0, force=np.zeros((V, 2)), area=np.zeros(C), perim=np.zeros(C),
                       flags=np.zeros(C, dtype=np.uint8), counters=self.counters, info=self.info)

    def tissue(self, meta) -> Tissue:
        offs = np.zeros(len(self.cn) + 1, dtype=np.int64)
        np.cumsum(self.cn, out=offs[1:])
        flat = np.concatenate([self.cv[c, :self.cn[c]] for c in range(len(self.cn))])
        return Tissue(vertices=self.pos.copy(), cell_vertices=flat.astype(np.int64), cell_offsets=offs,
                      box=Box.from_array(self.box).to_array(), meta=meta)


def initial_arrays(scene: Scene, rng: np.random.Generator) -> Arrays:
    """The start of ``scene``: a honeycomb, or the Voronoi tessellation of random points."""
    if scene.start == "honeycomb":
        pos, cells, box = honeycomb(scene.n_cells, scene.a0)
    else:
        pos, cells, box = voronoi(scene.n_cells, rng, scene.a0)
    return Arrays(pos, cells, box)


@dataclass
class PhaseContext:
    """What an effect's Python-side methods see (``setup``, ``record``, ``end_phase`` ...).

    Attributes
    ----------
    scene : Scene
    rng : numpy.random.Generator
        The scene's random stream (kernel hooks draw from it too, in step order).
    a0, p0 : (C,) ndarray
        Every cell's target area and target shape index (tissue effects set them; a quench
        lowers ``p0``); the kernels' target perimeters are ``p0 * sqrt(a0)``.
    p0_nominal : float
        The tissue's nominal target shape index (the scene's ``p0``, lowered by a quench).
    run : dict
        Arrays effects keep for the whole run (e.g. the polarities).
    phase : Phase or None
        The current phase (None during setup).
    core : kernels.Core or None
        The current phase's constants.
    state : kernels.State or None
        The kernels' arrays.
    """

    scene: Scene
    rng: np.random.Generator
    a0: np.ndarray
    p0: np.ndarray
    p0_nominal: float
    run: dict = field(default_factory=dict)
    phase: Any = None
    core: Any = None
    state: Any = None

    @property
    def n_cells(self) -> int:
        return len(self.a0)

    def substream(self, name: str) -> np.random.Generator:
        """A random stream of its own for ``name`` (derived from the scene's seed), so that drawing
        a tissue property never shifts the scene's main stream."""
        salt = int.from_bytes(name.encode()[:16].ljust(16, b"\0"), "little")
        return np.random.default_rng(np.random.SeedSequence([self.scene.seed, salt]))


def _message(code, info, scene, zeta):
    dt = scene.dt
    c = int(info[2])
    if code == K.NONFINITE:
        return f"non-finite vertex positions or energy (is dt={dt} too large?)"
    if code == K.INVERTED:
        return f"cell {c} inverted (area <= 0)"
    if code == K.STEP_TOO_LARGE:
        return (f"a vertex moved more than {MAX_DISP} cell lengths in one step: dt={dt} is too "
                f"large for these forces (zeta={zeta}); try dt <= {min(0.01, dt / 10):g}"
                + (" or weaker motility/noise, or p0 and stretch within the model's range"
                   if dt <= 0.01 else ""))
    if code == K.UNREPAIRABLE:
        return f"cell {c} self-intersects and could not be untangled by T1 transitions"
    if code == K.TOO_MANY_REPAIRS:
        return (f"too many edge crossings to repair in one step (dt={dt} too large or motility "
                f"too strong?)")
    if code == K.ENERGY_BLOWUP:
        return f"energy blew up (is dt={dt} too large?)"
    return f"kernel failure code {code}"


def _check(st: Arrays, scene: Scene, phase: str, zeta: float, step: int | None = None) -> None:
    code = int(st.info[0])
    if code:
        raise SimulationError(_message(code, st.info, scene, zeta),
                              step=int(st.info[1]) if step is None else step, phase=phase, scene=scene.name)


def _active(effects) -> tuple:
    """The active effects, in step order."""
    return tuple(sorted((e for e in effects if e.active), key=lambda e: ORDER[type(e)]))


def run(scene: Scene, progress: Callable[[int, int, str], None] | None = None, *,
        state: Arrays | None = None, repair: bool = True, every: int = 0,
        on_frame: Callable[[Arrays, int, dict], None] | None = None) -> tuple[Arrays, dict]:
    """Run every phase of ``scene``; returns the final arrays and summary numbers.

    ``state`` continues from given arrays (no start is drawn, no Voronoi relaxation).
    ``repair=False`` (diagnostics only, e.g. to count the crossings an unrepaired run
    accumulates) switches off crossing detection, repair and the inverted-cell check; such
    a state must not be written as a tissue. With ``every > 0``, ``on_frame(arrays, step, counts)``
    is called at step 0 and after every ``every`` steps (the steps run exactly as without it).
    """
    rng = np.random.default_rng(scene.seed)
    fresh = state is None
    if fresh:
        state = initial_arrays(scene, rng)
    C = state.n_cells
    ctx = PhaseContext(scene=scene, rng=rng, a0=np.full(C, scene.a0), p0=np.full(C, scene.p0),
                       p0_nominal=scene.p0)
    tissue_effects = _active(scene.tissue)
    for eff in tissue_effects:
        eff.initial_targets(ctx)
    phase_effects = [(ph, _active(scene.tissue + ph.effects)) for ph in scene.phases]
    kinds_used = {type(e): e for ph, effs in phase_effects if ph.steps > 0 for e in effs}
    for cls in sorted(kinds_used, key=ORDER.get):
        kinds_used[cls].setup(ctx)
    e_limit = 1e4 * C * (scene.ka * float(np.mean(ctx.a0)) ** 2 + scene.kp * scene.p0 ** 2 * float(np.mean(ctx.a0)))
    max_repairs = max(16, C // 8) if repair else -1
    max_disp = MAX_DISP * math.sqrt(scene.a0)
    P0 = ctx.p0 * np.sqrt(ctx.a0)
    s = state.kernel_state(ctx.a0, P0)
    ctx.state = s

    def core(dt, zeta):
        return K.Core(dt=float(dt), zeta=float(zeta), ka=scene.ka, kp=scene.kp, t1_threshold=scene.t1_threshold,
                      t1_length=scene.t1_length, max_disp=max_disp, e_limit=e_limit, max_repairs=max_repairs)

    start_relax = 0
    if scene.start == "voronoi" and fresh:
        # random Voronoi cells have edges much shorter than dt * |F|: relax them gently
        # (purely elastic, dt / 10, zeta = 1) before the protocol starts
        phase_kernel(())(s, core(0.1 * scene.dt, 1.0), 0, VORONOI_RELAX_STEPS, rng)
        _check(state, scene, "voronoi_relax", 1.0)
        start_relax = VORONOI_RELAX_STEPS
    total = scene.total_steps
    done = 0
    energy = float("nan")

    def counts() -> dict:
        return {"n_t1": int(state.counters[K.C_T1]), "n_crossing_repairs": int(state.counters[K.C_REPAIR])}

    if every and on_frame is not None:
        on_frame(state, 0, counts())
    for phase, effects in phase_effects:
        if phase.steps == 0:
            continue
        ctx.phase = phase
        ctx.core = core(scene.dt, phase.zeta)
        s.box_ref[:] = s.box
        s.P0[:] = ctx.p0 * np.sqrt(ctx.a0)
        kernel = phase_kernel(tuple(type(e) for e in effects))
        records = tuple(e.record(ctx) for e in effects)
        t0 = 0
        while t0 < phase.steps:
            n = min(CHUNK, phase.steps - t0)
            if every:
                n = min(n, every - done % every)  # chunks end on frames (same steps either way)
            energy = kernel(s, ctx.core, t0, n, rng, *records)
            _check(state, scene, phase.name, phase.zeta)
            t0 += n
            done += n
            if progress is not None:
                progress(done, total, phase.name)
            if every and on_frame is not None and done % every == 0:
                on_frame(state, done, counts())
        for eff in effects:
            eff.end_phase(ctx)
    s.P0[:] = ctx.p0 * np.sqrt(ctx.a0)
    last = core(scene.dt, scene.phases[-1].zeta if scene.phases else 1.0)
    energy = K.finalize(s, last)
    _check(state, scene, "final", last.zeta, step=total)
    if not np.all(np.isfinite(state.pos)):
        raise SimulationError("non-finite vertex positions", step=total, phase="final", scene=scene.name)
    summary = {"energy": float(energy), "p0_final": float(ctx.p0_nominal),
               "n_t1": int(state.counters[K.C_T1]), "n_t1_refused": int(state.counters[K.C_T1_REFUSED]),
               "n_crossing_repairs": int(state.counters[K.C_REPAIR]),
               "n_repair_steps": int(state.counters[K.C_REPAIR_STEPS]), "start_relax_steps": start_relax}
    return state, summary
