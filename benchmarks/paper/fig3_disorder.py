"""Fig. 3a-d: var(p) and P(6) tell stretched from unstretched tissues at equal ⟨p⟩.

Paper claims checked (printed, and in ``fig3_summary.csv``):

* (a, b) representative unstretched and stretched tissues at ⟨p⟩ ≈ 3.83 (cells coloured by p);
* (c) for ⟨p⟩ <= 3.9 stretched tissues have a larger var(p) than unstretched ones;
* (d) at fixed ⟨p⟩, P(6) decreases with increasing stretch e;
* the pair (⟨p⟩, P(6)) determines (p0, e) uniquely.

"At equal ⟨p⟩" is made precise by comparing each stretched tissue with the unstretched curve
(preparation-only sweep, mean over seeds) interpolated at the stretched tissue's own ⟨p⟩.
Uniqueness is scored by nearest-neighbour recovery of (p0, e) from standardised (⟨p⟩, P(6)):
each tissue is matched to the nearest tissue of the *other* seed (a different preparation), and
by counting pairs of grid points with stretches 0.2 or more apart whose seed-mean (⟨p⟩, P(6))
lie within twice the typical seed-to-seed spread of each other.

Run: ``python benchmarks/paper/fig3_disorder.py [--quick] [--workers 2]``
"""

from __future__ import annotations

import numpy as np

import sweeps
from _common import (P_C, RESULTS, column, draw_network, grouped, network_path, ok, parser,
                     pyplot, run_sweep, savefig, write_rows)

P_TARGET = 3.83


def equal_p_comparison(stretched: list[dict], unstretched: list[dict], value: str, p_max=3.9):
    """value - unstretched(value at the same <p>), for stretched tissues with <p> <= p_max."""
    g_p = grouped(unstretched, ("p0",), "mean_p")
    g_v = grouped(unstretched, ("p0",), value)
    ref_p = np.array([v[0] for v in g_p.values()])
    ref_v = np.array([v[0] for v in g_v.values()])
    o = np.argsort(ref_p)
    ref_p, ref_v = ref_p[o], ref_v[o]
    mp, v = column(stretched, "mean_p"), column(stretched, value)
    m = (mp <= p_max) & (mp >= ref_p.min()) & (mp <= ref_p.max())
    return mp[m], v[m], np.interp(mp[m], ref_p, ref_v), m


def library_views_check() -> list[dict]:
    """Does the var(p) / P(6) signal survive imaging? Same comparison in the shipped library.

    The shipped ``static`` library measures every tissue as its exact network and as rendered,
    segmented images (views ``img16``, ``img24``, ``img36``). For each view, stretched tissues
    with ⟨p⟩ <= 3.9 are compared with that view's own unstretched curve at equal ⟨p⟩. Empty when
    no static library is shipped.
    """
    try:
        from cvtinfer.inference.library import Library
        table = Library.load("static").table
    except Exception as exc:  # noqa: BLE001 - no library shipped (yet): nothing to compare
        print(f"  (no shipped static library: {exc})")
        return []
    out = []
    for view in sorted(table["view"].unique()) if "view" in table else ["all"]:
        v = table if view == "all" else table[table["view"] == view]
        u = v[v["e"] == 0].groupby("p0")[["mean_p", "var_p", "p6"]].mean().sort_values("mean_p")
        st = v[(v["e"] > 0) & (v["mean_p"] <= 3.9) & (v["mean_p"] >= u["mean_p"].min())]
        if len(u) < 2 or st.empty:
            continue
        ref_v = np.interp(st["mean_p"], u["mean_p"], u["var_p"])
        ref_6 = np.interp(st["mean_p"], u["mean_p"], u["p6"])
        n = len(st)
        out += [
            {"claim": f"library view {view}: var_p above unstretched at equal <p> (<p> <= 3.9)",
             "value": int(np.sum(st["var_p"].to_numpy() > ref_v)), "n": n},
            {"claim": f"library view {view}: var_p ratio stretched/unstretched, median",
             "value": float(np.median(st["var_p"].to_numpy() / np.maximum(ref_v, 1e-12))), "n": n},
            {"claim": f"library view {view}: P6 below unstretched at equal <p>",
             "value": int(np.sum(st["p6"].to_numpy() < ref_6)), "n": n},
            {"claim": f"library view {view}: P6 stretched - unstretched, median",
             "value": float(np.median(st["p6"].to_numpy() - ref_6)), "n": n},
        ]
    return out


def main(argv=None) -> int:
    args = parser(__doc__.splitlines()[0]).parse_args(argv)
    cyc = ok(run_sweep(sweeps.csv_path("cyclic", args.quick), sweeps.cyclic_points(args.quick),
                       workers=args.workers, fresh=args.fresh, plot_only=args.plot_only))
    none = ok(run_sweep(sweeps.csv_path("none", args.quick), sweeps.none_points(args.quick),
                        workers=args.workers, plot_only=args.plot_only))
    if not cyc or not none:
        print("missing tissues: run without --plot-only")
        return 1
    stretched = [r for r in cyc if r["e"] > 0]
    e_all = column(stretched, "e")
    summary = []
    comp = {}
    for value in ("var_p", "p6"):
        mp, v, ref, m = equal_p_comparison(stretched, none, value)
        comp[value] = (mp, v, ref, e_all[m])
        above = int(np.sum(v > ref))
        summary.append({"claim": f"{value}: stretched above unstretched at equal <p> (<p> <= 3.9)",
                        "value": above, "n": int(m.sum())})
        if value == "var_p":
            ratio = v / np.maximum(ref, 1e-12)
            summary.append({"claim": "var_p ratio stretched/unstretched, median", "value": float(np.median(ratio)) if len(ratio) else float("nan"), "n": int(m.sum())})
        else:
            diff = v - ref
            summary.append({"claim": "P6 stretched - unstretched at equal <p>, median", "value": float(np.median(diff)) if len(diff) else float("nan"), "n": int(m.sum())})
            from scipy.stats import spearmanr
            if len(diff) > 2:
                summary.append({"claim": "Spearman(e, P6 residual) at equal <p>",
                                "value": float(spearmanr(e_all[m], diff).statistic), "n": int(m.sum())})
    # the same comparison for static stretch (cached sweep, if it was run)
    static = [r for r in ok(run_sweep(sweeps.csv_path("static", args.quick), sweeps.static_points(args.quick),
                                      plot_only=True)) if r["e"] > 0]
    if static:
        for value in ("var_p", "p6"):
            mp_s, v_s, ref_s, m_s = equal_p_comparison(static, none, value)
            summary.append({"claim": f"static stretch: {value} above unstretched at equal <p> (<p> <= 3.9)",
                            "value": int(np.sum(v_s > ref_s)), "n": int(m_s.sum())})
            if value == "var_p" and len(v_s):
                summary.append({"claim": "static stretch: var_p ratio stretched/unstretched, median",
                                "value": float(np.median(v_s / np.maximum(ref_s, 1e-12))), "n": int(m_s.sum())})
            elif len(v_s):
                summary.append({"claim": "static stretch: P6 stretched - unstretched at equal <p>, median",
                                "value": float(np.median(v_s - ref_s)), "n": int(m_s.sum())})
    summary += library_views_check()
    # uniqueness of (p0, e) given (<p>, P6): nearest tissue of another seed (LOO if one seed)
    from _collapse import nearest_neighbour_e
    p0, e = column(cyc, "p0"), column(cyc, "e")
    solid = p0 / np.sqrt(1 + e) < P_C
    summary.append({"claim": "baseline: MAE(e) of always guessing the mean e",
                    "value": float(np.mean(np.abs(e - e.mean()))), "n": len(e)})
    for feats in (("mean_p", "p6"), ("mean_p", "p6", "var_p", "delta_cvt")):
        pred = nearest_neighbour_e(cyc, feats)
        name = "(" + ",".join(feats) + ")"
        summary.append({"claim": f"1-NN across seeds from {name}: MAE(e)", "value": float(np.mean(np.abs(pred[:, 1] - e))), "n": len(e)})
        summary.append({"claim": f"1-NN across seeds from {name}: MAE(p0)", "value": float(np.mean(np.abs(pred[:, 0] - p0))), "n": len(e)})
        summary.append({"claim": f"1-NN across seeds from {name}: MAE(e), solid p0/sqrt(1+e)<3.81", "value": float(np.mean(np.abs(pred[solid, 1] - e[solid]))) if solid.any() else float("nan"), "n": int(solid.sum())})
        summary.append({"claim": f"1-NN across seeds from {name}: MAE(e), fluid", "value": float(np.mean(np.abs(pred[~solid, 1] - e[~solid]))) if (~solid).any() else float("nan"), "n": int((~solid).sum())})
        summary.append({"claim": f"1-NN across seeds from {name}: exact (p0,e) recovered", "value": int(np.sum(np.isclose(pred[:, 0], p0) & np.isclose(pred[:, 1], e))), "n": len(e)})
    # distinct grid points that are indistinguishable: seed-to-seed spread vs distance
    g_mp, g_p6 = grouped(cyc, ("p0", "e"), "mean_p"), grouped(cyc, ("p0", "e"), "p6")
    keys = list(g_mp)
    pts = np.array([[g_mp[k][0], g_p6[k][0]] for k in keys])
    spread = np.array([[g_mp[k][1], g_p6[k][1]] for k in keys]) * np.sqrt(2)   # s.d. from s.e. of 2
    tol = np.median(spread, axis=0) * 2 + 1e-12
    close = 0
    for i in range(len(keys)):
        for j in range(i + 1, len(keys)):
            if abs(keys[i][1] - keys[j][1]) >= 0.2 - 1e-9 and np.all(np.abs(pts[i] - pts[j]) <= tol):
                close += 1
    summary.append({"claim": "pairs of grid points with |de| >= 0.2 within 2x median seed s.d. in (<p>,P6)",
                    "value": close, "n": len(keys) * (len(keys) - 1) // 2})
    name = "fig3_summary" + ("_quick" if args.quick else "")
    write_rows(RESULTS / f"{name}.csv", [dict(scene="cyclic", p0=float("nan"), e=float("nan"), seed=0, **s)
                                        for s in summary])
    for s in summary:
        print(f"  {s['claim']}: {s['value']:.4g} (n={s['n']})")

    # ---- figure
    plt = pyplot()
    fig = plt.figure(figsize=(12, 7))
    gs = fig.add_gridspec(2, 4)
    from cvtinfer.geometry.network import Network
    picks = []
    for label, pool in (("unstretched", [r for r in none]), ("stretched", stretched)):
        best = min(pool, key=lambda r: abs(r["mean_p"] - P_TARGET))
        picks.append((label, best))
    for i, (label, r) in enumerate(picks):
        path = network_path(r["scene"], r["p0"], r["e"], r["seed"], args.quick)
        ax_l, ax_r = fig.add_subplot(gs[0, 2 * i]), fig.add_subplot(gs[0, 2 * i + 1])
        if path.exists():
            net = Network.load(path)
            p = net.cell_perimeter() / np.sqrt(net.cell_area())
            draw_network(ax_l, net, lw=0.5)
            coll = draw_network(ax_r, net, lw=0.3, values=p, cmap="coolwarm", vmin=3.6, vmax=4.2)
            fig.colorbar(coll, ax=ax_r, shrink=0.7, label="p")
        ax_l.set_title(f"({'ab'[i]}) {label}: p0={r['p0']:.2f}, e={r['e']:.1f}\n"
                       f"⟨p⟩={r['mean_p']:.3f}, var(p)={r['var_p']:.4f}, P(6)={r['p6']:.2f}", fontsize=8)
    cmap = plt.get_cmap("viridis")
    norm = plt.Normalize(0, max(0.5, float(e.max())))
    for j, (value, ylabel) in enumerate((("var_p", "var(p)"), ("p6", "P(6)"))):
        ax = fig.add_subplot(gs[1, 2 * j:2 * j + 2])
        g_p = grouped(none, ("p0",), "mean_p")
        g_v = grouped(none, ("p0",), value)
        rp = np.array([v[0] for v in g_p.values()])
        rv = np.array([v[0] for v in g_v.values()])
        o = np.argsort(rp)
        ax.plot(rp[o], rv[o], "k-", lw=1.2, label="unstretched (preparation only)")
        sc = ax.scatter(column(cyc, "mean_p"), column(cyc, value), c=e, cmap=cmap, norm=norm, s=16,
                        label="cyclic stretch")
        ax.axvline(P_C, color="b", ls="--", lw=0.8)
        ax.set_xlabel("⟨p⟩")
        ax.set_ylabel(ylabel)
        ax.set_title(f"({'cd'[j]}) {ylabel} against ⟨p⟩")
        if value == "var_p":
            ax.set_yscale("symlog", linthresh=1e-4)
        ax.legend(fontsize=7)
    fig.colorbar(sc, ax=fig.axes[-2:], label="e", shrink=0.8)
    savefig(fig, "fig3_disorder" + ("_quick" if args.quick else ""))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
