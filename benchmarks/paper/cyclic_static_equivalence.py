"""Cyclic against static stretch: which static stretch is a cyclic stretch equivalent to?

The paper takes the time-averaged stretch, e_eff = e/2, so p0_eff = p0 / (1 + e/2). Averaging
the forces over a fast cycle (the tissue relaxes over ζ/K = 100 time units, the cycle lasts
0.5) instead gives p0_eff = p0 <1/s(t)> for s(t) = 1 + (e/2)(1 - cos ωt), which is
p0 / sqrt(1 + e): a static stretch e_h = sqrt(1 + e) - 1 (sim's ``static_surrogate`` scene).

For every cyclic tissue with e > 0 this script sets beside each other: the measured ⟨p⟩, both
predictions, and the same observables of static tissues stretched by e_h and by e/2 (same
p0 and seed). Written to ``cyclic_static_equivalence.csv``; summary printed.

Run: ``python benchmarks/paper/cyclic_static_equivalence.py [--quick] [--workers 2]``
"""

from __future__ import annotations

import math

import numpy as np

import sweeps
from _common import P_C, RESULTS, ok, parser, pyplot, run_sweep, savefig, write_rows

OBS = ("mean_p", "var_p", "p6", "delta_cvt")


def main(argv=None) -> int:
    args = parser(__doc__.splitlines()[0]).parse_args(argv)
    cyc = ok(run_sweep(sweeps.csv_path("cyclic", args.quick), sweeps.cyclic_points(args.quick),
                       workers=args.workers, plot_only=args.plot_only))
    sur = ok(run_sweep(sweeps.csv_path("surrogate", args.quick), sweeps.surrogate_points(args.quick),
                       workers=args.workers, fresh=args.fresh, plot_only=args.plot_only))
    by = {(r["scene"], round(r["p0"], 6), round(r["e"], 6), r["seed"]): r for r in sur}
    table = []
    for r in cyc:
        if r["e"] <= 0:
            continue
        k = (round(r["p0"], 6), r["seed"])
        s_h = by.get(("static_surrogate", k[0], round(r["e"], 6), k[1]))
        s_half = by.get(("static", k[0], round(r["e"] / 2, 6), k[1]))
        if s_h is None and s_half is None:
            continue      # no static counterpart simulated for this seed
        row = {"scene": "cyclic", "p0": r["p0"], "e": r["e"], "seed": r["seed"],
               "p0_eff_fast": r["p0"] / math.sqrt(1 + r["e"]), "p0_eff_half": r["p0"] / (1 + r["e"] / 2)}
        for o in OBS:
            row[f"cyclic_{o}"] = r[o]
            row[f"surrogate_{o}"] = s_h[o] if s_h else float("nan")
            row[f"static_half_{o}"] = s_half[o] if s_half else float("nan")
        table.append(row)
    if not table:
        print("no cyclic tissues with e > 0: run fig2_cyclic.py first")
        return 1
    q = "_quick" if args.quick else ""
    write_rows(RESULTS / f"cyclic_static_equivalence{q}.csv", table)

    t = {k: np.array([row[k] for row in table]) for k in table[0] if k != "scene"}
    fluid = t["p0_eff_fast"] > 3.9
    solid = t["p0_eff_fast"] < P_C
    print(f"{'p0':>5} {'e':>4} {'<p> cyc':>8} {'p0/√(1+e)':>10} {'p0/(1+e/2)':>11} {'<p> e_h':>8} {'<p> e/2':>8}"
          f" {'P6 cyc':>7} {'P6 e_h':>7} {'P6 e/2':>7}")
    for row in table:
        print(f"{row['p0']:>5.2f} {row['e']:>4.1f} {row['cyclic_mean_p']:>8.4f} {row['p0_eff_fast']:>10.4f} "
              f"{row['p0_eff_half']:>11.4f} {row['surrogate_mean_p']:>8.4f} {row['static_half_mean_p']:>8.4f}"
              f" {row['cyclic_p6']:>7.3f} {row['surrogate_p6']:>7.3f} {row['static_half_p6']:>7.3f}")
    summary = []
    for label, m in (("fluid p0/sqrt(1+e)>3.9", fluid), ("solid p0/sqrt(1+e)<3.81", solid)):
        if not m.any():
            continue
        for pred in ("p0_eff_fast", "p0_eff_half"):
            summary.append({"claim": f"{label}: mean |<p>cyc - {pred}|",
                            "value": float(np.nanmean(np.abs(t["cyclic_mean_p"][m] - t[pred][m]))), "n": int(m.sum())})
        for o in OBS:
            for other in ("surrogate", "static_half"):
                summary.append({"claim": f"{label}: mean |{o} cyclic - {other}|",
                                "value": float(np.nanmean(np.abs(t[f"cyclic_{o}"][m] - t[f"{other}_{o}"][m]))),
                                "n": int(m.sum())})
    write_rows(RESULTS / f"cyclic_static_equivalence_summary{q}.csv",
               [dict(scene="cyclic", p0=float("nan"), e=float("nan"), seed=0, **s) for s in summary])
    for s in summary:
        print(f"  {s['claim']}: {s['value']:.4g} (n={s['n']})")

    plt = pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6))
    ax = axes[0]
    ax.scatter(t["p0_eff_fast"], t["cyclic_mean_p"], s=16, label="vs p0/√(1+e) (fast cycle)")
    ax.scatter(t["p0_eff_half"], t["cyclic_mean_p"], s=16, marker="x", label="vs p0/(1+e/2) (paper)")
    lim = [3.6, 4.5]
    ax.plot(lim, lim, "k-", lw=0.8)
    ax.axvline(P_C, color="b", ls="--", lw=0.8)
    ax.set_xlabel("predicted p0_eff")
    ax.set_ylabel("⟨p⟩ measured, cyclic")
    ax.legend(fontsize=7)
    ax.set_title("cyclic ⟨p⟩ against the two p0_eff")
    for ax, o, lab in ((axes[1], "delta_cvt", "Δ_CVT"), (axes[2], "p6", "P(6)")):
        ax.scatter(t[f"cyclic_{o}"], t[f"surrogate_{o}"], s=16, label="static at √(1+e)−1")
        ax.scatter(t[f"cyclic_{o}"], t[f"static_half_{o}"], s=16, marker="x", label="static at e/2")
        lo = float(np.nanmin([t[f"cyclic_{o}"].min(), np.nanmin(t[f"surrogate_{o}"])]))
        hi = float(np.nanmax([t[f"cyclic_{o}"].max(), np.nanmax(t[f"surrogate_{o}"])]))
        ax.plot([lo, hi], [lo, hi], "k-", lw=0.8)
        ax.set_xlabel(f"{lab}, cyclic")
        ax.set_ylabel(f"{lab}, static")
        ax.legend(fontsize=7)
    fig.tight_layout()
    savefig(fig, f"cyclic_static_equivalence{q}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
