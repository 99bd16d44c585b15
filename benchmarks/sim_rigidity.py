"""Rigidity curve <p>(p0) and P(6) after the standard preparation, honeycomb vs Voronoi start.

    python benchmarks/sim_rigidity.py        # writes benchmarks/results/sim/rigidity.{csv,png}

Scene ``none`` (3 000 motility + 3 000 relaxation steps, v0 = 0.5, Dr = 1), N = 256, a few
seeds per point. Shape indices are measured directly on the simulator's polygons
(``Tissue.shape_indices``).
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np

import sim

OUT = Path(__file__).resolve().parent / "results" / "sim"
HONEYCOMB_P = float(np.sqrt(8 * np.sqrt(3)))


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--p0", default="3.5:4.3:0.05")
    ap.add_argument("--seeds", type=int, default=2)
    args = ap.parse_args(argv)
    a, b, s = (float(x) for x in args.p0.split(":"))
    p0s = np.round(np.arange(a, b + s / 2, s), 4)
    rows = []
    for start in ("honeycomb", "voronoi"):
        for p0 in p0s:
            ps, p6s, reps = [], [], []
            for seed in range(args.seeds):
                t = sim.simulate(sim.scenes.none(p0=float(p0), seed=seed, start=start))
                ps.append(t.shape_indices().mean())
                p6s.append(np.mean(t.n_sides() == 6))
                reps.append(t.meta["n_crossing_repairs"])
            rows.append(dict(start=start, p0=float(p0), mean_p=round(float(np.mean(ps)), 4),
                             mean_p_sd=round(float(np.std(ps)), 4), p6=round(float(np.mean(p6s)), 4),
                             crossing_repairs=float(np.mean(reps)), seeds=args.seeds))
            print(rows[-1], flush=True)
    OUT.mkdir(parents=True, exist_ok=True)
    with open(OUT / "rigidity.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(8, 3.4))
    for start, m in (("honeycomb", "o-"), ("voronoi", "s--")):
        r = [x for x in rows if x["start"] == start]
        ax.plot([x["p0"] for x in r], [x["mean_p"] for x in r], m, ms=3, label=f"{start} start")
        bx.plot([x["p0"] for x in r], [x["p6"] for x in r], m, ms=3, label=f"{start} start")
    ax.plot(p0s, p0s, ":", color="grey", label="<p> = p0")
    ax.axhline(HONEYCOMB_P, color="grey", lw=0.8, ls="-.", label="honeycomb 3.722")
    ax.axvline(3.81, color="k", lw=0.5)
    ax.set_xlabel("p0")
    ax.set_ylabel("<p>")
    ax.legend(fontsize=7)
    bx.set_xlabel("p0")
    bx.set_ylabel("P(6)")
    bx.legend(fontsize=7)
    fig.suptitle(f"sim {sim.__version__}: preparation (scene 'none'), N = 256, "
                 f"{args.seeds} seeds", fontsize=9)
    fig.tight_layout()
    fig.savefig(OUT / "rigidity.png", dpi=120)
    print(f"wrote {OUT / 'rigidity.csv'} and rigidity.png")


if __name__ == "__main__":
    main()
