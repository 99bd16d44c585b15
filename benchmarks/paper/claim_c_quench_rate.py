"""Claim (c): "strong stretch rapidly quenches the system into local minima" — does the rate matter?

The ramp of a static stretch (or of a p0 quench) is varied over more than a decade (100, 300,
1 000, 3 000 steps, each followed by 4 000 steps held; the paper's is 1 000) at p0 = 3.9, 4.2,
4.5 and e = 0.2, 0.4, 8 preparations each (``ramp8`` sweep). The same seed is the same
preparation at every ramp, so the ramps are compared preparation by preparation. Measured: the
depth of the E_q minimum the tissue sits in (``eq_curvature``, the exact small-σ steepness of the
Voronoi quantizer energy at the centroids, :func:`cvtinfer.observables.quantizer.eq_steepness`, and its
Monte-Carlo estimate ``eq_steepness``), Δ_CVT, var(p), P(6) and the shear modulus G.

Run: ``python benchmarks/paper/claim_c_quench_rate.py [--quick] [--workers 2]``
"""

from __future__ import annotations

import numpy as np
from scipy.stats import spearmanr

import sweeps
from _common import RESULTS, ok, parser, pyplot, run_sweep, savefig, write_rows

QUANTITIES = ("eq_curvature", "eq_steepness", "delta_cvt", "var_p", "p6", "mean_p", "shear_modulus")


def ramp_of(r) -> int:
    return int(str(r["variant"]).removeprefix("ramp"))


def main(argv=None) -> int:
    args = parser(__doc__.splitlines()[0]).parse_args(argv)
    q = "_quick" if args.quick else ""
    rows = ok(run_sweep(sweeps.csv_path("ramp8", args.quick), sweeps.ramp8_points(args.quick), workers=args.workers,
                        fresh=args.fresh, plot_only=args.plot_only))
    if not rows:
        print("no tissues: run without --plot-only")
        return 1
    summary, table = [], []
    groups = sorted({(r["scene"], r["p0"], r["e"]) for r in rows})
    ramps = sorted({ramp_of(r) for r in rows})
    for scene, p0, e in groups:
        sel = [r for r in rows if (r["scene"], r["p0"], r["e"]) == (scene, p0, e)]
        for k in QUANTITIES:
            by_seed = {}
            for r in sel:
                by_seed.setdefault(r["seed"], {})[ramp_of(r)] = r[k]
            full = [v for v in by_seed.values() if len(v) == len(ramps)]
            if not full:
                continue
            mat = np.array([[v[rr] for rr in ramps] for v in full])  # preparations x ramps
            # per preparation: rank correlation with log ramp; and slowest vs fastest
            rho = [spearmanr(np.log(ramps), row).statistic if np.ptp(row) > 0 else 0.0 for row in mat]
            summary.append({"claim": f"{scene} p0={p0} e={e}: {k}: median Spearman with ramp length over preparations",
                            "value": float(np.median(rho)), "n": len(full)})
            summary.append({"claim": f"{scene} p0={p0} e={e}: {k}: fastest/slowest ramp, median over preparations",
                            "value": float(np.median(mat[:, 0] / mat[:, -1])) if np.all(mat[:, -1] != 0) else float("nan"),
                            "n": len(full)})
            summary.append({"claim": f"{scene} p0={p0} e={e}: {k}: fraction of preparations with fastest > slowest",
                            "value": float(np.mean(mat[:, 0] > mat[:, -1])), "n": len(full)})
            # the effect against the spread between preparations
            sd = np.mean(np.std(mat, axis=0, ddof=1)) if len(full) > 1 else np.nan
            summary.append({"claim": f"{scene} p0={p0} e={e}: {k}: (fastest - slowest) / s.d. between preparations",
                            "value": float(np.mean(mat[:, 0] - mat[:, -1]) / sd) if sd and sd > 0 else float("nan"),
                            "n": len(full)})
            for j, rr in enumerate(ramps):
                table.append({"scene": scene, "p0": p0, "e": e, "seed": 0, "variant": f"ramp{rr}", "quantity": k,
                              "mean": float(mat[:, j].mean()),
                              "sem": float(mat[:, j].std(ddof=1) / np.sqrt(len(full))) if len(full) > 1 else 0.0,
                              "n": len(full)})
    # pooled: all groups, per-preparation Spearman
    for k in QUANTITIES:
        vals = [s["value"] for s in summary if s["claim"].endswith(f"{k}: median Spearman with ramp length over preparations")]
        summary.append({"claim": f"all groups: {k}: median of the per-group median Spearman with ramp length",
                        "value": float(np.median(vals)) if vals else float("nan"), "n": len(vals)})
    write_rows(RESULTS / f"claim_c_summary{q}.csv", [dict(scene="c", p0=np.nan, e=np.nan, seed=0, **s) for s in summary])
    write_rows(RESULTS / f"claim_c_table{q}.csv", table)
    for s in summary:
        if s["claim"].startswith("all") or "Spearman" in s["claim"] or "s.d." in s["claim"]:
            print(f"  {s['claim']}: {s['value']:.3g} (n={s['n']})")

    plt = pyplot()
    show = ("eq_curvature", "delta_cvt", "var_p", "p6", "shear_modulus")
    fig, axes = plt.subplots(2, len(show), figsize=(3.2 * len(show), 6))
    for row, scene in enumerate(("static", "quench")):
        for ax, k in zip(axes[row], show):
            for i, (sc, p0, e) in enumerate([g for g in groups if g[0] == scene]):
                tt = [t for t in table if (t["scene"], t["p0"], t["e"], t["quantity"]) == (sc, p0, e, k)]
                ax.errorbar([ramp_of(t) for t in tt], [t["mean"] for t in tt], [t["sem"] for t in tt], fmt="o-", ms=3,
                            capsize=2, color=f"C{i}", label=f"p0={p0}, e={e}")
            ax.set_xscale("log")
            ax.set_xlabel("ramp length [steps]")
            ax.set_title(f"{scene}: {k}", fontsize=8)
        axes[row, 0].legend(fontsize=6)
    n = len(sweeps.seeds8(args.quick))
    fig.suptitle(f"Claim (c): quench-rate dependence ({n} preparations per point; mean ± s.e.)")
    fig.tight_layout()
    savefig(fig, "claim_c_quench_rate" + q)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
