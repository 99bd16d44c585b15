"""Claim (f): Fig. S4C — at equal ⟨p⟩, quench depths are indistinguishable by Δ_CVT and ⟨p⟩ (but not by P(6)).

Sweep ``quench8``: p0 3.7-4.5 quenched to p0/(1 + e), e 0-0.5, 8 preparations per point. The
quench depth e is predicted from observable pairs by the nearest neighbours among the *other*
preparations (leave one preparation out: a tissue never sees its own seed), and compared with
always guessing the mean e; "indistinguishable" means no better than the guess. Also within
⟨p⟩ bins: the rank correlation of e with the Δ_CVT and P(6) residuals from the unstretched curve.
And claim 15 with 8 preparations: quench against static stretch (``static8``) at the same
(p0, e, seed).

Run: ``python benchmarks/paper/claim_f_quench_depth.py [--quick] [--workers 2]``
"""

from __future__ import annotations

import numpy as np
from scipy.stats import spearmanr

import sweeps
from _common import P_C, RESULTS, column, grouped, ok, parser, pyplot, run_sweep, savefig, write_rows

FEATURES = {"<p>": ("mean_p",), "<p>, Δ_CVT": ("mean_p", "delta_cvt"), "<p>, P(6)": ("mean_p", "p6"),
            "<p>, Δ_CVT, P(6)": ("mean_p", "delta_cvt", "p6"), "<p>, var(p)": ("mean_p", "var_p")}


def knn_e(rows, feats, k=5):
    """Mean e of the k nearest tissues of other preparations, in standardised features."""
    X = np.column_stack([column(rows, f) for f in feats])
    X = (X - X.mean(0)) / np.where(X.std(0) > 0, X.std(0), 1.0)
    seeds = np.array([r["seed"] for r in rows])
    e = column(rows, "e")
    d = np.linalg.norm(X[:, None] - X[None], axis=2)
    d[seeds[:, None] == seeds[None, :]] = np.inf
    nn = np.argsort(d, axis=1)[:, :k]
    return e[nn].mean(axis=1)


def main(argv=None) -> int:
    args = parser(__doc__.splitlines()[0]).parse_args(argv)
    q = "_quick" if args.quick else ""
    rows = ok(run_sweep(sweeps.csv_path("quench8", args.quick), sweeps.quench8_points(args.quick),
                        workers=args.workers, fresh=args.fresh, plot_only=args.plot_only))
    static = ok(run_sweep(sweeps.csv_path("static8", args.quick), sweeps.static8_points(args.quick),
                          workers=args.workers, plot_only=args.plot_only))
    if not rows:
        print("no tissues: run without --plot-only")
        return 1
    summary = []
    e = column(rows, "e")
    mp = column(rows, "mean_p")
    pe = column(rows, "p0") / (1 + e)
    regions = {"all": np.ones(len(rows), bool), "<p> <= 3.9 (within and about the solid)": mp <= 3.9,
               "<p> > 3.9": mp > 3.9}
    for region, m in regions.items():
        sub = [r for r, keep in zip(rows, m) if keep]
        if len(sub) < 10 or len({r["seed"] for r in sub}) < 2:
            continue
        es = column(sub, "e")
        summary.append({"claim": f"{region}: MAE(e) of always guessing the mean", "value": float(np.mean(np.abs(es - es.mean()))),
                        "n": len(sub)})
        for name, feats in FEATURES.items():
            for k in (1, 5):
                pred = knn_e(sub, feats, k)
                summary.append({"claim": f"{region}: MAE(e), {k}-NN from ({name}), other preparations",
                                "value": float(np.mean(np.abs(pred - es))), "n": len(sub)})
    # within <p> bins: does e move the Δ_CVT or P(6) residual?
    un = [r for r in rows if r["e"] == 0]
    gx = grouped(un, ("p0",), "mean_p")
    rx = np.array([v[0] for v in gx.values()])
    o = np.argsort(rx)
    for k in ("delta_cvt", "p6"):
        gy = grouped(un, ("p0",), k)
        ry = np.array([v[0] for v in gy.values()])[o]
        res = column(rows, k) - np.interp(mp, rx[o], ry)
        for lo, hi in ((3.72, 3.81), (3.81, 3.9), (3.9, 4.5)):
            m = (mp >= lo) & (mp < hi) & (e > 0)
            if m.sum() > 5:
                summary.append({"claim": f"<p> in [{lo}, {hi}): Spearman(e, {k} - unstretched {k} at the same <p>)",
                                "value": float(spearmanr(e[m], res[m]).statistic), "n": int(m.sum())})
                summary.append({"claim": f"<p> in [{lo}, {hi}): spread of that residual (s.d.)",
                                "value": float(np.std(res[m])), "n": int(m.sum())})
    # claim 15: quench against static at the same (p0, e, seed)
    st = {(r["p0"], r["e"], r["seed"]): r for r in static}
    pairs = [(r, st[(r["p0"], r["e"], r["seed"])]) for r in rows if r["e"] > 0 and (r["p0"], r["e"], r["seed"]) in st]
    for k in ("mean_p", "p6", "delta_cvt", "var_p", "shear_modulus"):
        d = np.array([a.get(k, np.nan) - b.get(k, np.nan) for a, b in pairs], float)
        if pairs and np.isfinite(d).any():
            summary.append({"claim": f"claim 15: quench - static at the same (p0, e, seed): mean |d {k}|",
                            "value": float(np.nanmean(np.abs(d))), "n": int(np.isfinite(d).sum())})
    write_rows(RESULTS / f"claim_f_summary{q}.csv", [dict(scene="f", p0=np.nan, e=np.nan, seed=0, **s) for s in summary])
    for s in summary:
        print(f"  {s['claim']}: {s['value']:.4g} (n={s['n']})")

    plt = pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    for ax, k, lab in ((axes[0], "delta_cvt", "Δ_CVT"), (axes[1], "p6", "P(6)")):
        sc = ax.scatter(mp, column(rows, k), c=e, s=6, cmap="viridis", vmin=0, vmax=0.5)
        ax.set_xlabel("⟨p⟩")
        ax.set_ylabel(lab)
        ax.set_xlim(3.72, 4.55)
        ax.axvline(P_C, color="b", ls="--", lw=0.8)
    fig.colorbar(sc, ax=axes[1], label="quench depth e")
    names = list(FEATURES)
    for region, c in zip(regions, ("k", "C0", "C3")):
        vals = [next((s["value"] for s in summary if s["claim"] == f"{region}: MAE(e), 5-NN from ({n}), other preparations"),
                     np.nan) for n in names]
        guess = next((s["value"] for s in summary if s["claim"] == f"{region}: MAE(e) of always guessing the mean"), np.nan)
        axes[2].plot(range(len(names)), vals, "o-", color=c, label=region)
        axes[2].axhline(guess, color=c, ls=":", lw=0.8)
    axes[2].set_xticks(range(len(names)))
    axes[2].set_xticklabels(names, rotation=20, fontsize=7)
    axes[2].set_ylabel("MAE(e), 5-NN across preparations (dotted: guess)")
    axes[2].legend(fontsize=6)
    n = len(sweeps.seeds8(args.quick))
    fig.suptitle(f"Claim (f): is the quench depth visible at equal ⟨p⟩? ({n} preparations per point)")
    fig.tight_layout()
    savefig(fig, "claim_f_quench_depth" + q)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
