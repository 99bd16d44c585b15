"""Claim (b): "E_q ∝ E_VM" in the solid, and "CVT configurations locally minimise the VM energy".

Two tests on relaxed tissues (each minimised at its own box with FIRE, :func:`sim.rigidity.relax`):

1. **Does E_q track E_VM under small perturbations?** Every vertex is displaced by ``±δ`` (white
   noise, or a smooth long-wavelength field; rms 0.005 √A0), and both energies are recomputed:
   ``E_VM`` (the model) and ``E_q = Σ_c ∫_c |x − x_c|² dx`` (the quantizer energy of the tissue's
   own cells about their centroids, the quantity the paper's derivation equates with E_VM).
   Antithetic pairs split each change into its first-order part ``l = [E(+δ) − E(−δ)]/2`` and
   its second-order part ``q = [E(+δ) + E(−δ) − 2E]/2``. If ``E_q ∝ E_VM + const`` near the VM
   minimum, E_q's first-order part vanishes (E_VM's does, at a minimum) and ``q_q / q_VM`` is
   the same constant for every δ.
2. **Do relaxed solids sit at E_q local minima?** In the CVT problem E_q is minimised over
   generators (its minima are the CVTs): Lloyd's algorithm from the tissue's centroids to the
   nearest CVT says how far (generator displacement in √Ā) and how deep (relative drop of the
   Voronoi energy) the nearest minimum is.

Tissues (8 preparations each): unstretched solids p0 = 3.65-3.8 and a fluid control p0 = 4.0
from the ``rigid_none`` sweeps (honeycomb and Voronoi starts), and stretched solids from
``static8`` (p0 3.9, 4.2 at e = 0.2, 0.4).

Run: ``python benchmarks/paper/claim_b_eq_tracks_evm.py [--quick] [--workers 2]``
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor

import numpy as np

import sweeps
from _common import RESULTS, ok, parser, pyplot, read_rows, run_sweep, savefig, tissue_path, write_rows

EPS = 0.005
N_PERT = 100
LLOYD_ITERS = 300


def polar_energy(pos, cv, cn, box) -> float:
    """Σ_c ∫_c |x − x_c|² dx of the network's own cells (NumPy; checked against cvtinfer)."""
    from sim.box import Box

    b = Box.from_array(box)
    C, maxn = cv.shape
    k = np.arange(maxn)
    valid = k[None, :] < cn[:, None]
    nxt = np.where(k[None, :] + 1 < cn[:, None], np.roll(cv, -1, axis=1), cv[:, :1])
    idx = np.where(valid, cv, cv[:, :1])
    nidx = np.where(valid, nxt, cv[:, :1])
    d = b.minimum_image(pos[nidx] - pos[idx]) * valid[..., None]
    p = np.cumsum(d, axis=1) - d           # vertex k relative to vertex 0 of its cell
    q = p + d                              # vertex k + 1
    cr = p[..., 0] * q[..., 1] - q[..., 0] * p[..., 1]
    A = 0.5 * cr.sum(1)
    cx = ((p[..., 0] + q[..., 0]) * cr).sum(1) / (6 * A)
    cy = ((p[..., 1] + q[..., 1]) * cr).sum(1) / (6 * A)
    io = (cr * ((p * p).sum(-1) + (p * q).sum(-1) + (q * q).sum(-1))).sum(1) / 12.0
    return float(np.sum(io - A * (cx * cx + cy * cy)))


def smooth_field(rng, pos, box, kmax=2) -> np.ndarray:
    """A random periodic displacement field with wave numbers up to ``kmax`` per box side."""
    u = np.zeros_like(pos)
    for n in range(-kmax, kmax + 1):
        for m in range(-kmax, kmax + 1):
            if n == 0 and m == 0:
                continue
            ph = 2 * np.pi * (n * pos[:, 0] / box[0] + m * pos[:, 1] / box[1])
            a = rng.standard_normal((2, 2))
            u += np.cos(ph)[:, None] * a[0] + np.sin(ph)[:, None] * a[1]
    return u


def lloyd(points, box, iters=LLOYD_ITERS, tol=1e-10):
    """Lloyd iterations to the nearest CVT: (generators, Voronoi energies before and after, iterations)."""
    from cvtinfer.geometry.voronoi import voronoi_of_centroids

    x = np.array(points, float)
    e_start = None
    for it in range(iters):
        area, cent, polar = voronoi_of_centroids(x, box=box).region_moments()
        e = float(np.sum(polar))
        if e_start is None:
            e_start = e
        step = cent - x
        x = np.mod(cent, box)
        if np.sqrt(np.mean(np.sum(step ** 2, 1))) < tol:
            break
    area, cent, polar = voronoi_of_centroids(x, box=box).region_moments()
    return x, e_start, float(np.sum(polar)), it + 1


def analyse_tissue(job: dict) -> dict:
    import sim
    from sim.engine import kernels as K
    from sim.engine.run import Arrays
    from sim.rigidity import felt_state, relax

    t = sim.Tissue.load(job["path"])
    scene = sim.scenes.get(job["scene"], p0=job["p0"], e=job["e"], seed=job["seed"], **job["overrides"])
    t, a0, p0 = felt_state(t, scene)
    r, e_vm0, fmax = relax(t, p0, a0=a0, t1_threshold=scene.t1_threshold, t1_length=scene.t1_length)
    st = Arrays.from_tissue(r)
    P0 = np.ascontiguousarray(p0 * np.sqrt(a0))
    box = st.box
    x0 = st.pos.copy()

    def evm(x):
        return K.energy_only(x, st.cv, st.cn, box, scene.ka, scene.kp, a0, P0)

    def eq(x):
        return polar_energy(x, st.cv, st.cn, box)

    eq0 = eq(x0)
    rng = np.random.default_rng(job["seed"])
    out = {k: job[k] for k in ("scene", "p0", "e", "seed")}
    out.update(variant=job["variant"], energy_per_cell=e_vm0 / r.n_cells, max_force=fmax,
               mean_p=float(np.mean(r.shape_indices())), p6=float(np.mean(r.n_sides() == 6)))
    for kind in ("white", "smooth"):
        qv, qq, lv, lq = [], [], [], []
        for _ in range(N_PERT):
            d = rng.standard_normal(x0.shape) if kind == "white" else smooth_field(rng, x0, box)
            d *= EPS / np.sqrt(np.mean(np.sum(d * d, 1)))
            vp, vm = evm(x0 + d), evm(x0 - d)
            qp, qm = eq(x0 + d), eq(x0 - d)
            qv.append(0.5 * (vp + vm) - e_vm0)
            lv.append(0.5 * (vp - vm))
            qq.append(0.5 * (qp + qm) - eq0)
            lq.append(0.5 * (qp - qm))
        qv, qq, lv, lq = map(np.asarray, (qv, qq, lv, lq))
        ratio = qq / qv
        out[f"{kind}_corr_q"] = float(np.corrcoef(qv, qq)[0, 1]) if np.std(qv) > 0 and np.std(qq) > 0 else float("nan")
        out[f"{kind}_ratio_median"] = float(np.median(ratio))
        out[f"{kind}_ratio_iqr_rel"] = float(np.subtract(*np.percentile(ratio, [75, 25])) / abs(np.median(ratio)))
        out[f"{kind}_eq_lin_over_quad"] = float(np.median(np.abs(lq)) / np.median(np.abs(qq)))
        out[f"{kind}_evm_lin_over_quad"] = float(np.median(np.abs(lv)) / np.median(np.abs(qv)))
        out[f"{kind}_frac_eq_quad_negative"] = float(np.mean(qq < 0))
        out[f"{kind}_evm_quad_median"] = float(np.median(qv))
    # generator space: the nearest CVT (Lloyd)
    from cvtinfer.geometry.network import Network

    net = Network.from_tissue(r)
    c0 = net.cell_centroid()
    bx = np.asarray(net.box, float)
    x, e_start, e_end, its = lloyd(c0, bx)
    disp = sim.box.Box(*bx).minimum_image(x - c0)
    disp -= disp.mean(axis=0)  # a translation of all generators changes nothing
    abar = bx[0] * bx[1] / len(c0)
    x1 = lloyd(c0, bx, iters=1)[0]
    first = sim.box.Box(*bx).minimum_image(x1 - c0)
    out.update(lloyd_disp_rms=float(np.sqrt(np.mean(np.sum(disp ** 2, 1))) / np.sqrt(abar)),
               lloyd_first_step_rms=float(np.sqrt(np.mean(np.sum(first ** 2, 1))) / np.sqrt(abar)),
               lloyd_energy_drop=float((e_start - e_end) / e_start), lloyd_iters=its,
               eq_network_over_voronoi=float(eq0 / e_start))
    from cvtinfer.observables.quantizer import quantizer_energy
    out["polar_check"] = float(abs(quantizer_energy(net, normalize=False) / eq0 - 1))
    return out


def jobs(quick: bool) -> list[dict]:
    out = []
    solid = (3.8,) if quick else (3.65, 3.7, 3.75, 3.8)
    fluid = (4.2,) if quick else (4.0,)
    for start, name in (("honeycomb", "rigid_none"), ("voronoi", "rigid_none_vor")):
        rows = ok(read_rows(sweeps.csv_path(name, quick)))
        for r in rows:
            if any(abs(r["p0"] - p) < 1e-9 for p in solid + fluid):
                out.append({"scene": "none", "p0": r["p0"], "e": 0.0, "seed": r["seed"], "variant": f"{start} start",
                            "overrides": dict(sweeps.QUICK if quick else {}, **({} if start == "honeycomb" else {"start": start})),
                            "path": str(tissue_path("none", r["p0"], 0.0, r["seed"], quick,
                                                    "" if start == "honeycomb" else start))})
    for r in ok(read_rows(sweeps.csv_path("static8", quick))):
        if r["p0"] in (3.9, 4.2) and r["e"] in (0.2, 0.4):
            out.append({"scene": "static", "p0": r["p0"], "e": r["e"], "seed": r["seed"], "variant": "static stretch",
                        "overrides": dict(sweeps.QUICK) if quick else {},
                        "path": str(tissue_path("static", r["p0"], r["e"], r["seed"], quick))})
    return out


def main(argv=None) -> int:
    args = parser(__doc__.splitlines()[0]).parse_args(argv)
    q = "_quick" if args.quick else ""
    # the tissues come from these sweeps (simulated here if missing)
    for name, pts in (("rigid_none", sweeps.rigid_none_points(args.quick)),
                      ("rigid_none_vor", sweeps.rigid_none_points(args.quick, "voronoi")),
                      ("static8", sweeps.static8_points(args.quick))):
        run_sweep(sweeps.csv_path(name, args.quick), pts, workers=args.workers, plot_only=args.plot_only)
    path = RESULTS / f"claim_b_tissues{q}.csv"
    cached = [] if args.fresh else read_rows(path)
    done = {(r["scene"], r["p0"], r["e"], r["seed"], r["variant"]) for r in cached}
    todo = [j for j in jobs(args.quick) if (j["scene"], j["p0"], j["e"], j["seed"], j["variant"]) not in done]
    from pathlib import Path
    todo = [j for j in todo if Path(j["path"]).exists()] if not args.plot_only else []
    rows = list(cached)
    if todo:
        print(f"claim (b): {len(todo)} tissues", flush=True)
        with ProcessPoolExecutor(max(1, args.workers)) as pool:
            for i, row in enumerate(pool.map(analyse_tissue, todo)):
                rows.append(row)
                if (i + 1) % 10 == 0 or i + 1 == len(todo):
                    write_rows(path, rows)
                    print(f"  [{i + 1}/{len(todo)}]", flush=True)
    if not rows:
        print("no tissues")
        return 1
    groups = {}
    for r in rows:
        phase = "fluid" if r["p0"] >= 3.95 and r["scene"] == "none" else "solid"
        groups.setdefault((r["variant"], phase), []).append(r)
    summary = []
    for (variant, phase), rr in sorted(groups.items()):
        for key in ("white_corr_q", "smooth_corr_q", "white_ratio_iqr_rel", "smooth_ratio_iqr_rel",
                    "white_eq_lin_over_quad", "smooth_eq_lin_over_quad", "white_evm_lin_over_quad",
                    "white_frac_eq_quad_negative", "smooth_frac_eq_quad_negative", "lloyd_first_step_rms", "lloyd_disp_rms",
                    "lloyd_energy_drop", "eq_network_over_voronoi", "polar_check"):
            v = np.array([r[key] for r in rr], float)
            summary.append({"claim": f"{variant}, {phase}: {key} (median over tissues)", "value": float(np.nanmedian(v)),
                            "min": float(np.nanmin(v)), "max": float(np.nanmax(v)), "n": len(rr)})
    write_rows(RESULTS / f"claim_b_summary{q}.csv", [dict(scene="b", p0=np.nan, e=np.nan, seed=0, **s) for s in summary])
    for s in summary:
        print(f"  {s['claim']}: {s['value']:.4g} [{s['min']:.3g}, {s['max']:.3g}] (n={s['n']})")

    plt = pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    colors = {"honeycomb start": "C0", "voronoi start": "C1", "static stretch": "C3"}
    for (variant, phase), rr in sorted(groups.items()):
        m = "o" if phase == "solid" else "x"
        x = [r["mean_p"] for r in rr]
        axes[0].scatter(x, [r["smooth_corr_q"] for r in rr], marker=m, s=14, color=colors[variant],
                        label=f"{variant} ({phase})")
        axes[1].scatter(x, [r["smooth_eq_lin_over_quad"] for r in rr], marker=m, s=14, color=colors[variant])
        axes[2].scatter([r["lloyd_disp_rms"] for r in rr], [r["lloyd_energy_drop"] for r in rr], marker=m, s=14,
                        color=colors[variant])
    axes[0].set_xlabel("⟨p⟩")
    axes[0].set_ylabel("corr(q_VM, q_q), smooth δ")
    axes[0].axhline(1, color="gray", lw=0.8, ls=":")
    axes[0].legend(fontsize=6)
    axes[1].set_xlabel("⟨p⟩")
    axes[1].set_ylabel("|first-order| / |second-order| of ΔE_q")
    axes[1].set_yscale("log")
    axes[1].axhline(1, color="gray", lw=0.8, ls=":")
    axes[2].set_xlabel("rms generator move to the nearest CVT [√Ā]")
    axes[2].set_ylabel("relative E_q drop to the nearest CVT")
    axes[2].set_xscale("log")
    axes[2].set_yscale("log")
    fig.suptitle(f"Claim (b): does E_q track E_VM near relaxed tissues? (δ rms {EPS} √A0, {N_PERT} pairs per tissue)")
    fig.tight_layout()
    savefig(fig, "claim_b_eq_tracks_evm" + q)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
