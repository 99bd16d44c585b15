"""Claim (g): the mean-field landscape — a gapped minimum at m = 0 for t > 0, a finite-strain minimum for t < 0.

The paper's single-cell mean field treats every cell as an area-preserving affine deformation D
of a regular n-gon, with ``m² = (2/5)(‖D‖² − 2)`` and ``E_cell = ½ α t m² + ¼ β m⁴``, ``t ∝ p_c − p0``.
Exactly (unit area, ``K_P``): ``E_cell(m) = (P(D) − P0)²`` with ``P(D) = P_reg(n)(1 + (15/32) m² + …)``,
so the single cell's t changes sign at ``p0 = p_reg(n)`` (3.812, 3.722, 3.672 for n = 5, 6, 7), and
for ``p0 > p_reg(n)`` the minimum sits at the m* where ``P(D) = P0``.

Against simulated tissues (the ``rigid_none`` tissues, honeycomb and Voronoi starts, 8
preparations per p0, each relaxed with FIRE):

* every cell's m from its area-moment tensor J (for ``y = D x``, ``‖D‖² = tr J / sqrt(det J)``, exact
  for an affinely deformed regular polygon): is ``m = 0`` in the solid and ``m = m*(p0, n)`` in the
  fluid?
* how much of a cell's shape index above its regular n-gon's, ``p − p_reg(n)``, its affine part
  ``p_aff(n, m) − p_reg(n)`` explains (1 in the mean field);
* the tissue's shear modulus G(p0) against the mean field's ``G ∝ t ∝ (p_c − p0)``.

Run: ``python benchmarks/paper/claim_g_mean_field.py [--quick] [--workers 2]``
"""

from __future__ import annotations

import functools
import math
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

import sweeps
from _common import P_C, P_HONEYCOMB, RESULTS, grouped, ok, parser, pyplot, read_rows, run_sweep, savefig, tissue_path, write_rows

N_THETA = 24


def p_reg(n):
    return math.sqrt(4 * n * math.tan(math.pi / n))


def p_affine(n: int, m2: float) -> float:
    """Shape index of a regular n-gon deformed by an area-preserving D with (2/5)(‖D‖² − 2) = m²,
    averaged over the polygon's orientation relative to D's axes."""
    t = 2.0 + 2.5 * m2
    lam = (t + math.sqrt(max(t * t - 4.0, 0.0))) / 2.0
    Dm = np.diag([math.sqrt(lam), 1.0 / math.sqrt(lam)])
    R = math.sqrt(2.0 / (n * math.sin(2 * math.pi / n)))
    out = []
    for th in np.linspace(0, 2 * math.pi / n, N_THETA, endpoint=False):
        ang = th + 2 * math.pi * np.arange(n) / n
        v = R * np.column_stack([np.cos(ang), np.sin(ang)]) @ Dm.T
        out.append(np.linalg.norm(np.roll(v, -1, 0) - v, axis=1).sum())
    return float(np.mean(out))


@functools.lru_cache(maxsize=None)
def m_star2(n: int, p0: float) -> float:
    """The mean field's finite-strain minimum: m² with p_affine(n, m²) = p0 (0 when p0 <= p_reg(n))."""
    if p0 <= p_reg(n):
        return 0.0
    lo, hi = 0.0, 4.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if p_affine(n, mid) < p0 else (lo, mid)
    return 0.5 * (lo + hi)


def cell_shapes(t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(n sides, shape index, m²) of every cell, m² from its area-moment tensor."""
    n, p, m2 = [], [], []
    for xy in t.cell_polygons():
        x, y = xy[:, 0] - xy[0, 0], xy[:, 1] - xy[0, 1]
        xn, yn = np.roll(x, -1), np.roll(y, -1)
        cr = x * yn - xn * y
        A = cr.sum() / 2
        cx = ((x + xn) * cr).sum() / (6 * A)
        cy = ((y + yn) * cr).sum() / (6 * A)
        ixx = (cr * (x * x + x * xn + xn * xn)).sum() / 12 - A * cx * cx
        iyy = (cr * (y * y + y * yn + yn * yn)).sum() / 12 - A * cy * cy
        ixy = (cr * (x * yn + 2 * x * y + 2 * xn * yn + xn * y)).sum() / 24 - A * cx * cy
        d2 = (ixx + iyy) / math.sqrt(max(ixx * iyy - ixy * ixy, 1e-300))
        n.append(len(xy))
        p.append(np.hypot(np.diff(np.r_[x, x[:1]]), np.diff(np.r_[y, y[:1]])).sum() / math.sqrt(A))
        m2.append(0.4 * (d2 - 2.0))
    return np.array(n), np.array(p), np.array(m2)


def analyse(job: dict) -> dict:
    import sim
    from sim.rigidity import relax

    t = sim.Tissue.load(job["path"])
    try:
        r, _, _ = relax(t, job["p0"])
    except sim.SimulationError:   # (near the transition) the prepared tissue as simulated
        r = t
    n, p, m2 = cell_shapes(r)
    paff = np.array([p_affine(int(k), float(v)) for k, v in zip(n, m2)])
    preg = np.array([p_reg(int(k)) for k in n])
    ms = np.array([m_star2(int(k), job["p0"]) for k in n])
    excess = p - preg
    big = np.abs(excess) > 0.01
    return {"scene": "none", "p0": job["p0"], "e": 0.0, "seed": job["seed"], "variant": job["variant"],
            "mean_m2": float(m2.mean()), "median_m2": float(np.median(m2)), "mf_m2": float(ms.mean()),
            "mean_p": float(p.mean()), "affine_share": float(np.median((paff[big] - preg[big]) / excess[big]))
            if big.any() else float("nan"), "frac_p_below_preg": float(np.mean(p < preg - 1e-6)),
            "corr_p_paff": float(np.corrcoef(p, paff)[0, 1]) if np.std(p) > 1e-9 else float("nan")}


def main(argv=None) -> int:
    args = parser(__doc__.splitlines()[0]).parse_args(argv)
    q = "_quick" if args.quick else ""
    prep = {}
    for start, name in (("honeycomb", "rigid_none"), ("voronoi", "rigid_none_vor")):
        prep[start] = ok(run_sweep(sweeps.csv_path(name, args.quick), sweeps.rigid_none_points(args.quick, start),
                                   workers=args.workers, plot_only=args.plot_only))
    path = RESULTS / f"claim_g_cells{q}.csv"
    cached = [] if args.fresh else read_rows(path)
    done = {(r["p0"], r["seed"], r["variant"]) for r in cached}
    jobs = [{"p0": r["p0"], "seed": r["seed"], "variant": start,
             "path": str(tissue_path("none", r["p0"], 0.0, r["seed"], args.quick, "" if start == "honeycomb" else start))}
            for start, rows in prep.items() for r in rows]
    jobs = [j for j in jobs if (j["p0"], j["seed"], j["variant"]) not in done and Path(j["path"]).exists()
            and not args.plot_only]
    rows = list(cached)
    if jobs:
        print(f"claim (g): cell shapes of {len(jobs)} tissues", flush=True)
        with ProcessPoolExecutor(max(1, args.workers)) as pool:
            rows += list(pool.map(analyse, jobs))
        write_rows(path, rows)
    if not rows:
        print("no tissues")
        return 1
    summary = []
    for start in prep:
        rr = [r for r in rows if r["variant"] == start]
        g = grouped(rr, ("p0",), "mean_m2")
        gm = grouped(rr, ("p0",), "mf_m2")
        ga = grouped(rr, ("p0",), "affine_share")
        for p0 in (3.6, 3.7, 3.8, 3.9, 4.0, 4.2):
            if (p0,) in g:
                summary.append({"claim": f"{start} start, p0 = {p0}: <m²> measured (mean field: {gm[(p0,)][0]:.3f})",
                                "value": g[(p0,)][0], "sem": g[(p0,)][1], "n": g[(p0,)][2]})
                summary.append({"claim": f"{start} start, p0 = {p0}: median share of p - p_reg(n) that is affine",
                                "value": ga[(p0,)][0], "n": ga[(p0,)][2]})
        p0s = np.array([k[0] for k in g])
        m2 = np.array([v[0] for v in g.values()])
        fl = p0s >= 3.9
        if fl.sum() >= 2:
            summary.append({"claim": f"{start} start: fluid (p0 >= 3.9) slope d<m²>/dp0 (mean field for hexagons ≈ "
                                     f"{(m_star2(6, 4.2) - m_star2(6, 3.9)) / 0.3:.2f})",
                            "value": float(np.polyfit(p0s[fl], m2[fl], 1)[0]), "n": int(fl.sum())})
        # G(p0): linear near the transition (the mean field's G ∝ t)?
        rg = [r for r in prep[start] if np.isfinite(r.get("shear_modulus", np.nan))]
        gg = grouped(rg, ("p0",), "shear_modulus")
        x = np.array([k[0] for k in gg])
        y = np.array([v[0] for v in gg.values()])
        sel = y > 1e-3
        if sel.sum() >= 3:
            a, b = np.polyfit(x[sel], y[sel], 1)
            pred = a * x[sel] + b
            r2 = 1 - np.sum((y[sel] - pred) ** 2) / np.sum((y[sel] - y[sel].mean()) ** 2)
            summary.append({"claim": f"{start} start: G(p0) linear fit where G > 1e-3: zero at p0", "value": float(-b / a),
                            "n": int(sel.sum())})
            summary.append({"claim": f"{start} start: ... R² of the linear fit", "value": float(r2), "n": int(sel.sum())})
    mins = ok(read_rows(RESULTS / f"rigidity_minimised{q}.csv"))
    for var in sorted({r["variant"] for r in mins}):
        gg = grouped([r for r in mins if r["variant"] == var], ("p0",), "G")
        x = np.array([k[0] for k in gg])
        y = np.array([v[0] for v in gg.values()])
        sel = y > 1e-3
        if sel.sum() >= 3:
            a, b = np.polyfit(x[sel], y[sel], 1)
            pred = a * x[sel] + b
            r2 = 1 - np.sum((y[sel] - pred) ** 2) / np.sum((y[sel] - y[sel].mean()) ** 2)
            summary.append({"claim": f"minimised random Voronoi {var}: G(p0) linear fit zero at p0", "value": float(-b / a),
                            "n": int(sel.sum())})
            summary.append({"claim": f"minimised random Voronoi {var}: ... R²", "value": float(r2), "n": int(sel.sum())})
    for n in (5, 6, 7):
        summary.append({"claim": f"single cell: t changes sign at p_reg({n})", "value": p_reg(n), "n": 1})
    write_rows(RESULTS / f"claim_g_summary{q}.csv", [dict(scene="g", p0=np.nan, e=np.nan, seed=0, **s) for s in summary])
    for s in summary:
        print(f"  {s['claim']}: {s['value']:.4g} (n={s['n']})")

    plt = pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    m = np.linspace(-0.8, 0.8, 161)
    for p0, c in ((3.6, "C0"), (P_HONEYCOMB, "k"), (3.9, "C3")):
        e = [(p_affine(6, mm * mm) - p0) ** 2 for mm in m]
        axes[0].plot(m, np.array(e) - min(e), color=c, label=f"p0 = {p0:.3f}")
    axes[0].set_xlabel("m (hexagon)")
    axes[0].set_ylabel("E_cell(m) − min  [K_P A0]")
    axes[0].set_title("single-cell landscape (exact, hexagon)", fontsize=8)
    axes[0].legend(fontsize=7)
    for start, c in (("honeycomb", "C0"), ("voronoi", "C1")):
        rr = [r for r in rows if r["variant"] == start]
        g = grouped(rr, ("p0",), "mean_m2")
        gm = grouped(rr, ("p0",), "mf_m2")
        axes[1].errorbar([k[0] for k in g], [v[0] for v in g.values()], [v[1] for v in g.values()], fmt="o-", ms=3,
                         color=c, capsize=2, label=f"simulated, {start} start")
        axes[1].plot([k[0] for k in gm], [v[0] for v in gm.values()], "--", color=c, lw=1,
                     label=f"mean field m*² for its cells")
        ga = grouped(rr, ("p0",), "affine_share")
        axes[2].errorbar([k[0] for k in ga], [v[0] for v in ga.values()], [v[1] for v in ga.values()], fmt="o-", ms=3,
                         color=c, capsize=2, label=f"{start} start")
    for ax in axes[1:]:
        ax.axvline(P_C, color="b", ls="--", lw=0.8)
        ax.axvline(P_HONEYCOMB, color="gray", ls=":", lw=0.8)
        ax.set_xlabel("p0")
    axes[1].set_ylabel("⟨m²⟩ over cells")
    axes[1].legend(fontsize=6)
    axes[2].axhline(1, color="k", lw=0.8)
    axes[2].set_ylabel("median (p_aff − p_reg(n)) / (p − p_reg(n))")
    axes[2].set_title("affine share of each cell's excess shape index (mean field: 1)", fontsize=8)
    axes[2].legend(fontsize=7)
    fig.suptitle(f"Claim (g): the mean-field landscape against simulated tissues ({len(sweeps.seeds8(args.quick))} "
                 f"preparations per p0)")
    fig.tight_layout()
    savefig(fig, "claim_g_mean_field" + q)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
