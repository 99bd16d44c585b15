"""How many cells would be self-intersecting without the crossing repair?

    python benchmarks/sim_crossings.py      # writes benchmarks/results/sim/crossings.{csv,md}

The standard preparation (scene ``none``, N = 256, honeycomb start) is run twice per seed:
once with crossing detection and repair switched off (a diagnostic mode of the engine, never
used for written tissues), counting the self-intersecting and inverted cells at the end (the
issue quotes a reference implementation: about 4/256 at p0 = 4.2 and 19/256 at p0 = 4.5 with a
T1 threshold of 0.01, 10/256 at p0 = 4.5 with 0.1), and once normally, counting the repairs
made and checking that none is left.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np

import sim
from sim.engine.run import Arrays, run

OUT = Path(__file__).resolve().parent / "results" / "sim"


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=3)
    args = ap.parse_args(argv)
    rows = []
    for p0, thr in ((4.2, 0.01), (4.5, 0.01), (4.5, 0.1)):
        bad, inv, reps, left = [], [], [], []
        for seed in range(args.seeds):
            scene = sim.scenes.none(p0=p0, seed=seed, t1_threshold=thr, t1_length=2 * thr)
            try:
                state, _ = run(scene, repair=False)
                t = state.tissue({})
                bad.append(len(sim.mechanics.self_intersecting(t)))
                inv.append(int(np.sum(t.cell_areas() <= 0)))
            except sim.SimulationError as exc:   # an unrepaired run may also blow up
                print(f"unrepaired p0={p0} thr={thr} seed={seed}: {exc}")
                bad.append(np.nan)
                inv.append(np.nan)
            t = sim.simulate(scene)
            reps.append(t.meta["n_crossing_repairs"])
            left.append(len(sim.mechanics.self_intersecting(t)) + int(np.sum(t.cell_areas() <= 0)))
        rows.append(dict(p0=p0, t1_threshold=thr, seeds=args.seeds,
                         unrepaired_self_intersecting=round(float(np.nanmean(bad)), 2),
                         unrepaired_inverted=round(float(np.nanmean(inv)), 2),
                         repairs_per_run=round(float(np.mean(reps)), 1),
                         bad_cells_left_with_repair=int(np.sum(left))))
        print(rows[-1], flush=True)
    OUT.mkdir(parents=True, exist_ok=True)
    with open(OUT / "crossings.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    lines = ["| p0 | T1 threshold | self-intersecting cells / 256, no repair | inverted, no repair | "
             "repairs per run | bad cells left with repair |", "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['p0']} | {r['t1_threshold']} | {r['unrepaired_self_intersecting']} | "
                     f"{r['unrepaired_inverted']} | {r['repairs_per_run']} | "
                     f"{r['bad_cells_left_with_repair']} |")
    (OUT / "crossings.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
