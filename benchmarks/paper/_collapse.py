"""Shared analysis of Fig. S3 (static stretch) and Fig. S4 (quench): collapse on p0/(1+e).

Both scenes have an exact effective shape index ``p0_eff = p0 / (1 + e)`` (stretch: areas grow
by (1+e)^2 at fixed P0; quench: P0 itself is lowered). The analysis scores

* the collapse of Δ_CVT on p0_eff against the unstretched curve, fluid and solid apart, next
  to the spread when plotted against p0 itself;
* ⟨p⟩ against p0_eff (in the fluid ⟨p⟩ = p0_eff; it cannot go below the honeycomb 3.722);
* the identifiability of e from (⟨p⟩, P(6)): nearest neighbour across seeds when the sweep has
  two or more seeds (predict each seed from the others), else leave-one-out over the grid.
"""

from __future__ import annotations

import numpy as np

from _common import P_C, P_HONEYCOMB, column, grouped, pyplot, savefig


def reference_curve(none_rows, value="delta_cvt"):
    g = grouped(none_rows, ("p0",), value)
    return np.array([k[0] for k in g]), np.array([v[0] for v in g.values()])


def rms_to_curve(x, y, rx, ry, mask):
    m = mask & (x >= rx.min()) & (x <= rx.max())
    if not m.any():
        return float("nan"), 0
    d = y[m] - np.interp(x[m], rx, ry)
    return float(np.sqrt(np.mean(d * d))), int(m.sum())


def nearest_neighbour_e(rows, features=("mean_p", "p6")):
    """Predicted (p0, e) for every row from the nearest row of a different seed (or LOO)."""
    X = np.column_stack([column(rows, f) for f in features])
    X = (X - X.mean(0)) / np.where(X.std(0) > 0, X.std(0), 1.0)
    seeds = np.array([r["seed"] for r in rows])
    target = np.column_stack([column(rows, "p0"), column(rows, "e")])
    d = np.linalg.norm(X[:, None] - X[None], axis=2)
    if len(set(seeds.tolist())) > 1:
        d[seeds[:, None] == seeds[None, :]] = np.inf
    else:
        np.fill_diagonal(d, np.inf)
    return target[np.argmin(d, axis=1)]


def analyse(rows, none_rows, scene: str) -> list[dict]:
    """Summary rows (claim, value, n) for a static or quench sweep."""
    p0, e, d, mp = (column(rows, k) for k in ("p0", "e", "delta_cvt", "mean_p"))
    pe = p0 / (1 + e)
    rx, ry = reference_curve(none_rows)
    out = []
    st = e > 0
    for label, x, m in (("vs p0 (no rescaling), stretched", p0, st),
                        ("vs p0/(1+e), fluid p0_eff>3.81", pe, st & (pe > P_C)),
                        ("vs p0/(1+e), solid p0_eff<3.81", pe, st & (pe < P_C))):
        v, n = rms_to_curve(x, d, rx, ry, m)
        out.append({"claim": f"Delta_CVT collapse RMS {label}", "value": v, "n": n})
    fl = pe > 3.9
    if fl.any():
        out.append({"claim": "fluid p0_eff>3.9: mean |<p> - p0/(1+e)|",
                    "value": float(np.mean(np.abs(mp[fl] - pe[fl]))), "n": int(fl.sum())})
    out.append({"claim": "min <p> over the sweep", "value": float(mp.min()), "n": len(mp)})
    how = "across seeds" if len({r["seed"] for r in rows}) > 1 else "leave-one-out (1 seed)"
    base = float(np.mean(np.abs(e - np.mean(e))))
    out.append({"claim": "baseline: MAE(e) of always guessing the mean e", "value": base, "n": len(e)})
    for feats in (("mean_p", "p6"), ("mean_p", "p6", "var_p", "delta_cvt")):
        pred = nearest_neighbour_e(rows, feats)
        solid = pe < P_C
        name = "(" + ",".join(feats) + ") " + how
        out.append({"claim": f"1-NN from {name}: MAE(e)",
                    "value": float(np.mean(np.abs(pred[:, 1] - e))), "n": len(e)})
        out.append({"claim": f"1-NN from {name}: MAE(e) solid",
                    "value": float(np.mean(np.abs(pred[solid, 1] - e[solid]))) if solid.any() else float("nan"),
                    "n": int(solid.sum())})
        out.append({"claim": f"1-NN from {name}: MAE(e) fluid",
                    "value": float(np.mean(np.abs(pred[~solid, 1] - e[~solid]))) if (~solid).any() else float("nan"),
                    "n": int((~solid).sum())})
        out.append({"claim": f"1-NN from {name}: MAE(p0)",
                    "value": float(np.mean(np.abs(pred[:, 0] - p0))), "n": len(e)})
    return out


def figure(rows, none_rows, scene: str, title: str, name: str, xlabel_eff: str):
    p0, e, d, mp, p6 = (column(rows, k) for k in ("p0", "e", "delta_cvt", "mean_p", "p6"))
    pe = p0 / (1 + e)
    rx, ry = reference_curve(none_rows)
    plt = pyplot()
    fig, axes = plt.subplots(1, 4, figsize=(15, 3.5))
    norm = plt.Normalize(0, max(0.5, float(e.max())))
    kw = dict(c=e, cmap="viridis", norm=norm, s=14)
    axes[0].scatter(p0, d, **kw)
    axes[0].set_xlabel("p0 (initial)")
    axes[0].set_ylabel("Δ_CVT")
    axes[0].set_title(f"{title}: against p0")
    axes[1].scatter(pe, d, **kw)
    axes[1].plot(rx, ry, "k-", lw=1.2, label="unstretched")
    axes[1].set_xlabel(xlabel_eff)
    axes[1].set_title("collapse on p0_eff")
    axes[1].legend(fontsize=7)
    axes[2].scatter(pe, mp, **kw)
    lim = [min(pe.min(), 3.5), max(pe.max(), 4.5)]
    axes[2].plot(lim, lim, color="gray", lw=0.8, label="⟨p⟩ = p0_eff")
    axes[2].axhline(P_HONEYCOMB, color="gray", ls=":", lw=0.8, label="honeycomb")
    axes[2].set_xlabel(xlabel_eff)
    axes[2].set_ylabel("⟨p⟩")
    axes[2].legend(fontsize=7)
    sc = axes[3].scatter(mp, p6, **kw)
    _, rp6 = reference_curve(none_rows, "p6")
    _, rmp = reference_curve(none_rows, "mean_p")
    o = np.argsort(rmp)
    axes[3].plot(rmp[o], rp6[o], "k-", lw=1.2, label="unstretched")
    axes[3].set_xlabel("⟨p⟩")
    axes[3].set_ylabel("P(6)")
    axes[3].set_title("(⟨p⟩, P(6)) by e")
    axes[3].legend(fontsize=7)
    for ax in axes[:3]:
        ax.axvline(P_C, color="b", ls="--", lw=0.8)
    fig.colorbar(sc, ax=axes, label="e", shrink=0.8)
    return savefig(fig, name)
