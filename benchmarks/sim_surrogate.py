"""How close is the cheap static surrogate to the cyclic-stretch scene?

    python benchmarks/sim_surrogate.py     # writes benchmarks/results/sim/surrogate.{csv,md}

For each (p0, e): the ``cyclic`` scene (zeta = 100, period 50 steps, default 3 000 cycles,
measured at s = 1), the ``static_surrogate`` scene (static stretch e_h = sqrt(1 + e) - 1,
zeta = 1) and, for comparison, the static scene at the paper's first-order e/2. Static
tissues are measured stretched (shape observables are scale-free), the cyclic one at s = 1:
<p>, var(p), P(6) from the simulator's polygons and, when cvtinfer is importable,
Delta_CVT from ``cvtinfer.observables.summary.measure``. Predictions: p0_eff = p0 / sqrt(1 + e)
(fast-cycle average) and p0 / (1 + e/2).
"""

from __future__ import annotations

import argparse
import csv
import math
import time
from pathlib import Path

import numpy as np

import sim

OUT = Path(__file__).resolve().parent / "results" / "sim"


def observe(t):
    p = t.shape_indices()
    row = dict(mean_p=float(p.mean()), var_p=float(p.var()), p6=float(np.mean(t.n_sides() == 6)))
    try:
        from cvtinfer.geometry.network import Network
        from cvtinfer.observables.summary import measure

        row["delta_cvt"] = float(measure(Network.from_tissue(t), extended=False)["delta_cvt"])
    except Exception as exc:  # cvtinfer is optional here  # noqa: BLE001
        row["delta_cvt"] = float("nan")
        row["delta_cvt_error"] = type(exc).__name__
    return row


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", default="4.5:0.2,4.2:0.3,4.0:0.2,3.9:0.4")
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--cycles", type=int, default=3000)
    args = ap.parse_args(argv)
    pts = [tuple(float(v) for v in x.split(":")) for x in args.points.split(",")]
    rows = []
    for p0, e in pts:
        for kind in ("cyclic", "static_surrogate", "static_half"):
            obs = []
            t0 = time.perf_counter()
            for seed in range(args.seeds):
                if kind == "cyclic":
                    s = sim.scenes.cyclic(p0=p0, e=e, seed=seed, cycles=args.cycles)
                elif kind == "static_surrogate":
                    s = sim.scenes.static_surrogate(p0=p0, e=e, seed=seed)
                else:
                    s = sim.scenes.static(p0=p0, e=e / 2, seed=seed)
                obs.append(observe(sim.simulate(s)))
            row = dict(p0=p0, e=e, scene=kind, seeds=args.seeds,
                       wall_s_per_run=round((time.perf_counter() - t0) / args.seeds, 2),
                       p0_eff_sqrt=round(p0 / math.sqrt(1 + e), 4),
                       p0_eff_half=round(p0 / (1 + e / 2), 4))
            for k in ("mean_p", "var_p", "p6", "delta_cvt"):
                row[k] = round(float(np.mean([o[k] for o in obs])), 4)
            rows.append(row)
            print(row, flush=True)
    OUT.mkdir(parents=True, exist_ok=True)
    with open(OUT / "surrogate.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    lines = ["| p0 | e | scene | <p> | var(p) | P(6) | Δ_CVT | p0/√(1+e) | p0/(1+e/2) | s/run |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['p0']} | {r['e']} | {r['scene']} | {r['mean_p']} | {r['var_p']} | "
                     f"{r['p6']} | {r['delta_cvt']} | {r['p0_eff_sqrt']} | {r['p0_eff_half']} | "
                     f"{r['wall_s_per_run']} |")
    (OUT / "surrogate.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
