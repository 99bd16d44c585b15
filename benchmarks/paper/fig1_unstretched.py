"""Fig. 1 and Fig. S1: Δ_CVT and P(6) of unstretched homogeneous tissues against p0.

Paper claims checked (numbers printed and written to ``fig1_summary.csv``):

* Δ_CVT decreases monotonically as p0 decreases (3.7 <= p0 <= 4.5);
* it varies smoothly across the rigidity transition p0 = 3.81 (no sharp change);
* near p0 = 3.72 the network is a near-perfect CVT (nearly a honeycomb);
* S1: P(6) decreases with increasing p0.

Insets: VM networks (black) and the Voronoi tessellation of their centroids (red,
:func:`cvtinfer.geometry.voronoi.voronoi_tessellation`) at a few p0.

Run: ``python benchmarks/paper/fig1_unstretched.py [--quick] [--workers 2]``
"""

from __future__ import annotations

import numpy as np

import sweeps
from _common import (NETWORKS, P_C, P_HONEYCOMB, column, draw_network, grouped, network_path,
                     ok, parser, pyplot, read_rows, run_sweep, savefig, write_rows, RESULTS)

INSET_P0 = (3.7, 3.8, 4.0, 4.5)


def unstretched_curve(quick: bool, value: str = "delta_cvt", *, simulate: bool = True, workers: int = 1):
    """(p0, mean, sem) of ``value`` over the seeds of the unstretched sweep."""
    rows = ok(run_sweep(sweeps.csv_path("none", quick), sweeps.none_points(quick),
                        workers=workers, plot_only=not simulate))
    g = grouped(rows, ("p0",), value)
    p0 = np.array([k[0] for k in g])
    return p0, np.array([v[0] for v in g.values()]), np.array([v[1] for v in g.values()])


def smoothness(p0: np.ndarray, y: np.ndarray, at: float = P_C) -> dict:
    """Slopes left and right of ``at`` (linear fits over 0.1 each side) and the largest kink."""
    left = (p0 >= at - 0.1 - 1e-9) & (p0 <= at + 1e-9)
    right = (p0 >= at - 1e-9) & (p0 <= at + 0.1 + 1e-9)
    out = {}
    if left.sum() >= 2 and right.sum() >= 2:
        out["slope_left"] = float(np.polyfit(p0[left], y[left], 1)[0])
        out["slope_right"] = float(np.polyfit(p0[right], y[right], 1)[0])
    d2 = np.diff(y, 2) / np.diff(p0)[:-1] ** 2 if len(y) > 2 else np.array([])
    if d2.size:
        out["max_abs_second_diff"] = float(np.max(np.abs(d2)))
        out["p0_of_max_second_diff"] = float(p0[1:-1][np.argmax(np.abs(d2))])
    return out


def main(argv=None) -> int:
    args = parser(__doc__.splitlines()[0]).parse_args(argv)
    rows = ok(run_sweep(sweeps.csv_path("none", args.quick), sweeps.none_points(args.quick),
                        workers=args.workers, fresh=args.fresh, plot_only=args.plot_only))
    if not rows:
        print("no tissues: run without --plot-only")
        return 1
    stats = {v: grouped(rows, ("p0",), v) for v in ("delta_cvt", "p6", "mean_p", "var_p")}
    p0 = np.array([k[0] for k in stats["delta_cvt"]])
    dcvt = np.array([v[0] for v in stats["delta_cvt"].values()])
    dcvt_se = np.array([v[1] for v in stats["delta_cvt"].values()])
    p6 = np.array([v[0] for v in stats["p6"].values()])
    p6_se = np.array([v[1] for v in stats["p6"].values()])
    mp = np.array([v[0] for v in stats["mean_p"].values()])

    vor = ok(run_sweep(sweeps.csv_path("none_voronoi", args.quick), sweeps.none_voronoi_points(args.quick),
                       workers=args.workers, fresh=args.fresh, plot_only=args.plot_only))
    vstats = {v: grouped(vor, ("p0",), v) for v in ("delta_cvt", "p6", "mean_p")} if vor else {}

    # ---- claims
    steps = np.diff(dcvt)
    n_dec = int(np.sum(steps < 0))
    sm = smoothness(p0, dcvt)
    rho = float(np.corrcoef(p0, dcvt)[0, 1])
    from scipy.stats import spearmanr
    rho_s = float(spearmanr(p0, dcvt).statistic)
    rho_p6 = float(spearmanr(p0, p6).statistic)
    summary = [
        {"claim": "Delta_CVT at lowest p0", "p0": p0[0], "value": dcvt[0], "sem": dcvt_se[0]},
        {"claim": "Delta_CVT at highest p0", "p0": p0[-1], "value": dcvt[-1], "sem": dcvt_se[-1]},
        {"claim": "Spearman(p0, Delta_CVT)", "p0": "", "value": rho_s, "sem": ""},
        {"claim": "Pearson(p0, Delta_CVT)", "p0": "", "value": rho, "sem": ""},
        {"claim": "grid steps where Delta_CVT falls as p0 rises", "p0": "", "value": n_dec,
         "sem": f"of {len(steps)}"},
        {"claim": "slope dDelta/dp0 left of 3.81", "p0": "", "value": sm.get("slope_left"), "sem": ""},
        {"claim": "slope dDelta/dp0 right of 3.81", "p0": "", "value": sm.get("slope_right"), "sem": ""},
        {"claim": "max |second difference|", "p0": sm.get("p0_of_max_second_diff"),
         "value": sm.get("max_abs_second_diff"), "sem": ""},
        {"claim": "P(6) at lowest p0", "p0": p0[0], "value": p6[0], "sem": p6_se[0]},
        {"claim": "P(6) at highest p0", "p0": p0[-1], "value": p6[-1], "sem": p6_se[-1]},
        {"claim": "Spearman(p0, P6)", "p0": "", "value": rho_p6, "sem": ""},
        {"claim": "<p> at lowest p0", "p0": p0[0], "value": mp[0], "sem": ""},
        {"claim": "<p> at highest p0", "p0": p0[-1], "value": mp[-1], "sem": ""},
    ]
    if vstats:
        vp0 = [k[0] for k in vstats["delta_cvt"]]
        for i in (0, len(vp0) - 1):
            k = (vp0[i],)
            summary.append({"claim": "Voronoi start: Delta_CVT", "p0": vp0[i], "value": vstats["delta_cvt"][k][0],
                            "sem": vstats["delta_cvt"][k][1]})
            summary.append({"claim": "Voronoi start: P(6)", "p0": vp0[i], "value": vstats["p6"][k][0],
                            "sem": vstats["p6"][k][1]})
            summary.append({"claim": "Voronoi start: <p>", "p0": vp0[i], "value": vstats["mean_p"][k][0],
                            "sem": vstats["mean_p"][k][1]})
    name = "fig1_summary" + ("_quick" if args.quick else "")
    write_rows(RESULTS / f"{name}.csv", [dict(scene="none", p0=r["p0"] if r["p0"] != "" else float("nan"),
                                              e=0.0, seed=0, **{k: v for k, v in r.items() if k != "p0"})
                                         for r in summary])
    print(f"{'p0':>6} {'Delta_CVT':>10} {'sem':>8} {'P(6)':>7} {'<p>':>7} {'var(p)':>9}")
    for i, p in enumerate(p0):
        print(f"{p:>6.2f} {dcvt[i]:>10.4f} {dcvt_se[i]:>8.4f} {p6[i]:>7.3f} {mp[i]:>7.4f} "
              f"{list(stats['var_p'].values())[i][0]:>9.5f}")
    for r in summary:
        print(f"  {r['claim']}: {r['value']}" + (f" (p0={r['p0']})" if r["p0"] != "" else ""))

    # ---- Fig. 1
    plt = pyplot()
    fig = plt.figure(figsize=(9, 6))
    gs = fig.add_gridspec(2, len(INSET_P0), height_ratios=[1, 1.6])
    seed = int(min(r["seed"] for r in rows))
    for i, ip0 in enumerate(INSET_P0):
        ax = fig.add_subplot(gs[0, i])
        path = network_path("none", ip0, 0.0, seed, args.quick)
        if not path.exists():
            ax.set_axis_off()
            continue
        from cvtinfer.geometry.voronoi import voronoi_tessellation
        from cvtinfer.geometry.network import Network
        if next((r for r in rows if abs(r["p0"] - ip0) < 1e-9 and r["seed"] == seed), None) is None:
            ax.set_axis_off()
            continue
        net = Network.load(path)
        draw_network(ax, voronoi_tessellation(net.cell_centroid(), box=net.box), color="r", lw=0.5)
        draw_network(ax, net, color="k", lw=0.5)
        r = next(r for r in rows if abs(r["p0"] - ip0) < 1e-9 and r["seed"] == seed)
        ax.set_title(f"p0 = {ip0:.2f}\nΔ_CVT = {r['delta_cvt']:.3f}", fontsize=8)
    ax = fig.add_subplot(gs[1, :])
    ax.errorbar(p0, dcvt, yerr=dcvt_se, fmt="o-", color="k", ms=4, capsize=2,
                label=f"VM, N = {int(rows[0]['n_cells'])}, {len({r['seed'] for r in rows})} seeds (mean ± s.e.)")
    if vstats:
        vp0 = np.array([k[0] for k in vstats["delta_cvt"]])
        ax.errorbar(vp0, [v[0] for v in vstats["delta_cvt"].values()],
                    yerr=[v[1] for v in vstats["delta_cvt"].values()], fmt="s--", color="tab:orange",
                    ms=3, capsize=2, label="random Voronoi start instead of honeycomb (not in the paper)")
    ax.axvline(P_C, color="b", ls="--", label="p0 = 3.81")
    ax.axvline(P_HONEYCOMB, color="gray", ls=":", label="honeycomb 3.722")
    ax.set_xlabel("p0")
    ax.set_ylabel("Δ_CVT")
    ax.legend(fontsize=8)
    ax.set_title("Fig. 1: deviation from the centroidal Voronoi tessellation, unstretched")
    savefig(fig, "fig1_delta_cvt_vs_p0" + ("_quick" if args.quick else ""))

    # ---- Fig. S1
    fig, axes = plt.subplots(1, 2, figsize=(8, 3.2))
    axes[0].errorbar(p0, p6, yerr=p6_se, fmt="o-", color="k", ms=4, capsize=2, label="honeycomb start")
    if vstats:
        axes[0].plot(vp0, [v[0] for v in vstats["p6"].values()], "s--", color="tab:orange", ms=3,
                     label="Voronoi start")
        axes[1].plot(vp0, [v[0] for v in vstats["mean_p"].values()], "s--", color="tab:orange", ms=3,
                     label="⟨p⟩, Voronoi start")
    axes[0].legend(fontsize=8)
    axes[0].axvline(P_C, color="b", ls="--")
    axes[0].set_xlabel("p0")
    axes[0].set_ylabel("P(6)")
    axes[0].set_title("Fig. S1: hexagon fraction")
    axes[1].plot(p0, mp, "o-", color="k", ms=4, label="⟨p⟩")
    axes[1].plot(p0, p0, color="gray", lw=0.8, label="⟨p⟩ = p0")
    axes[1].axhline(P_HONEYCOMB, color="gray", ls=":", label="honeycomb")
    axes[1].axvline(P_C, color="b", ls="--")
    axes[1].set_xlabel("p0")
    axes[1].set_ylabel("⟨p⟩")
    axes[1].legend(fontsize=8)
    axes[1].set_title("rigidity curve (check)")
    fig.tight_layout()
    savefig(fig, "figS1_p6_vs_p0" + ("_quick" if args.quick else ""))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
