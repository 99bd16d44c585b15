"""The driver: turns a :class:`~sim.scene.Scene` into calls of the compiled phase loops."""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from ..box import Box
from ..effects import ORDER
from ..effects.base import Effect
from ..errors import SimulationError
from ..scene import Scene
from .._start import honeycomb, voronoi
from ..tissue import Tissue
from . import kernels as K
from .compose import phase_kernel

__all__ = ["Arrays", "PhaseContext", "Checkpoint", "run", "prepare", "initial_arrays", "MAXN"]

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

    @classmethod
    def from_kernel_arrays(cls, pos, cv, cn, vc, box, counters) -> "Arrays":
        """Arrays over the kernels' own arrays (taken as they are, not checked or copied)."""
        self = cls.__new__(cls)
        self.pos, self.cv, self.cn, self.vc, self.box, self.counters = pos, cv, cn, vc, box, counters
        self.info = np.zeros(3, dtype=np.int64)
        return self

    @property
    def n_cells(self) -> int:
        return len(self.cn)

    def kernel_state(self, a0: np.ndarray, P0: np.ndarray, tables: tuple | None = None) -> K.State:
        """The kernels' record over these arrays (shared, not copied) with work arrays; the
        half-edge ``tables`` ``(ea, eb, hc, ch)`` are built from the loops unless given."""
        return K.make_state(self.pos, self.cv, self.cn, self.vc, self.box, a0, P0, self.counters, self.info,
                            tables=tables)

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


@dataclass(frozen=True)
class Checkpoint:
    """A run stopped between two phases: everything the rest of the run needs to continue exactly
    as if it had never stopped (made by :func:`prepare`, continued by :func:`run` ``start=``).

    Several runs may continue from one checkpoint (each gets its own copy): the branches of a
    preparation shared by scenes that differ only in later phases.

    Attributes
    ----------
    scene : Scene
        The scene the checkpoint was run with.
    phase : int
        Index of the next phase to run (phases ``[:phase]`` are done).
    done : int
        Steps run so far.
    arrays : dict of ndarray
        Topology and geometry (``pos``, ``cv``, ``cn``, ``vc``, ``box``, ``counters``) and the
        half-edge tables (``ea``, ``eb``, ``hc``, ``ch``: their edge order fixes the order forces are
        summed in, so a continuation needs them as they were, not rebuilt).
    a0, p0 : ndarray
        Every cell's current targets; ``p0_nominal`` the nominal target shape index.
    effects_run : dict
        What the effects keep for the whole run (polarities ...), copied.
    rng_state : dict
        The random stream's state (``numpy.random.PCG64``).
    start_relax : int
        Steps of the Voronoi start's relaxation (0 for a honeycomb).
    """

    scene: Scene
    phase: int
    done: int
    arrays: dict
    a0: np.ndarray
    p0: np.ndarray
    p0_nominal: float
    effects_run: dict
    rng_state: dict
    start_relax: int = 0

    def compatible(self, scene: Scene) -> str | None:
        """Why ``scene`` cannot continue from this checkpoint (None when it can).

        It can when it has the same constants, ``p0``, seed and tissue effects, the same first
        ``phase`` phases, and the same instances of every effect that draws or allocates at the
        start of a run (:meth:`~sim.effects.base.Effect.setup`), which ran before the first phase."""
        mine, theirs = self.scene.physics(), scene.physics()
        for key in sorted(set(mine) | set(theirs)):
            # ``e`` is the recorded nominal value: what is simulated at e is in the phases' effects
            if key not in ("phases", "e") and mine.get(key) != theirs.get(key):
                return f"its {key} differs ({theirs.get(key)!r}, the checkpoint's {mine.get(key)!r})"
        if len(theirs["phases"]) < self.phase or theirs["phases"][:self.phase] != mine["phases"][:self.phase]:
            return f"its first {self.phase} phase(s) differ from the checkpoint's"
        if _setup_effects(self.scene) != _setup_effects(scene):
            return "an effect that is set up at the start of the run (e.g. motility) differs"
        return None


def _setup_effects(scene: Scene) -> dict:
    """``{kind: parameters}`` of the effects whose ``setup`` does something, as :func:`run` uses them."""
    used = _kinds_used([(ph, _active(scene.tissue + ph.effects)) for ph in scene.phases])
    return {cls.kind: eff.to_dict() for cls, eff in used.items() if cls.setup is not Effect.setup}


def _kinds_used(phase_effects) -> dict:
    """The effect instance whose ``setup`` runs, per class (the last phase's, as it always was)."""
    return {type(e): e for ph, effs in phase_effects if ph.steps > 0 for e in effs}


def _copied(value):
    """Deep copy of what effects keep for a run (arrays, tuples and dicts of them)."""
    if isinstance(value, np.ndarray):
        return value.copy()
    if isinstance(value, tuple):
        return tuple(_copied(v) for v in value)
    if isinstance(value, list):
        return [_copied(v) for v in value]
    if isinstance(value, dict):
        return {k: _copied(v) for k, v in value.items()}
    return copy.deepcopy(value)


class _Run:
    """One run of a scene, phase by phase (the machinery of :func:`run` and :func:`prepare`)."""

    def __init__(self, scene: Scene, *, state: Arrays | None, repair: bool, start: Checkpoint | None):
        self.scene = scene
        self.repair = repair
        self.phase_effects = [(ph, _active(scene.tissue + ph.effects)) for ph in scene.phases]
        self.stopped = False
        if start is not None:
            why = start.compatible(scene)
            if why is not None:
                raise ValueError(f"scene {scene.name!r} cannot continue from this checkpoint: {why}")
            self._restore(start)
        else:
            self._fresh(state)

    def _limits(self) -> None:
        """The safety limits of the kernels (from the targets: call once they are set)."""
        scene, C = self.scene, len(self.ctx.a0)
        mean_a0 = float(np.mean(self.ctx.a0))
        self.e_limit = 1e4 * C * (scene.ka * mean_a0 ** 2 + scene.kp * scene.p0 ** 2 * mean_a0)
        self.max_repairs = max(16, C // 8) if self.repair else -1
        self.max_disp = MAX_DISP * math.sqrt(scene.a0)

    def _fresh(self, state: Arrays | None) -> None:
        scene = self.scene
        rng = np.random.default_rng(scene.seed)
        drawn = state is None
        if drawn:
            state = initial_arrays(scene, rng)
        C = state.n_cells
        ctx = PhaseContext(scene=scene, rng=rng, a0=np.full(C, scene.a0), p0=np.full(C, scene.p0),
                           p0_nominal=scene.p0)
        for eff in _active(scene.tissue):
            eff.initial_targets(ctx)
        used = _kinds_used(self.phase_effects)
        for cls in sorted(used, key=ORDER.get):
            used[cls].setup(ctx)
        self.state, self.ctx, self.rng = state, ctx, rng
        self._limits()
        self.s = state.kernel_state(ctx.a0, ctx.p0 * np.sqrt(ctx.a0))
        ctx.state = self.s
        self.next_phase, self.done, self.start_relax = 0, 0, 0
        if scene.start == "voronoi" and drawn:
            # random Voronoi cells have edges much shorter than dt * |F|: relax them gently
            # (purely elastic, dt / 10, zeta = 1) before the protocol starts
            phase_kernel(())(self.s, self.core(0.1 * scene.dt, 1.0), 0, VORONOI_RELAX_STEPS, rng)
            _check(state, scene, "voronoi_relax", 1.0)
            self.start_relax = VORONOI_RELAX_STEPS

    def _restore(self, cp: Checkpoint) -> None:
        a = {k: v.copy() for k, v in cp.arrays.items()}
        state = Arrays.from_kernel_arrays(a["pos"], a["cv"], a["cn"], a["vc"], a["box"], a["counters"])
        rng = np.random.Generator(np.random.PCG64())
        rng.bit_generator.state = copy.deepcopy(cp.rng_state)
        ctx = PhaseContext(scene=self.scene, rng=rng, a0=cp.a0.copy(), p0=cp.p0.copy(), p0_nominal=cp.p0_nominal,
                           run=_copied(cp.effects_run))
        self.state, self.ctx, self.rng = state, ctx, rng
        self._limits()
        self.s = state.kernel_state(ctx.a0, ctx.p0 * np.sqrt(ctx.a0), tables=(a["ea"], a["eb"], a["hc"], a["ch"]))
        ctx.state = self.s
        self.next_phase, self.done, self.start_relax = cp.phase, cp.done, cp.start_relax

    def core(self, dt: float, zeta: float) -> K.Core:
        scene = self.scene
        return K.Core(dt=float(dt), zeta=float(zeta), ka=scene.ka, kp=scene.kp, t1_threshold=scene.t1_threshold,
                      t1_length=scene.t1_length, max_disp=self.max_disp, e_limit=self.e_limit,
                      max_repairs=self.max_repairs)

    def counts(self) -> dict:
        return {"n_t1": int(self.state.counters[K.C_T1]),
                "n_crossing_repairs": int(self.state.counters[K.C_REPAIR])}

    def phases(self, until: int, progress, every: int, on_frame, origin: int = 0) -> None:
        """Run phases ``[next_phase, until)``, with frames at steps ``origin + k every``; an
        ``on_frame`` that returns True stops the run."""
        scene, ctx, s = self.scene, self.ctx, self.s
        total = scene.total_steps
        framed = bool(every) and on_frame is not None
        if framed and self.done == origin and (origin > 0 or self.next_phase == 0):
            if on_frame(self.state, self.done, self.counts()):
                self.stopped = True
                return
        while self.next_phase < until:
            phase, effects = self.phase_effects[self.next_phase]
            self.next_phase += 1
            if phase.steps == 0:
                continue
            ctx.phase = phase
            ctx.core = self.core(scene.dt, phase.zeta)
            s.box_ref[:] = s.box
            s.P0[:] = ctx.p0 * np.sqrt(ctx.a0)
            kernel = phase_kernel(tuple(type(e) for e in effects))
            records = tuple(e.record(ctx) for e in effects)
            t0 = 0
            while t0 < phase.steps:
                n = min(CHUNK, phase.steps - t0)
                if framed:  # chunks end on frames (the steps are the same either way)
                    n = min(n, origin - self.done if self.done < origin else every - (self.done - origin) % every)
                kernel(s, ctx.core, t0, n, self.rng, *records)
                _check(self.state, scene, phase.name, phase.zeta)
                t0 += n
                self.done += n
                if progress is not None:
                    progress(self.done, total, phase.name)
                if framed and self.done > origin and (self.done - origin) % every == 0:
                    if on_frame(self.state, self.done, self.counts()):
                        self.stopped = True
                        break
            for eff in effects:
                eff.end_phase(ctx)
            if self.stopped:
                return

    def checkpoint(self) -> Checkpoint:
        st, s = self.state, self.s
        arrays = {"pos": st.pos, "cv": st.cv, "cn": st.cn, "vc": st.vc, "box": st.box, "counters": st.counters,
                  "ea": s.ea, "eb": s.eb, "hc": s.hc, "ch": s.ch}
        return Checkpoint(scene=self.scene, phase=self.next_phase, done=self.done,
                          arrays={k: v.copy() for k, v in arrays.items()}, a0=self.ctx.a0.copy(),
                          p0=self.ctx.p0.copy(), p0_nominal=float(self.ctx.p0_nominal),
                          effects_run=_copied(self.ctx.run), rng_state=copy.deepcopy(self.rng.bit_generator.state),
                          start_relax=self.start_relax)

    def finish(self) -> tuple[Arrays, dict]:
        scene, s, ctx, state = self.scene, self.s, self.ctx, self.state
        s.P0[:] = ctx.p0 * np.sqrt(ctx.a0)
        last_phase = self.phase_effects[self.next_phase - 1][0] if self.next_phase else None
        last = self.core(scene.dt, last_phase.zeta if last_phase is not None else 1.0)
        energy = K.finalize(s, last)
        _check(state, scene, "final", last.zeta, step=self.done)
        if not np.all(np.isfinite(state.pos)):
            raise SimulationError("non-finite vertex positions", step=self.done, phase="final", scene=scene.name)
        summary = {"energy": float(energy), "p0_final": float(ctx.p0_nominal),
                   "n_t1": int(state.counters[K.C_T1]), "n_t1_refused": int(state.counters[K.C_T1_REFUSED]),
                   "n_crossing_repairs": int(state.counters[K.C_REPAIR]),
                   "n_repair_steps": int(state.counters[K.C_REPAIR_STEPS]), "start_relax_steps": self.start_relax,
                   "steps_run": self.done, "stopped_early": self.stopped}
        return state, summary


def run(scene: Scene, progress: Callable[[int, int, str], None] | None = None, *,
        state: Arrays | None = None, repair: bool = True, every: int = 0,
        on_frame: Callable[[Arrays, int, dict], bool | None] | None = None, origin: int = 0,
        start: Checkpoint | None = None) -> tuple[Arrays, dict]:
    """Run every phase of ``scene``; returns the final arrays and summary numbers.

    ``state`` continues from given arrays (no start is drawn, no Voronoi relaxation).
    ``start`` continues from a :class:`Checkpoint` of :func:`prepare` instead: the phases it ran
    are skipped, and the rest runs exactly as in an uninterrupted run of ``scene`` (ValueError if
    ``scene`` does not share the checkpoint's start, see :meth:`Checkpoint.compatible`).
    ``repair=False`` (diagnostics only, e.g. to count the crossings an unrepaired run
    accumulates) switches off crossing detection, repair and the inverted-cell check; such
    a state must not be written as a tissue. With ``every > 0``, ``on_frame(arrays, step, counts)``
    is called at step ``origin`` (default 0) and after every ``every`` steps from there (the steps
    run exactly as without it; ``step`` counts from the start of the run);
    when it returns True the run stops there: the rest of that phase and the later phases are
    skipped, the state is finalised as at the end, and the summary's ``steps_run`` says how far
    it went (``stopped_early`` True).
    """
    if state is not None and start is not None:
        raise ValueError("give a state or a checkpoint to start from, not both")
    r = _Run(scene, state=state, repair=repair, start=start)
    if every and origin < r.done:
        raise ValueError(f"frames from step {origin} cannot be had from a checkpoint at step {r.done}")
    r.phases(len(scene.phases), progress, every, on_frame, origin)
    return r.finish()


def prepare(scene: Scene, phases: int | None = None,
            progress: Callable[[int, int, str], None] | None = None) -> Checkpoint:
    """Run the first ``phases`` phases of ``scene`` (default: all but the last) and return a
    :class:`Checkpoint` from which :func:`run` continues (``start=``) any scene that shares them.

    Nothing is finalised: the checkpoint holds the state between two steps, as the run had it.
    """
    n = len(scene.phases) - 1 if phases is None else int(phases)
    if not 0 <= n <= len(scene.phases):
        raise ValueError(f"phases must be between 0 and {len(scene.phases)}, got {phases!r}")
    r = _Run(scene, state=None, repair=True, start=None)
    r.phases(n, progress, 0, None)
    return r.checkpoint()
