"""Item 4 of issue 16: the re-check of docs/paper.md, with 8 independent preparations per point.

* claim 5 (stretch lowers Δ_CVT at fixed p0): steps in e per preparation (each seed branched into
  every e) against steps between *different* preparations;
* claims 12 and 13 (E_q steepness against P(6); stretched against unstretched of the same
  preparation), on the solid tissues (⟨p⟩ < 3.81) of ``cyclic8`` (honeycomb start) and
  ``cyclic8_vor`` (random Voronoi start), with the exact small-σ steepness ``eq_curvature`` and
  the Monte-Carlo ``eq_steepness``;
* claim 16 (cyclic = static of √(1+e) − 1, not e/2) and claim 8b (⟨p⟩ against p0_eff) with 8
  preparations;
* the Δ_CVT convention: the swapped-junction rule of ``docs/observables.md`` against two others
  (every entry to the nearest vertex of its cell's Voronoi region; swapped entries left out),
  computed here independently with scipy;
* the share of Δ_CVT entries that fall back to the nearest-vertex rule in the shipped ``static``
  library (exact networks).

Run: ``python benchmarks/paper/recheck.py [--quick] [--workers 2]``
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
from scipy.stats import spearmanr

import sweeps
from _common import P_C, RESULTS, ROOT, column, ok, parser, pyplot, read_rows, run_sweep, savefig, tissue_path, write_rows


# ------------------------------------------------------------------------------------- claim 5
def monotone_steps(rows):
    """(steps down, steps) per preparation and between different preparations."""
    by = {}
    for r in rows:
        by.setdefault(r["p0"], {}).setdefault(r["e"], {})[r["seed"]] = r["delta_cvt"]
    same = [0, 0]
    other = [0, 0]
    for p0, es in by.items():
        ev = sorted(es)
        for a, b in zip(ev, ev[1:]):
            for s, v in es[a].items():
                if s in es[b]:
                    same[0] += es[b][s] < v
                    same[1] += 1
                for s2, w in es[b].items():
                    if s2 != s:
                        other[0] += w < v
                        other[1] += 1
    return same, other


# ------------------------------------------------------------------------------------- claims 12, 13
def steepness_pairs(rows, key):
    base = {(r["p0"], r["seed"]): r for r in rows if r["e"] == 0 and r["mean_p"] < P_C}
    return [(r[key] / base[(r["p0"], r["seed"])][key], r) for r in rows
            if r["e"] > 0 and r["mean_p"] < P_C and (r["p0"], r["seed"]) in base]


def bootstrap_median(x, rng, n=2000):
    x = np.asarray(x)
    b = np.median(rng.choice(x, size=(n, len(x)), replace=True), axis=1)
    return np.percentile(b, [5, 95])


# ------------------------------------------------------------------------------------- Δ_CVT conventions
def dcvt_conventions(tissue) -> dict:
    """Δ_CVT with three rules for the entries whose vertex has no Voronoi vertex of the same cells."""
    from scipy.spatial import Delaunay

    from cvtinfer.geometry.network import Network
    from cvtinfer.observables.summary import measure

    net = Network.from_tissue(tissue)
    official = measure(net)["delta_cvt"]
    box = np.asarray(tissue.box[:2], float)
    cells = tissue.cells()
    C = len(cells)
    cent = np.mod(net.cell_centroid(), box)
    area = np.asarray(net.cell_area())
    # the central copy first: its indices are 0 .. C-1, and its triangles are far from the tiling's hull
    shifts = np.array([(0, 0)] + [(i, j) for i in (-1, 0, 1) for j in (-1, 0, 1) if (i, j) != (0, 0)], float) * box
    pts = np.concatenate([cent + s for s in shifts])
    ids = np.tile(np.arange(C), len(shifts))
    tri = Delaunay(pts)
    simp = tri.simplices
    keep = (simp < C).any(axis=1)   # triangles touching the central copy
    simp = simp[keep]
    a, b, c = pts[simp[:, 0]], pts[simp[:, 1]], pts[simp[:, 2]]
    d = 2 * (a[:, 0] * (b[:, 1] - c[:, 1]) + b[:, 0] * (c[:, 1] - a[:, 1]) + c[:, 0] * (a[:, 1] - b[:, 1]))
    ux = ((a * a).sum(1) * (b[:, 1] - c[:, 1]) + (b * b).sum(1) * (c[:, 1] - a[:, 1]) + (c * c).sum(1) * (a[:, 1] - b[:, 1])) / d
    uy = ((a * a).sum(1) * (c[:, 0] - b[:, 0]) + (b * b).sum(1) * (a[:, 0] - c[:, 0]) + (c * c).sum(1) * (b[:, 0] - a[:, 0])) / d
    cc = np.column_stack([ux, uy])
    triples = {}
    region = {k: [] for k in range(C)}
    for t, s in enumerate(simp):
        key = tuple(sorted(ids[s]))
        triples.setdefault(key, []).append(cc[t])
        for v in s:
            if v < C:
                region[int(v)].append(cc[t])
    region = {k: np.array(v) for k, v in region.items()}
    vcells = {}
    for ci, idx in enumerate(cells):
        for v in idx:
            vcells.setdefault(int(v), []).append(ci)

    def mi(dv):
        return dv - box * np.round(dv / box)

    per_nearest, per_matched = np.zeros(C), np.zeros(C)
    n_unmatched = 0
    n_total = 0
    for ci, idx in enumerate(cells):
        dn, dm = [], []
        for v in idx:
            r = tissue.vertices[v]
            reg = region[ci]
            dn.append(np.min(np.hypot(*mi(reg - r).T)))
            key = tuple(sorted(vcells[int(v)]))
            n_total += 1
            if key in triples:
                dm.append(np.min(np.hypot(*mi(np.array(triples[key]) - r).T)))
            else:
                n_unmatched += 1
        per_nearest[ci] = np.mean(dn) / np.sqrt(area[ci])
        per_matched[ci] = (np.mean(dm) / np.sqrt(area[ci])) if dm else np.nan
    return {"delta_cvt": official, "delta_nearest": float(np.mean(per_nearest)),
            "delta_matched_only": float(np.nanmean(per_matched)), "frac_unmatched": n_unmatched / n_total}


def main(argv=None) -> int:
    args = parser(__doc__.splitlines()[0]).parse_args(argv)
    q = "_quick" if args.quick else ""
    kw = dict(workers=args.workers, plot_only=args.plot_only)
    cyc = ok(run_sweep(sweeps.csv_path("cyclic8", args.quick), sweeps.cyclic8_points(args.quick), **kw))
    cyv = ok(run_sweep(sweeps.csv_path("cyclic8_vor", args.quick), sweeps.cyclic8_points(args.quick, "voronoi"), **kw))
    sta = ok(run_sweep(sweeps.csv_path("static8", args.quick), sweeps.static8_points(args.quick), **kw))
    sur = ok(run_sweep(sweeps.csv_path("surrogate8", args.quick), sweeps.surrogate8_points(args.quick), **kw))
    half = ok(run_sweep(sweeps.csv_path("half8", args.quick), sweeps.half8_points(args.quick), **kw))
    rng = np.random.default_rng(0)
    summary = []

    def add(claim, value, n, **extra):
        summary.append({"claim": claim, "value": float(value), "n": int(n), **extra})

    # claim 5
    for name, rows in (("cyclic8", cyc), ("static8", sta),
                       ("surrogate8 (p0 <= 4.5, e <= 0.5)", [r for r in sur if r["p0"] <= 4.5 + 1e-9 and r["e"] <= 0.5 + 1e-9])):
        same, other = monotone_steps(rows)
        if same[1]:
            add(f"claim 5, {name}: Δ_CVT falls at a step in e, same preparation (branched)", same[0] / same[1], same[1])
        if other[1]:
            add(f"claim 5, {name}: ... between different preparations", other[0] / other[1], other[1])
    # claims 12, 13
    for name, rows in (("honeycomb start", cyc), ("Voronoi start", cyv)):
        solid = [r for r in rows if r["mean_p"] < P_C]
        if len(solid) > 3:
            add(f"claim 12, {name}: Spearman(P(6), eq_curvature), solid cyclic tissues",
                spearmanr(column(solid, "p6"), column(solid, "eq_curvature")).statistic, len(solid),
                preparations=len({(r["p0"], r["seed"]) for r in solid}))
        for key in ("eq_curvature", "eq_steepness"):
            pr = steepness_pairs(rows, key)
            if pr:
                ratio = np.array([x for x, _ in pr])
                lo, hi = bootstrap_median(ratio, rng)
                add(f"claim 13, {name}: {key} stretched / unstretched, same preparation: fraction > 1",
                    np.mean(ratio > 1), len(ratio), preparations=len({(r['p0'], r['seed']) for _, r in pr}))
                add(f"claim 13, {name}: ... median ratio (5-95 % bootstrap {lo:.4f}-{hi:.4f})", np.median(ratio), len(ratio))
    # claim 16
    sur_at = {(r["p0"], r["e"], r["seed"]): r for r in sur}
    half_at = {(r["p0"], round(2 * r["e"], 9), r["seed"]): r for r in half}
    for region, sel in (("fluid p0/sqrt(1+e) > 3.9", lambda r: r["p0"] / np.sqrt(1 + r["e"]) > 3.9),
                        ("solid p0/sqrt(1+e) < 3.81", lambda r: r["p0"] / np.sqrt(1 + r["e"]) < P_C)):
        pairs = [(r, sur_at.get((r["p0"], r["e"], r["seed"])), half_at.get((r["p0"], r["e"], r["seed"])))
                 for r in cyc if r["e"] > 0 and sel(r)]
        pairs = [p for p in pairs if p[1] is not None and p[2] is not None]
        for k in ("mean_p", "delta_cvt", "p6"):
            if pairs:
                add(f"claim 16, {region}: mean |cyclic - static(sqrt(1+e)-1)| in {k}",
                    np.mean([abs(a[k] - b[k]) for a, b, _ in pairs]), len(pairs))
                add(f"claim 16, {region}: mean |cyclic - static(e/2)| in {k}",
                    np.mean([abs(a[k] - c[k]) for a, _, c in pairs]), len(pairs))
        if pairs and region.startswith("fluid"):
            add(f"claim 16, {region}: mean <p> - p0/sqrt(1+e) (cyclic)",
                np.mean([a["mean_p"] - a["p0"] / np.sqrt(1 + a["e"]) for a, _, _ in pairs]), len(pairs))
            add(f"claim 16, {region}: mean <p> - p0/(1+e/2) (cyclic)",
                np.mean([a["mean_p"] - a["p0"] / (1 + a["e"] / 2) for a, _, _ in pairs]), len(pairs))
    # claim 8b
    for name, rows, pe in (("cyclic8, p0/sqrt(1+e)", cyc, lambda r: r["p0"] / np.sqrt(1 + r["e"])),
                           ("surrogate8, p0/sqrt(1+e)", sur, lambda r: r["p0"] / np.sqrt(1 + r["e"])),
                           ("static8, p0/(1+e)", sta, lambda r: r["p0"] / (1 + r["e"]))):
        st = [r for r in rows if r["e"] > 0]
        x = np.array([pe(r) for r in st])
        d = column(st, "mean_p") - x
        for lo, hi in ((3.72, 3.81), (3.81, 3.9), (3.9, 10)):
            m = (x >= lo) & (x < hi)
            if m.any():
                add(f"claim 8b, {name}: <p> - p0_eff for p0_eff in [{lo}, {hi})", np.mean(d[m]), m.sum(),
                    sd=float(np.std(d[m])))
    # Δ_CVT conventions on unstretched tissues (surrogate8 e = 0: p0 3.7-5.3)
    conv_path = RESULTS / f"recheck_dcvt_conventions{q}.csv"
    conv = [] if args.fresh else read_rows(conv_path)
    done = {(r["p0"], r["seed"]) for r in conv}
    import sim

    for r in [r for r in sur if r["e"] == 0]:
        if (r["p0"], r["seed"]) in done or args.plot_only:
            continue
        path = tissue_path("static_surrogate", r["p0"], 0.0, r["seed"], args.quick)
        if Path(path).exists():
            conv.append(dict(scene="static_surrogate", p0=r["p0"], e=0.0, seed=r["seed"],
                             **dcvt_conventions(sim.Tissue.load(path))))
    if conv:
        write_rows(conv_path, conv)
        p0 = column(conv, "p0")
        for lo, hi in ((3.7, 3.81), (3.81, 4.2), (4.2, 4.6), (4.6, 5.4)):
            m = (p0 >= lo) & (p0 < hi)
            if m.any():
                for alt in ("delta_nearest", "delta_matched_only"):
                    dd = column(conv, alt)[m] - column(conv, "delta_cvt")[m]
                    add(f"Δ_CVT convention, p0 in [{lo}, {hi}): {alt} - official, mean (min, max)", np.mean(dd), m.sum(),
                        min=float(dd.min()), max=float(dd.max()))
                add(f"Δ_CVT convention, p0 in [{lo}, {hi}): official Δ_CVT, mean", np.mean(column(conv, "delta_cvt")[m]),
                    m.sum())
                add(f"Δ_CVT convention, p0 in [{lo}, {hi}): share of entries without a Voronoi vertex of the same cells",
                    np.mean(column(conv, "frac_unmatched")[m]), m.sum())
    # fallback share in the shipped static library
    lib = read_rows(ROOT / "models" / "static.csv") if (ROOT / "models" / "static.csv").exists() else []
    ex = [r for r in lib if r.get("view") == "exact"]
    if ex:
        pe = np.array([r["p0"] / (1 + r["e"]) for r in ex])
        fb = column(ex, "dcvt_frac_fallback")
        for lo, hi in ((0, 3.81), (3.81, 4.2), (4.2, 4.6), (4.6, 5.0), (5.0, 9)):
            m = (pe >= lo) & (pe < hi)
            if m.any():
                add(f"shipped static library, exact networks, p0_eff in [{lo}, {hi}): dcvt_frac_fallback mean (max)",
                    fb[m].mean(), m.sum(), max=float(fb[m].max()))
    write_rows(RESULTS / f"recheck_summary{q}.csv", [dict(scene="recheck", p0=np.nan, e=np.nan, seed=0, **s) for s in summary])
    for s in summary:
        print(f"  {s['claim']}: {s['value']:.4g} (n={s['n']})")

    plt = pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    for (name, rows), c in zip((("honeycomb start", cyc), ("Voronoi start", cyv)), ("C0", "C1")):
        pr = steepness_pairs(rows, "eq_curvature")
        if pr:
            axes[0].scatter([r["e"] + (0.01 if c == "C1" else 0) for _, r in pr], [x for x, _ in pr], s=12, color=c,
                            label=f"{name} ({len(pr)} pairs)")
    axes[0].axhline(1, color="k", lw=0.8)
    axes[0].set_xlabel("e (cyclic)")
    axes[0].set_ylabel("E_q curvature: stretched / same preparation unstretched")
    axes[0].set_title("claim 13", fontsize=8)
    axes[0].legend(fontsize=7)
    solid = [r for r in cyc + cyv if r["mean_p"] < P_C]
    if solid:
        axes[1].scatter(column(solid, "p6"), column(solid, "eq_curvature"), c=column(solid, "e"), s=10, cmap="viridis")
        axes[1].set_xlabel("P(6)")
        axes[1].set_ylabel("eq_curvature")
        axes[1].set_title("claim 12 (solid cyclic tissues, both starts)", fontsize=8)
    if conv:
        o = np.argsort(column(conv, "p0"))
        for k, lab in (("delta_cvt", "swapped-junction rule (ours)"), ("delta_nearest", "nearest Voronoi vertex"),
                       ("delta_matched_only", "swapped entries left out")):
            axes[2].plot(column(conv, "p0")[o], column(conv, k)[o], ".", ms=4, label=lab)
        axes[2].set_xlabel("p0 (unstretched)")
        axes[2].set_ylabel("Δ_CVT")
        axes[2].set_title("Δ_CVT conventions", fontsize=8)
        axes[2].legend(fontsize=7)
    fig.suptitle("Re-check of docs/paper.md with 8 preparations per point")
    fig.tight_layout()
    savefig(fig, "recheck" + q)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
