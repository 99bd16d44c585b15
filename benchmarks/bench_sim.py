"""Speed of the vertex-model simulator (sim).

Prints one JSON line with ``--json``::

    python benchmarks/bench_sim.py --json

Keys: ``us_per_step`` (N = 256, p0 = 3.9, elastic step with T1 checks and crossing checks, on
a prepared fluid tissue, after warm-up), ``us_per_step_motility`` (same with self-propulsion),
``us_per_step_relax_in_scene`` (the motility-free ``prep_relax`` phase of a scene that also
has motility: it must cost what a pure elastic step costs), ``elastic_over_relax_ratio``,
``protocol_s`` (one full static scene, preparation + stretch, 11 000 steps, N = 256),
and the machine's thread count and load. Times are process CPU time (single-threaded
kernels), the best of ``--repeat`` runs, measured side by side in one process.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import sim
from sim.engine.run import Arrays, run
from sim.scene import Phase, Scene

#: process CPU time: the kernels are single-threaded, and on a shared, oversubscribed machine
#: CPU time is a far steadier measure of the cost of a step than wall time
CLOCK = time.process_time


def _prepared(n=256, p0=3.9, seed=1):
    state, _ = run(sim.scenes.none(p0=p0, seed=seed, n_cells=n))
    return state


def _copy(state):
    return Arrays(state.pos, state.tissue({}).cells(), state.box)


def time_phase(state, phase: Phase, p0=3.9, n=256, repeat=3) -> float:
    """Best wall time per step (microseconds) of ``phase`` run on copies of ``state``."""
    scene = Scene(name="bench", p0=p0, n_cells=n, phases=(phase,))
    best = float("inf")
    for _ in range(repeat):
        st = _copy(state)
        t0 = CLOCK()
        run(scene, state=st)
        best = min(best, CLOCK() - t0)
    return best / phase.steps * 1e6


def time_relax_in_scene(n=256, p0=3.9, steps=20000, repeat=3) -> float:
    """Per-step time of the motility-free phase of a scene that also has a motility phase."""
    scene = sim.scenes.none(p0=p0, seed=1, n_cells=n, prep_motility_steps=500,
                            prep_relax_steps=steps)
    best = float("inf")
    for _ in range(repeat):
        marks = []
        sim.simulate(scene, progress=lambda d, t, ph: marks.append((CLOCK(), d, ph)))
        relax = [m for m in marks if m[2] == "prep_relax"]
        first = [m for m in marks if m[2] == "prep_motility"][-1]
        best = min(best, (relax[-1][0] - first[0]) / (relax[-1][1] - first[1]))
    return best * 1e6


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON line")
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)

    state = _prepared()                                      # also warms up (compiles/loads)
    time_phase(state, Phase("warm", 200, 1.0, (sim.Motility(0.5, 1.0),)), repeat=1)
    elastic = time_phase(state, Phase("elastic", args.steps, 1.0), repeat=args.repeat)
    motile = time_phase(state, Phase("motility", args.steps, 1.0, (sim.Motility(0.5, 1.0),)),
                        repeat=args.repeat)
    relax = time_relax_in_scene(steps=args.steps, repeat=args.repeat)
    scene = sim.scenes.static(p0=3.9, e=0.2, seed=1)
    sim.simulate(scene)
    protocol = min(_timed(lambda: sim.simulate(scene)) for _ in range(args.repeat))
    out = {
        "us_per_step": round(elastic, 3),
        "us_per_step_motility": round(motile, 3),
        "us_per_step_relax_in_scene": round(relax, 3),
        "elastic_over_relax_ratio": round(elastic / relax, 3),
        "protocol_s": round(protocol, 4),
        "protocol_steps": scene.total_steps,
        "n_cells": 256, "p0": 3.9, "t1_checks": True,
        "clock": "process_time", "load_avg_1min": round(os.getloadavg()[0], 2),
        "cpu_count": os.cpu_count(), "machine": platform.machine(),
        "sim_version": sim.__version__,
    }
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
