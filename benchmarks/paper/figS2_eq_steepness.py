"""Fig. S2: steepness of the quantizer energy under centroid perturbation, against P(6).

The supplement: for all cyclic-stretch tissues in the observable solid (⟨p⟩ < 3.81), perturb
every centroid by Gaussian noise of standard deviation σ (a fraction of the cell size), take
the Voronoi tessellation of the perturbed generators and the fractional change of E_q,
averaged over 100 repeats; "as isotropy decreases, measured by P(6), the local steepness of
E_q increases". Unstretched solid tissues are shown alongside (the main text says they sit in
shallower minima).

Uses :func:`cvtinfer.observables.quantizer.eq_steepness` (antithetic pairs: 50 pairs = 100 Voronoi diagrams,
``--quick``: 10 pairs) on the centroids of the kept network files of the cyclic and
unstretched sweeps. Results cached in ``figS2_eq_steepness.csv``.

Run: ``python benchmarks/paper/figS2_eq_steepness.py [--quick]`` (after fig2 / fig1 sweeps)
"""

from __future__ import annotations

import time

import numpy as np

import sweeps
from _common import (P_C, RESULTS, network_path, ok, parser, pyplot, read_rows, run_sweep,
                     savefig, write_rows)

SIGMAS = (0.02, 0.05, 0.1)


def main(argv=None) -> int:
    args = parser(__doc__.splitlines()[0]).parse_args(argv)
    from cvtinfer.observables.quantizer import eq_steepness
    from cvtinfer.geometry.network import Network

    cyc = ok(run_sweep(sweeps.csv_path("cyclic", args.quick), sweeps.cyclic_points(args.quick),
                       workers=args.workers, plot_only=args.plot_only))
    none = ok(run_sweep(sweeps.csv_path("none", args.quick), sweeps.none_points(args.quick),
                        workers=args.workers, plot_only=args.plot_only))
    solid = [r for r in cyc + none if r["mean_p"] < P_C]
    out_path = RESULTS / f"figS2_eq_steepness{'_quick' if args.quick else ''}.csv"
    cached = {} if args.fresh else {(r["scene"], r["p0"], r["e"], r["seed"], r["sigma"]): r
                                    for r in read_rows(out_path)}
    pairs = 10 if args.quick else 50
    rows = []
    t0 = time.perf_counter()
    for r in solid:
        path = network_path(r["scene"], r["p0"], r["e"], r["seed"], args.quick)
        net = None
        for sigma in SIGMAS:
            key = (r["scene"], r["p0"], r["e"], r["seed"], sigma)
            if key in cached:
                rows.append(cached[key])
                continue
            if args.plot_only or not path.exists():
                continue
            net = net or Network.load(path)
            # (steepness, [curvature,] eq0): the small-sigma curvature came in a later version
            steep, *rest = eq_steepness(net.cell_centroid(), box=net.box, sigma=sigma,
                                        pairs=pairs, seed=1)
            eq0, curvature = rest[-1], (rest[0] if len(rest) > 1 else float("nan"))
            rows.append({"scene": r["scene"], "p0": r["p0"], "e": r["e"], "seed": r["seed"],
                         "sigma": sigma, "steepness": steep, "curvature": curvature, "eq0": eq0, "p6": r["p6"],
                         "mean_p": r["mean_p"], "var_p": r["var_p"], "pairs": pairs})
    print(f"E_q steepness of {len(solid)} solid tissues x {len(SIGMAS)} sigmas: "
          f"{time.perf_counter() - t0:.1f} s")
    if not rows:
        print("nothing to plot")
        return 1
    write_rows(out_path, rows)
    from scipy.stats import spearmanr
    summary = []
    for sigma in SIGMAS:
        for label, scenes in (("cyclic", {"cyclic"}), ("all", {"cyclic", "none"})):
            sel = [x for x in rows if x["sigma"] == sigma and x["scene"] in scenes]
            if len(sel) > 2:
                rho = float(spearmanr([x["p6"] for x in sel], [x["steepness"] for x in sel]).statistic)
                summary.append({"claim": f"Spearman(P6, steepness), sigma={sigma}, {label}",
                                "value": rho, "n": len(sel)})
        c = [x["steepness"] for x in rows if x["sigma"] == sigma and x["scene"] == "cyclic" and x["e"] > 0]
        u = [x["steepness"] for x in rows if x["sigma"] == sigma and (x["scene"] == "none" or x["e"] == 0)]
        if c and u:
            summary.append({"claim": f"mean steepness stretched / unstretched, sigma={sigma}",
                            "value": float(np.mean(c) / np.mean(u)), "n": len(c) + len(u)})
    # same preparation (p0, seed), solid both unstretched and stretched: does stretch deepen the minimum?
    base = {(x["p0"], x["seed"], x["sigma"]): x for x in rows if x["scene"] == "cyclic" and x["e"] == 0}
    for sigma in SIGMAS:
        pairs_ = [(x, base[(x["p0"], x["seed"], sigma)]) for x in rows
                  if x["scene"] == "cyclic" and x["e"] > 0 and x["sigma"] == sigma
                  and (x["p0"], x["seed"], sigma) in base]
        if pairs_:
            r_ = np.array([a["steepness"] / b["steepness"] for a, b in pairs_])
            summary.append({"claim": f"steepness stretched / unstretched, same preparation (p0,seed), sigma={sigma}: median",
                            "value": float(np.median(r_)), "n": len(r_)})
            summary.append({"claim": f"  ... fraction > 1, sigma={sigma}", "value": float(np.mean(r_ > 1)), "n": len(r_)})
            if sigma == SIGMAS[0] and all(np.isfinite(a.get("curvature", np.nan)) for a, _ in pairs_):
                c_ = np.array([a["curvature"] / b["curvature"] for a, b in pairs_])
                summary.append({"claim": "exact curvature stretched / unstretched, same preparation: median",
                                "value": float(np.median(c_)), "n": len(c_)})
        sel = [x for x in rows if x["sigma"] == sigma]
        if len(sel) > 2 and all(np.isfinite(x.get("curvature", np.nan)) for x in sel) and sigma == SIGMAS[0]:
            summary.append({"claim": "Spearman(P6, exact curvature), all",
                            "value": float(spearmanr([x["p6"] for x in sel], [x["curvature"] for x in sel]).statistic),
                            "n": len(sel)})
    write_rows(RESULTS / f"figS2_summary{'_quick' if args.quick else ''}.csv",
               [dict(scene="cyclic", p0=float("nan"), e=float("nan"), seed=0, **s) for s in summary])
    for s in summary:
        print(f"  {s['claim']}: {s['value']:.4g} (n={s['n']})")

    plt = pyplot()
    fig, axes = plt.subplots(1, len(SIGMAS), figsize=(4 * len(SIGMAS), 3.3))
    for ax, sigma in zip(axes, SIGMAS):
        for label, marker, pick in (("cyclic, e > 0", "o", lambda x: x["scene"] == "cyclic" and x["e"] > 0),
                                    ("unstretched", "s", lambda x: x["scene"] == "none" or x["e"] == 0)):
            sel = [x for x in rows if x["sigma"] == sigma and pick(x)]
            if sel:
                sc = ax.scatter([x["p6"] for x in sel], [x["steepness"] for x in sel], marker=marker,
                                c=[x["e"] for x in sel], cmap="viridis", vmin=0, vmax=0.5, s=18,
                                edgecolors="k", linewidths=0.3, label=label)
        ax.set_xlabel("P(6)")
        ax.set_ylabel("ΔE_q / E_q0")
        ax.set_title(f"σ = {sigma} √Ā")
        ax.legend(fontsize=7)
    fig.suptitle("Fig. S2: E_q steepness of solid tissues (⟨p⟩ < 3.81)")
    fig.tight_layout()
    savefig(fig, "figS2_eq_steepness" + ("_quick" if args.quick else ""))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
