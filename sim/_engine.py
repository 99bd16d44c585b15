"""Driver: turns a :class:`~sim.scene.Scene` into kernel calls (imports numba)."""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from . import _kernels as K
from ._start import honeycomb, voronoi
from .errors import SimulationError
from .scene import Scene
from .tissue import Tissue

MAXN = 32                 # capacity of a cell's vertex row
CHUNK = 5000              # steps per kernel call (progress granularity)
VORONOI_RELAX_STEPS = 500  # gentle elastic relaxation of a Voronoi start, at dt / 10
MAX_DISP = 0.5            # largest allowed vertex displacement per step, in sqrt(a0)


class State:
    """Mutable arrays of a running simulation (private)."""

    def __init__(self, pos, cells, box):
        C = len(cells)
        V = len(pos)
        self.pos = np.ascontiguousarray(pos, dtype=np.float64)
        self.box = np.ascontiguousarray(box, dtype=np.float64).copy()
        self.cv = np.full((C, MAXN), -1, dtype=np.int64)
        self.cn = np.zeros(C, dtype=np.int64)
        self.vc = np.full((V, 3), -1, dtype=np.int64)
        fill = np.zeros(V, dtype=np.int64)
        for c, idx in enumerate(cells):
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

    def tissue(self, meta) -> Tissue:
        offs = np.zeros(len(self.cn) + 1, dtype=np.int64)
        np.cumsum(self.cn, out=offs[1:])
        flat = np.concatenate([self.cv[c, :self.cn[c]] for c in range(len(self.cn))])
        return Tissue(vertices=self.pos.copy(), cell_vertices=flat.astype(np.int64),
                      cell_offsets=offs, box=self.box.copy(), meta=meta)


def initial_state(scene: Scene, rng: np.random.Generator) -> State:
    if scene.start == "honeycomb":
        pos, cells, box = honeycomb(scene.n_cells, scene.a0)
    else:
        pos, cells, box = voronoi(scene.n_cells, rng, scene.a0)
    return State(pos, cells, box)


def _message(code, info, scene, phase):
    dt = scene.dt
    c = int(info[2])
    if code == K.NONFINITE:
        return f"non-finite vertex positions or energy (is dt={dt} too large?)"
    if code == K.INVERTED:
        return f"cell {c} inverted (area <= 0)"
    if code == K.STEP_TOO_LARGE:
        return (f"a vertex moved more than {MAX_DISP} cell lengths in one step: dt={dt} is too "
                f"large for these forces (zeta={phase.zeta}); try dt <= {min(0.01, dt / 10):g}"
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


def run(scene: Scene, progress: Callable[[int, int, str], None] | None = None,
        *, state: State | None = None, repair: bool = True) -> tuple[State, dict]:
    """Run every phase of ``scene``; returns the final state and summary numbers.

    ``repair=False`` (diagnostics only, e.g. to count the crossings an unrepaired run
    accumulates) switches off crossing detection, repair and the inverted-cell check; such
    a state must not be written as a tissue."""
    rng = np.random.default_rng(scene.seed)
    fresh = state is None
    if fresh:
        state = initial_state(scene, rng)
    C = len(state.cn)
    if scene.has_motility:
        theta = rng.uniform(0.0, 2.0 * np.pi, C)
        pol = np.ascontiguousarray(np.stack([np.cos(theta), np.sin(theta)], axis=1))
    else:
        pol = np.zeros((C, 2))
    e_limit = 1e4 * C * (scene.ka * scene.a0 ** 2 + scene.kp * scene.p0 ** 2 * scene.a0)
    max_repairs = max(16, C // 8) if repair else -1
    max_disp = MAX_DISP * math.sqrt(scene.a0)
    total = scene.total_steps
    start_relax = 0
    if scene.start == "voronoi" and fresh:
        # random Voronoi cells have edges much shorter than dt * |F|: relax them gently
        # (purely elastic, dt / 10, zeta = 1) before the protocol starts
        K.run_elastic(state.pos, state.cv, state.cn, state.vc, state.box, state.box.copy(), 0,
                      VORONOI_RELAX_STEPS, 0.1 * scene.dt, 1.0, scene.ka, scene.kp, scene.a0,
                      scene.p0, scene.p0, 0, 0, 0.0, 1, scene.t1_threshold, scene.t1_length,
                      max_disp, e_limit, max_repairs, state.counters, state.info)
        if int(state.info[0]):
            raise SimulationError(_message(int(state.info[0]), state.info, scene, _NoPhase),
                                  step=int(state.info[1]), phase="voronoi_relax",
                                  scene=scene.name)
        start_relax = VORONOI_RELAX_STEPS
    done = 0
    p0_cur = scene.p0
    energy = float("nan")
    for phase in scene.phases:
        skind, se, sper = 0, 0.0, 1
        st = phase.effect("static_stretch")
        cy = phase.effect("cyclic_stretch")
        if st is not None:
            skind, se, sper = 1, st.e, st.ramp_steps
        elif cy is not None:
            skind, se, sper = 2, cy.e, cy.period_steps
        q = phase.effect("quench")
        p0a, p0b, p0r = (p0_cur, q.p0_final, q.ramp_steps) if q is not None else (p0_cur, p0_cur, 0)
        mot = phase.effect("motility")
        noi = phase.effect("noise")
        box_ref = state.box.copy()
        common = (scene.dt, phase.zeta, scene.ka, scene.kp, scene.a0, p0a, p0b, p0r,
                  skind, se, sper, scene.t1_threshold, scene.t1_length, max_disp, e_limit,
                  max_repairs, state.counters, state.info)
        t0 = 0
        while t0 < phase.steps:
            n = min(CHUNK, phase.steps - t0)
            if phase.is_active:
                energy = K.run_active(state.pos, state.cv, state.cn, state.vc, state.box,
                                      box_ref, t0, n, *common, rng, pol,
                                      mot.v0 if mot is not None else 0.0,
                                      mot.dr if mot is not None else 0.0,
                                      noi.temperature if noi is not None else 0.0)
            else:
                energy = K.run_elastic(state.pos, state.cv, state.cn, state.vc, state.box,
                                       box_ref, t0, n, *common)
            code = int(state.info[0])
            if code:
                raise SimulationError(_message(code, state.info, scene, phase),
                                      step=int(state.info[1]), phase=phase.name,
                                      scene=scene.name)
            t0 += n
            done += n
            if progress is not None:
                progress(done, total, phase.name)
        p0_cur = K.p0_at(phase.steps, p0a, p0b, p0r)
    energy = K.finalize(state.pos, state.cv, state.cn, state.vc, state.box, scene.ka, scene.kp,
                        scene.a0, p0_cur * math.sqrt(scene.a0), scene.t1_threshold,
                        scene.t1_length, state.counters, state.info, max_repairs)
    code = int(state.info[0])
    if code:
        raise SimulationError(_message(code, state.info, scene, scene.phases[-1] if scene.phases
                                       else _NoPhase), step=total, phase="final", scene=scene.name)
    if not np.all(np.isfinite(state.pos)):
        raise SimulationError("non-finite vertex positions", step=total, phase="final",
                              scene=scene.name)
    summary = {"energy": float(energy), "p0_final": float(p0_cur),
               "n_t1": int(state.counters[K.C_T1]),
               "n_t1_refused": int(state.counters[K.C_T1_REFUSED]),
               "n_crossing_repairs": int(state.counters[K.C_REPAIR]),
               "n_repair_steps": int(state.counters[K.C_REPAIR_STEPS]),
               "start_relax_steps": start_relax}
    return state, summary


class _NoPhase:
    zeta = float("nan")
