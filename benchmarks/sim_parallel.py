"""Using every core: a process pool of tissues vs numba ``prange`` over an ensemble in one kernel.

    python benchmarks/sim_parallel.py     # writes benchmarks/results/sim/parallel.{json,md}

The work is what dominates a cyclic library: the cyclic phase (ζ = 100 sinusoidal stretch) of
``--tissues`` prepared 256-cell tissues, ``--steps`` steps each, continued from one shared
preparation (:func:`sim.prepare`). Both ways run the same compiled phase loop:

* *process pool*: ``ProcessPoolExecutor`` (forkserver, as ``cvtinfer calibrate`` uses), one tissue
  per task (``sim.simulate(scene, start=checkpoint)``), workers warmed up before the clock starts;
* *prange*: one process, ``numba.prange`` over the tissues' kernel records in one parallel loop,
  ``numba.set_num_threads(workers)``.

Tissues per second (wall) for 1 and 2 workers each, measured in one run, and the projected wall
time of a static and a cyclic library on 16 and 64 cores from the per-tissue CPU cost in their
cards (``models/static.json``; ``benchmarks/results/library/cyclic_scene.json``). The machine is
shared (other jobs run; ``load_avg`` is printed): read the ratios.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing as mp
import os
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "results" / "sim"


def _scene(steps: int, n_cells: int = 256):
    import sim

    return sim.scenes.cyclic(p0=4.2, e=0.0, seed=5, n_cells=n_cells, steps=steps)


def _pool_task(args):
    import sim

    scene_dict, cp = args
    t = sim.simulate(sim.Scene.from_dict(scene_dict), start=cp)
    return t.meta["n_t1"]


def time_pool(scenes, cp, workers: int) -> float:
    ctx = mp.get_context("forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        warm = scenes[0].replace(phases=scenes[0].phases[:-1] + (scenes[0].phases[-1].replace(steps=50),))
        list(pool.map(_pool_task, [(warm.to_dict(), cp)] * (2 * workers)))  # load the kernels in every worker
        t0 = time.perf_counter()
        list(pool.map(_pool_task, [(s.to_dict(), cp) for s in scenes]))
        return time.perf_counter() - t0


def _ensemble_kernel():
    from numba import njit, prange

    from sim.effects import CyclicStretch
    from sim.engine.compose import phase_kernel

    kern = phase_kernel((CyclicStretch,))

    @njit(parallel=True)
    def ensemble(states, cores, nsteps, rng, recs):
        for i in prange(len(states)):
            j = np.int64(i)  # prange's index is unsigned; typed lists take a signed one
            kern(states[j], cores[j], 0, nsteps, rng, recs[j])

    return ensemble


def time_prange(scenes, cp, workers: int, ensemble) -> float:
    import numba
    from numba.typed import List

    from sim.engine.run import _Run

    runs = [_Run(s, state=None, repair=True, start=cp) for s in scenes]
    for r in runs:
        phase, effects = r.phase_effects[-1]
        r.ctx.phase, r.ctx.core = phase, r.core(r.scene.dt, phase.zeta)
        r.s.box_ref[:] = r.s.box
        r.rec = effects[0].record(r.ctx)
    states, cores, recs = List([r.s for r in runs]), List([r.ctx.core for r in runs]), List([r.rec for r in runs])
    numba.set_num_threads(workers)
    steps = scenes[0].phases[-1].steps
    ensemble(List(states[:1]), List(cores[:1]), 10, runs[0].rng, List(recs[:1]))  # compile, then reset
    runs = [_Run(s, state=None, repair=True, start=cp) for s in scenes]
    for r in runs:
        phase, effects = r.phase_effects[-1]
        r.ctx.phase, r.ctx.core = phase, r.core(r.scene.dt, phase.zeta)
        r.s.box_ref[:] = r.s.box
        r.rec = effects[0].record(r.ctx)
    states, cores, recs = List([r.s for r in runs]), List([r.ctx.core for r in runs]), List([r.rec for r in runs])
    t0 = time.perf_counter()
    ensemble(states, cores, steps, runs[0].rng, recs)
    wall = time.perf_counter() - t0
    assert all(int(s.info[0]) == 0 for s in states)
    return wall


def _card_cost(path: Path) -> dict | None:
    if not path.exists():
        return None
    card = json.loads(path.read_text())
    build = card.get("build", {})
    return {"library": str(path.relative_to(ROOT)), "n_tissues": int(card["n_tissues"]),
            "cpu_s_per_tissue": float(card["cpu_s"]) / int(card["n_tissues"]),
            "job_tissues": len(card["grid"]["e"]) if build.get("branch") else 1}


def project(cost: dict, cores: int, efficiency: float, startup_s: float = 3.0) -> float:
    """Wall seconds of a library on ``cores`` cores: its CPU work spread at ``efficiency``, but
    never less than its longest job, plus the start-up of the workers (loading the kernels)."""
    work = cost["n_tissues"] * cost["cpu_s_per_tissue"]
    n_jobs = math.ceil(cost["n_tissues"] / cost["job_tissues"])
    longest = cost["job_tissues"] * cost["cpu_s_per_tissue"]
    return startup_s + max(work / (cores * efficiency), math.ceil(n_jobs / cores) * longest / efficiency)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tissues", type=int, default=8)
    ap.add_argument("--steps", type=int, default=20000, help="cyclic-phase steps per tissue (whole periods)")
    ap.add_argument("--repeat", type=int, default=2)
    a = ap.parse_args(argv)
    import sim

    base = _scene(a.steps)
    cp = sim.prepare(base)
    scenes = [base.retarget(e=e) for e in np.linspace(0.05, 0.5, a.tissues)]
    ensemble = _ensemble_kernel()
    best = {}
    for r in range(a.repeat):  # interleaved
        for name, fn in (("pool", lambda w: time_pool(scenes, cp, w)), ("prange", lambda w: time_prange(scenes, cp, w, ensemble))):
            for w in (1, 2):
                key = f"{name}_{w}"
                best[key] = min(best.get(key, math.inf), fn(w))
    rate = {k: a.tissues / v for k, v in best.items()}
    eff_pool = rate["pool_2"] / (2 * rate["pool_1"])
    out = {"work": f"{a.tissues} tissues x {a.steps} cyclic steps, N = 256",
           "tissues_per_s": {k: round(v, 3) for k, v in rate.items()},
           "speedup_2_workers": {"pool": round(rate["pool_2"] / rate["pool_1"], 3),
                                 "prange": round(rate["prange_2"] / rate["prange_1"], 3)},
           "prange_over_pool": {w: round(rate[f"prange_{w}"] / rate[f"pool_{w}"], 3) for w in (1, 2)},
           "load_avg_1min": round(os.getloadavg()[0], 2), "cpu_count": os.cpu_count(), "projections": []}
    for path in (ROOT / "models" / "static.json", ROOT / "benchmarks" / "results" / "library" / "cyclic_scene.json"):
        cost = _card_cost(path)
        if cost is None:
            continue
        for cores in (2, 16, 64):
            for eff, label in ((1.0, "ideal"), (min(1.0, eff_pool), "measured 2-worker efficiency")):
                out["projections"].append({**cost, "cores": cores, "efficiency": round(eff, 3), "assumes": label,
                                           "wall_s": round(project(cost, cores, eff), 1)})
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "parallel.json").write_text(json.dumps(out, indent=1) + "\n")
    log = OUT / "parallel_runs.csv"  # every run, with the load it ran under (the machine is shared)
    new_log = not log.exists()
    with open(log, "a") as fh:
        if new_log:
            fh.write("time,load_avg_1min,pool_1,pool_2,prange_1,prange_2\n")
        fh.write(f"{time.strftime('%Y-%m-%dT%H:%M:%S')},{out['load_avg_1min']},{rate['pool_1']:.3f},"
                 f"{rate['pool_2']:.3f},{rate['prange_1']:.3f},{rate['prange_2']:.3f}\n")
    runs = [line.split(",") for line in log.read_text().splitlines()[1:]]
    lines = ["# Process pool vs numba prange, and projected library wall times", "",
             f"`python benchmarks/sim_parallel.py` ({out['work']}; load average {out['load_avg_1min']} on "
             f"{out['cpu_count']} cores while it ran).", "",
             "| way | 1 worker: tissues/s | 2 workers: tissues/s | speed-up |", "|---|---|---|---|"]
    for name in ("pool", "prange"):
        lines.append(f"| {name} | {rate[name + '_1']:.2f} | {rate[name + '_2']:.2f} | {rate[name + '_2'] / rate[name + '_1']:.2f} |")
    lines += ["", "Every run so far (tissues/s; a second worker only helps when the other core is free):", "",
              "| time | load | pool 1 | pool 2 | prange 1 | prange 2 |", "|---|---|---|---|---|---|"]
    lines += [f"| {' | '.join(r)} |" for r in runs]
    lines += ["", "| library | tissues | CPU s / tissue | tissues per job | cores | efficiency | wall (s) |",
              "|---|---|---|---|---|---|---|"]
    for p in out["projections"]:
        lines.append(f"| {p['library']} | {p['n_tissues']} | {p['cpu_s_per_tissue']:.2f} | {p['job_tissues']} | "
                     f"{p['cores']} | {p['efficiency']} ({p['assumes']}) | {p['wall_s']} |")
    (OUT / "parallel.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
