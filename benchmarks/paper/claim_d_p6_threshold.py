"""Claim (d): "for a fixed ⟨p⟩, P(6) decreases with increasing stretch e up to a threshold level".

Sweep ``surrogate8``: the static surrogate of cyclic stretch (``static_surrogate``, validated
against real cyclic runs on this page: within 0.007 in P(6)) at p0 = 3.7 … 5.3 and e = 0 … 0.8,
8 preparations per point; e is the cyclic amplitude. Tissues are binned by their measured ⟨p⟩;
within a bin, P(6) against e is fitted by a line and by a "broken stick" (falls linearly up to
e*, flat after), and e* is bootstrapped over preparations. Alongside: P(6) of the preparation
itself (e = 0) against p0, whose saturation sets any threshold (a solid keeps the topology it
was prepared with, and at fixed ⟨p⟩ a larger e means a larger p0).

Run: ``python benchmarks/paper/claim_d_p6_threshold.py [--quick] [--workers 2]``
"""

from __future__ import annotations

import numpy as np

import sweeps
from _common import P_C, RESULTS, grouped, ok, parser, pyplot, run_sweep, savefig, write_rows

BINS = ((3.735, 3.76), (3.76, 3.80), (3.80, 3.85), (3.85, 3.95), (3.95, 4.2))


def broken_stick(x, y, grid):
    """Best fit of y = a + b min(x, x*) over x* in ``grid``: (x*, a, b, rss)."""
    best = None
    for xs in grid:
        X = np.column_stack([np.ones_like(x), np.minimum(x, xs)])
        coef, *_ = np.linalg.lstsq(X, y, rcond=None)
        rss = float(np.sum((X @ coef - y) ** 2))
        if best is None or rss < best[3]:
            best = (float(xs), float(coef[0]), float(coef[1]), rss)
    return best


def linear_rss(x, y):
    X = np.column_stack([np.ones_like(x), x])
    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
    return float(np.sum((X @ coef - y) ** 2)), coef


def bic(rss, n, k):
    return n * np.log(max(rss, 1e-300) / n) + k * np.log(n)


def main(argv=None) -> int:
    args = parser(__doc__.splitlines()[0]).parse_args(argv)
    q = "_quick" if args.quick else ""
    rows = ok(run_sweep(sweeps.csv_path("surrogate8", args.quick), sweeps.surrogate8_points(args.quick),
                        workers=args.workers, fresh=args.fresh, plot_only=args.plot_only))
    if not rows:
        print("no tissues: run without --plot-only")
        return 1
    rng = np.random.default_rng(0)
    summary, fits = [], []
    # the preparation's own P(6) against p0 (e = 0)
    prep = grouped([r for r in rows if r["e"] == 0], ("p0",), "p6")
    p0s = np.array([k[0] for k in prep])
    p6s = np.array([v[0] for v in prep.values()])
    if len(p0s) > 3:
        xs, a, b, rss = broken_stick(p0s, p6s, p0s[1:-1])
        summary.append({"claim": "preparation P(6)(p0): broken-stick p0* (P(6) flat above)", "value": xs, "n": len(p0s)})
        summary.append({"claim": "preparation P(6) at the plateau", "value": a + b * xs, "n": len(p0s)})
        hi = p0s >= xs
        if hi.sum() > 2:
            summary.append({"claim": "preparation P(6): slope above p0* (per unit p0)",
                            "value": float(np.polyfit(p0s[hi], p6s[hi], 1)[0]), "n": int(hi.sum())})
    stretched = [r for r in rows if r["e"] > 0]
    for lo, hi in BINS:
        sel = [r for r in rows if lo <= r["mean_p"] < hi]
        es = np.array([r["e"] for r in sel])
        if len(set(es.tolist())) < 4:
            continue
        y = np.array([r["p6"] for r in sel])
        seeds = np.array([r["seed"] for r in sel])
        grid_e = np.unique(es)[1:-1]
        xs, a, b, rss_b = broken_stick(es, y, grid_e)
        rss_l, coef = linear_rss(es, y)
        boot = []
        useeds = np.unique(seeds)
        for _ in range(200):
            pick = rng.choice(useeds, size=len(useeds), replace=True)
            idx = np.concatenate([np.flatnonzero(seeds == s) for s in pick])
            if len(set(es[idx].tolist())) >= 4:
                boot.append(broken_stick(es[idx], y[idx], grid_e)[0])
        lo_ci, hi_ci = (np.percentile(boot, [5, 95]) if boot else (np.nan, np.nan))
        n = len(sel)
        dbic = bic(rss_l, n, 2) - bic(rss_b, n, 3)
        after = es >= xs
        slope_after = float(np.polyfit(es[after], y[after], 1)[0]) if len(set(es[after].tolist())) > 1 else float("nan")
        label = f"<p> in [{lo}, {hi})"
        fits.append({"scene": "static_surrogate", "p0": np.nan, "e": np.nan, "seed": 0, "bin": label, "lo": lo, "hi": hi,
                     "e_star": xs, "e_star_lo": float(lo_ci), "e_star_hi": float(hi_ci), "a": a, "b": b,
                     "linear_slope": float(coef[1]), "slope_after": slope_after, "delta_bic": float(dbic), "n": n,
                     "e_values": len(set(es.tolist()))})
        summary += [
            {"claim": f"{label}: broken-stick e* (5-95 % over preparations: {lo_ci:.2f}-{hi_ci:.2f})", "value": xs, "n": n},
            {"claim": f"{label}: slope of P(6) in e before e*", "value": b, "n": n},
            {"claim": f"{label}: slope of P(6) in e after e*", "value": slope_after, "n": int(after.sum())},
            {"claim": f"{label}: linear slope", "value": float(coef[1]), "n": n},
            {"claim": f"{label}: BIC(linear) - BIC(broken stick) (> 6: strong evidence for a threshold)",
             "value": float(dbic), "n": n},
            {"claim": f"{label}: range of e present", "value": float(es.max()), "n": n},
        ]
    write_rows(RESULTS / f"claim_d_summary{q}.csv", [dict(scene="d", p0=np.nan, e=np.nan, seed=0, **s) for s in summary])
    write_rows(RESULTS / f"claim_d_fits{q}.csv", fits)
    for s in summary:
        print(f"  {s['claim']}: {s['value']:.4g} (n={s['n']})")

    plt = pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    for i, f in enumerate(fits):
        sel = [r for r in rows if f["lo"] <= r["mean_p"] < f["hi"]]
        g = grouped(sel, ("e",), "p6")
        axes[0].errorbar([k[0] for k in g], [v[0] for v in g.values()], [v[1] for v in g.values()], fmt="o", ms=3,
                         capsize=2, color=f"C{i}", label=f"{f['bin']} (n={f['n']})")
        x = np.linspace(0, max(k[0] for k in g), 50)
        axes[0].plot(x, f["a"] + f["b"] * np.minimum(x, f["e_star"]), "-", color=f"C{i}", lw=0.8)
    axes[0].set_xlabel("e (cyclic amplitude; static surrogate)")
    axes[0].set_ylabel("P(6)")
    axes[0].set_title("P(6) against e at fixed ⟨p⟩ (lines: broken-stick fits)", fontsize=8)
    if fits:
        axes[0].legend(fontsize=6)
    g = grouped([r for r in rows if r["e"] == 0], ("p0",), "p6")
    axes[1].errorbar([k[0] for k in g], [v[0] for v in g.values()], [v[1] for v in g.values()], fmt="ko-", ms=3, capsize=2)
    axes[1].set_xlabel("p0 (preparation)")
    axes[1].set_ylabel("P(6) of the preparation (e = 0)")
    axes[1].axvline(P_C, color="b", ls="--", lw=0.8)
    sc = axes[2].scatter([r["mean_p"] for r in stretched], [r["p6"] for r in stretched], c=[r["e"] for r in stretched],
                         s=5, cmap="viridis")
    un = [r for r in rows if r["e"] == 0]
    axes[2].scatter([r["mean_p"] for r in un], [r["p6"] for r in un], s=8, c="k", marker="x", label="e = 0")
    axes[2].set_xlim(3.72, 4.3)
    axes[2].set_xlabel("⟨p⟩")
    axes[2].set_ylabel("P(6)")
    axes[2].legend(fontsize=7)
    fig.colorbar(sc, ax=axes[2], label="e")
    n = len(sweeps.seeds8(args.quick))
    fig.suptitle(f"Claim (d): is there a threshold in e beyond which P(6) stops falling? ({n} preparations per point)")
    fig.tight_layout()
    savefig(fig, "claim_d_p6_threshold" + q)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
