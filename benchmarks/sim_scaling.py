"""Cost per step of the simulator against the number of cells N (64 ... 4096).

    python benchmarks/sim_scaling.py            # writes benchmarks/results/sim/scaling.{csv,png}

For every N: a fluid-ish tissue (p0 = 3.9, honeycomb start, short preparation) is timed for an
elastic phase and a motility phase (T1 and crossing checks on). Process CPU time per step,
best of 3, all sizes measured in one run (ratios between rows are what to read on a shared
machine).
"""

from __future__ import annotations

import argparse
import csv
import os
import time
from pathlib import Path

import sim
from sim.engine.run import Arrays, run
from sim.scene import Phase, Scene

OUT = Path(__file__).resolve().parent / "results" / "sim"
CLOCK = time.process_time


def per_step(state, phase, n, repeat=3):
    scene = Scene(name="bench", p0=3.9, n_cells=n, phases=(phase,))
    best = float("inf")
    for _ in range(repeat):
        st = Arrays(state.pos, state.tissue({}).cells(), state.box)
        t0 = CLOCK()
        run(scene, state=st)
        best = min(best, CLOCK() - t0)
    return best / phase.steps * 1e6


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="64,256,1024,4096")
    ap.add_argument("--work", type=float, default=1.5e6, help="cell-steps per timing")
    args = ap.parse_args(argv)
    sizes = [int(x) for x in args.sizes.split(",")]
    rows = []
    for n in sizes:
        state, _ = run(sim.scenes.none(p0=3.9, seed=1, n_cells=n, prep_motility_steps=1000,
                                               prep_relax_steps=500))
        steps = max(200, int(args.work / n))
        el = per_step(state, Phase("elastic", steps, 1.0), n)
        mo = per_step(state, Phase("motility", steps, 1.0, (sim.Motility(0.5, 1.0),)), n)
        rows.append(dict(n_cells=n, steps=steps, us_per_step=round(el, 2),
                         us_per_step_motility=round(mo, 2), ns_per_cell_step=round(1e3 * el / n, 1)))
        print(rows[-1], flush=True)
    OUT.mkdir(parents=True, exist_ok=True)
    with open(OUT / "scaling.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(4.5, 3.4))
    ns = [r["n_cells"] for r in rows]
    ax.loglog(ns, [r["us_per_step"] for r in rows], "o-", label="elastic (T1 + crossing checks)")
    ax.loglog(ns, [r["us_per_step_motility"] for r in rows], "s--", label="with motility")
    ref = rows[0]["us_per_step"] / ns[0]
    ax.loglog(ns, [ref * n for n in ns], ":", color="grey", label="∝ N")
    ax.set_xlabel("cells N")
    ax.set_ylabel("µs per step (CPU time)")
    ax.set_title(f"sim {sim.__version__}: cost per step, p0 = 3.9", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(OUT / "scaling.png", dpi=120)
    print(f"wrote {OUT / 'scaling.csv'} and scaling.png; load {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
