"""Speed of the vertex-model simulator (sim), against a minimal reference kernel in the same run.

    python benchmarks/bench_sim.py            # table; --json prints one JSON line
                                              # writes benchmarks/results/sim/bench_sim.json

What is timed (N = 256, p0 = 3.9, on a prepared tissue, after warm-up, process CPU time of the
single-threaded kernels, the best of ``--repeat`` interleaved runs):

* ``us_per_step``: sim's elastic step with T1 detection and crossing checks on;
* ``us_per_step_reference``: a minimal forces-plus-Euler kernel written below (per cell: minimum
  image, area, perimeter, forces; then ``pos += dt F``, wrapped) with no T1s and no checks, on a
  copy of the same tissue: the floor a plain implementation reaches;
* ``step_over_reference``: their ratio (1.0: the checks and T1s cost nothing);
* ``us_per_step_old`` / ``new_over_old``: the 0.1/0.2 simulator (the cell-by-cell kernel) side by
  side, when its frozen copy is importable (``--old PATH``, default ``/work/notes/simref``);
* ``us_per_step_motility``, ``us_per_step_relax_in_scene`` and ``elastic_over_relax_ratio`` (the
  motility-free phase of a scene that also has motility costs what a pure elastic step does);
* ``protocol_s``: one full static scene (preparation + stretch, 11 000 steps).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

import sim
from sim.engine.run import Arrays, run
from sim.jit import njit
from sim.scene import Phase, Scene

#: process CPU time: the kernels are single-threaded, and on a shared, oversubscribed machine
#: CPU time is a far steadier measure of the cost of a step than wall time
CLOCK = time.process_time
OUT = Path(__file__).resolve().parent / "results" / "sim"


@njit(cache=True)
def reference_steps(pos, cv, cn, box, a0, P0, dt, steps, force):
    """Minimal vertex model: per-cell forces of ``E = Σ (A - a0)² + (P - P0)²`` and Euler steps.

    No T1s, no crossing or inversion checks, no effects, a rectangular box: what a plain,
    competently written implementation of the model costs per step (the benchmark's yardstick).
    Each cell computes its edges (minimum image, length, unit vector) once, then its forces."""
    Lx = box[0]
    Ly = box[1]
    maxn = cv.shape[1]
    dx = np.empty(maxn)
    dy = np.empty(maxn)
    ux = np.empty(maxn)
    uy = np.empty(maxn)
    for t in range(steps):
        force[:, :] = 0.0
        for c in range(cn.shape[0]):
            n = cn[c]
            A2 = 0.0
            P = 0.0
            X = 0.0
            Y = 0.0
            for k in range(n):
                a = cv[c, k]
                b = cv[c, k + 1] if k + 1 < n else cv[c, 0]
                ex = pos[b, 0] - pos[a, 0]
                ey = pos[b, 1] - pos[a, 1]
                if ex > 0.5 * Lx:
                    ex -= Lx
                elif ex < -0.5 * Lx:
                    ex += Lx
                if ey > 0.5 * Ly:
                    ey -= Ly
                elif ey < -0.5 * Ly:
                    ey += Ly
                ln = np.sqrt(ex * ex + ey * ey)
                dx[k] = ex
                dy[k] = ey
                ux[k] = ex / ln
                uy[k] = ey / ln
                P += ln
                A2 += X * ey - Y * ex
                X += ex
                Y += ey
            ca = 0.5 * A2 - a0[c]
            cp = 2.0 * (P - P0[c])
            km = n - 1
            for k in range(n):
                v = cv[c, k]
                force[v, 0] -= ca * (dy[k] + dy[km]) + cp * (ux[km] - ux[k])
                force[v, 1] -= -ca * (dx[k] + dx[km]) + cp * (uy[km] - uy[k])
                km = k
        for v in range(pos.shape[0]):
            x = pos[v, 0] + dt * force[v, 0]
            y = pos[v, 1] + dt * force[v, 1]
            pos[v, 0] = x - Lx if x >= Lx else (x + Lx if x < 0.0 else x)
            pos[v, 1] = y - Ly if y >= Ly else (y + Ly if y < 0.0 else y)


def _prepared(n=256, p0=3.9, seed=1):
    state, _ = run(sim.scenes.none(p0=p0, seed=seed, n_cells=n))
    return state


def _copy(state):
    return Arrays(state.pos, state.tissue({}).cells(), state.box)


def time_phase(state, phase: Phase, p0=3.9, n=256) -> float:
    """CPU seconds per step of ``phase`` run on a copy of ``state``."""
    scene = Scene(name="bench", p0=p0, n_cells=n, phases=(phase,))
    st = _copy(state)
    t0 = CLOCK()
    run(scene, state=st)
    return (CLOCK() - t0) / phase.steps


def time_reference(state, steps, p0=3.9) -> float:
    """CPU seconds per step of :func:`reference_steps` on a copy of ``state``."""
    st = _copy(state)
    C = st.n_cells
    force = np.zeros_like(st.pos)
    t0 = CLOCK()
    reference_steps(st.pos, st.cv, st.cn, st.box, np.ones(C), np.full(C, p0), 0.01, steps, force)
    return (CLOCK() - t0) / steps


def time_old(old_path: str, steps: int, n=256, p0=3.9):
    """CPU seconds per elastic step of the frozen 0.1 simulator, or None when it is absent."""
    if not old_path or not (Path(old_path) / "sim_old").is_dir():
        return None
    sys.path.insert(0, old_path)
    import sim_old
    from sim_old import _engine as E_old

    base, _ = E_old.run(sim_old.scenes.none(p0=p0, seed=1, n_cells=n))
    scene = sim_old.Scene(name="b", p0=p0, n_cells=n, phases=(sim_old.Phase("x", steps, 1.0, ()),))

    def once():
        st = E_old.State(base.pos.copy(), base.tissue({}).cells(), base.box.copy())
        t0 = CLOCK()
        E_old.run(scene, state=st)
        return (CLOCK() - t0) / steps

    return once


def time_relax_in_scene(n=256, p0=3.9, steps=20000) -> float:
    """CPU seconds per step of the motility-free phase of a scene that also has a motility phase."""
    scene = sim.scenes.none(p0=p0, seed=1, n_cells=n, prep_motility_steps=500, prep_relax_steps=steps)
    marks = []
    sim.simulate(scene, progress=lambda d, t, ph: marks.append((CLOCK(), d, ph)))
    relax = [m for m in marks if m[2] == "prep_relax"]
    first = [m for m in marks if m[2] == "prep_motility"][-1]
    return (relax[-1][0] - first[0]) / (relax[-1][1] - first[1])


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON line")
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--old", default="/work/notes/simref", help="folder holding the frozen sim_old package")
    ap.add_argument("--no-write", action="store_true", help="do not write benchmarks/results/sim/bench_sim.json")
    args = ap.parse_args(argv)

    state = _prepared()                                      # also warms up (compiles/loads)
    time_phase(state, Phase("warm", 200, 1.0, (sim.Motility(0.5, 1.0),)))
    time_reference(state, 10)
    old = time_old(args.old, args.steps)
    if old is not None:
        old()
    cases = {
        "step": lambda: time_phase(state, Phase("elastic", args.steps, 1.0)),
        "reference": lambda: time_reference(state, args.steps),
        "motility": lambda: time_phase(state, Phase("motility", args.steps, 1.0, (sim.Motility(0.5, 1.0),))),
        "relax": lambda: time_relax_in_scene(steps=args.steps),
    }
    if old is not None:
        cases["old"] = old
    best = {k: float("inf") for k in cases}
    for r in range(args.repeat):  # interleaved, so that load changes hit every case alike
        for k in (list(cases) if r % 2 == 0 else list(cases)[::-1]):
            best[k] = min(best[k], cases[k]())
    scene = sim.scenes.static(p0=3.9, e=0.2, seed=1)
    sim.simulate(scene)
    protocol = min(_timed(lambda: sim.simulate(scene)) for _ in range(args.repeat))
    us = {k: v * 1e6 for k, v in best.items()}
    out = {
        "us_per_step": round(us["step"], 3),
        "us_per_step_reference": round(us["reference"], 3),
        "step_over_reference": round(us["step"] / us["reference"], 3),
        "us_per_step_old": round(us["old"], 3) if "old" in us else None,
        "new_over_old": round(us["step"] / us["old"], 3) if "old" in us else None,
        "us_per_step_motility": round(us["motility"], 3),
        "us_per_step_relax_in_scene": round(us["relax"], 3),
        "elastic_over_relax_ratio": round(us["step"] / us["relax"], 3),
        "protocol_s": round(protocol, 4),
        "protocol_steps": scene.total_steps,
        "n_cells": 256, "p0": 3.9, "t1_checks": True, "steps": args.steps, "repeat": args.repeat,
        "clock": "process_time", "load_avg_1min": round(os.getloadavg()[0], 2),
        "cpu_count": os.cpu_count(), "machine": platform.machine(),
        "sim_version": sim.__version__,
    }
    if not args.no_write:
        OUT.mkdir(parents=True, exist_ok=True)
        (OUT / "bench_sim.json").write_text(json.dumps(out) + "\n")
    if args.json:
        print(json.dumps(out))
    else:
        for k, v in out.items():
            print(f"{k:>28}: {v}")
    return out


def _timed(fn) -> float:
    t0 = CLOCK()
    fn()
    return CLOCK() - t0


if __name__ == "__main__":
    main()
