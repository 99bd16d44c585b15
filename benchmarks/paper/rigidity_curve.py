"""Shear modulus G(p0) of unstretched tissues: honeycomb, the paper's preparation, minimised disorder.

Checks of :func:`sim.rigidity.shear_modulus` against independent results (issue 16, item 1):

* the ordered honeycomb, against its closed form ``G = P_hex (P_hex - p0) / 2`` (K_A = K_P = A0 = 1);
* disordered tissues minimised from a random Voronoi start with T1s (the protocol of Bi et al.
  2015, who report G vanishing at p0* = 3.81): where does G vanish in our model?
* the tissues of the paper's preparation (scene ``none``, honeycomb and Voronoi starts; the
  ``rigid_none`` sweeps, 8 preparations per p0), with their T1 rate under weak motility;
* for every tissue: the virial modulus against the second difference of the relaxed energies,
  and ``G <= G_affine``.

Run: ``python benchmarks/paper/rigidity_curve.py [--quick] [--workers 2]``
"""

from __future__ import annotations

import math
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

import sweeps
from _common import P_C, P_HONEYCOMB, RESULTS, grid, grouped, ok, parser, pyplot, read_rows, run_sweep, savefig, write_rows


def _minimised(point: dict) -> dict:
    """One random-Voronoi tissue minimised with T1s, and its modulus (Bi et al.'s protocol)."""
    import sim
    from sim.rigidity import shear_modulus

    c0 = time.process_time()
    row = {"scene": "minimised", "p0": point["p0"], "e": 0.0, "seed": point["seed"], "variant": f"N{point['n']}"}
    t = sim.simulate(sim.scenes.none(p0=point["p0"], n_cells=point["n"], start="voronoi", seed=point["seed"],
                                     prep_motility_steps=0, prep_relax_steps=0))
    try:
        r = shear_modulus(t, point["p0"])
    except sim.SimulationError as exc:
        row.update(status=str(exc), cpu_s=time.process_time() - c0)
        return row
    sides = r.tissue.n_sides()
    row.update(status="ok", G=r.G, G_energy=r.G_energy, G_affine=r.G_affine, energy=r.energy, n_t1=r.n_t1,
               max_force=r.max_force, mean_p=float(np.mean(r.tissue.shape_indices())), p6=float(np.mean(sides == 6)),
               cpu_s=time.process_time() - c0)
    return row


def minimised_rows(quick: bool, workers: int, fresh: bool, plot_only: bool) -> list[dict]:
    path = RESULTS / f"rigidity_minimised{'_quick' if quick else ''}.csv"
    rows = [] if fresh else read_rows(path)
    done = {(r["p0"], r["seed"], r["variant"]) for r in rows}
    ns = (64,) if quick else (64, 256)
    p0s = grid(3.6, 4.1, 0.1 if quick else 0.05)
    pts = [{"p0": p, "seed": s, "n": n} for n in ns for p in p0s for s in sweeps.seeds8(quick)]
    todo = [p for p in pts if (p["p0"], p["seed"], f"N{p['n']}") not in done and not plot_only]
    if todo:
        print(f"{path.name}: minimising {len(todo)} random Voronoi tissues", flush=True)
        with ProcessPoolExecutor(max(1, workers)) as pool:
            for i, row in enumerate(pool.map(_minimised, todo)):
                rows.append(row)
                if (i + 1) % 20 == 0 or i + 1 == len(todo):
                    write_rows(path, rows)
                    print(f"  [{i + 1}/{len(todo)}]", flush=True)
    return rows


def honeycomb_rows() -> list[dict]:
    import sim
    from sim.rigidity import honeycomb_shear_modulus, shear_modulus

    out = []
    for p0 in grid(3.0, 3.7, 0.1) + [3.72, 3.8, 3.9]:
        t = sim.simulate(sim.scenes.none(p0=p0, n_cells=64, prep_motility_steps=0, prep_relax_steps=0))
        r = shear_modulus(t, p0)
        out.append({"scene": "honeycomb", "p0": p0, "e": 0.0, "seed": 0, "G": r.G, "G_energy": r.G_energy,
                    "G_affine": r.G_affine, "G_closed_form": honeycomb_shear_modulus(p0)})
    return out


def transition(p0: np.ndarray, g: np.ndarray, floor: float = 1e-3) -> dict:
    """Where the seed-mean G vanishes: the first p0 with mean G below ``floor``, and the zero of a
    straight line through the last four points above it (Bi et al. fit G linear in p0)."""
    order = np.argsort(p0)
    p0, g = p0[order], g[order]
    below = np.nonzero(g < floor)[0]
    first = float(p0[below[0]]) if below.size else float("nan")
    above = np.nonzero(g >= floor)[0]
    above = above[above < (below[0] if below.size else len(g))][-4:]
    lin = float("nan")
    if above.size >= 2:
        a, b = np.polyfit(p0[above], g[above], 1)
        lin = float(-b / a) if a < 0 else float("nan")
    return {"first_p0_below_floor": first, "linear_zero": lin}


def main(argv=None) -> int:
    args = parser(__doc__.splitlines()[0]).parse_args(argv)
    q = "_quick" if args.quick else ""
    hon = honeycomb_rows()
    mins = ok(minimised_rows(args.quick, args.workers, args.fresh, args.plot_only))
    prep = {start: ok(run_sweep(sweeps.csv_path(f"rigid_none{'' if start == 'honeycomb' else '_vor'}", args.quick),
                                sweeps.rigid_none_points(args.quick, start), workers=args.workers,
                                fresh=args.fresh, plot_only=args.plot_only))
            for start in ("honeycomb", "voronoi")}
    summary = []
    err = max(abs(r["G"] / r["G_closed_form"] - 1) for r in hon if r["G_closed_form"] > 0)
    summary.append({"claim": "honeycomb: max |G / closed form - 1| (p0 3.0-3.72)", "value": err, "n": len(hon)})
    summary.append({"claim": "honeycomb: max |G| for p0 > P_hex", "value": max(abs(r["G"]) for r in hon
                                                                               if r["p0"] > P_HONEYCOMB), "n": 2})
    for label, rows, floor in [("minimised " + n, [r for r in mins if r["variant"] == n], 1e-3)
                               for n in sorted({r["variant"] for r in mins})] + \
                              [(f"prepared ({s} start)", [dict(r, G=r["shear_modulus"]) for r in rows], 1e-3)
                               for s, rows in prep.items()]:
        if not rows:
            continue
        g = grouped(rows, ("p0",), "G")
        p0 = np.array([k[0] for k in g])
        gm = np.array([v[0] for v in g.values()])
        tr = transition(p0, gm, floor)
        summary.append({"claim": f"{label}: first p0 with mean G < {floor}", "value": tr["first_p0_below_floor"],
                        "n": len(rows)})
        summary.append({"claim": f"{label}: zero of the linear fit of G(p0) above it", "value": tr["linear_zero"],
                        "n": len(rows)})
        for p in (3.7, 3.8, 3.85, 3.9):
            if (p,) in g:
                summary.append({"claim": f"{label}: mean G at p0 = {p} (sem)", "value": g[(p,)][0],
                                "sem": g[(p,)][1], "n": g[(p,)][2]})
    # consistency of every measured modulus
    allg = [(r["G"], r["G_energy"], r["G_affine"]) for r in mins]
    if allg:
        a = np.array(allg)
        big = a[:, 0] > 1e-3
        summary.append({"claim": "minimised: max |G_energy/G - 1| where G > 1e-3",
                        "value": float(np.max(np.abs(a[big, 1] / a[big, 0] - 1))) if big.any() else float("nan"),
                        "n": int(big.sum())})
        summary.append({"claim": "minimised: fraction with G <= G_affine + 1e-9", "value": float(np.mean(a[:, 0] <= a[:, 2] + 1e-9)),
                        "n": len(a)})
    for s, rows in prep.items():
        t1 = grouped(rows, ("p0",), "t1_rate")
        for p in (3.7, 3.8, 3.85, 3.9, 4.0, 4.2):
            if (p,) in t1:
                summary.append({"claim": f"prepared ({s} start): T1 rate at p0 = {p} (per cell per unit time)",
                                "value": t1[(p,)][0], "sem": t1[(p,)][1], "n": t1[(p,)][2]})
        cost = np.array([r["rigidity_cpu_s"] / r["cpu_s"] for r in rows if r.get("cpu_s")])
        if cost.size:
            summary.append({"claim": f"prepared ({s} start): rigidity CPU / (simulation + measurement) CPU, median",
                            "value": float(np.median(cost)), "n": int(cost.size)})
    write_rows(RESULTS / f"rigidity_curve_summary{q}.csv",
               [dict(scene="rigidity", p0=float("nan"), e=float("nan"), seed=0, **s) for s in summary])
    write_rows(RESULTS / f"rigidity_honeycomb{q}.csv", hon)
    for s in summary:
        print(f"  {s['claim']}: {s['value']:.4g} (n={s['n']})")

    plt = pyplot()
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(10, 3.8))
    x = np.linspace(3.0, P_HONEYCOMB, 50)
    ax.plot(x, P_HONEYCOMB * (P_HONEYCOMB - x) / 2, "k-", lw=1, label="honeycomb, closed form")
    ax.plot([r["p0"] for r in hon], [r["G"] for r in hon], "k+", ms=8, label="honeycomb, measured")
    styles = {"N64": ("C2", "v"), "N256": ("C2", "^")}
    for n in sorted({r["variant"] for r in mins}):
        g = grouped([r for r in mins if r["variant"] == n], ("p0",), "G")
        c, m = styles.get(n, ("C2", "o"))
        ax.errorbar([k[0] for k in g], [v[0] for v in g.values()], [v[1] for v in g.values()], fmt=m + "-",
                    color=c, ms=4, lw=0.8, capsize=2, label=f"random Voronoi, minimised ({n})")
    for (s, rows), c in zip(prep.items(), ("C0", "C1")):
        g = grouped(rows, ("p0",), "shear_modulus")
        ax.errorbar([k[0] for k in g], [v[0] for v in g.values()], [v[1] for v in g.values()], fmt="o-", color=c,
                    ms=4, lw=0.8, capsize=2, label=f"paper's preparation, {s} start")
        t1 = grouped(rows, ("p0",), "t1_rate")
        bx.errorbar([k[0] for k in t1], [v[0] for v in t1.values()], [v[1] for v in t1.values()], fmt="o-",
                    color=c, ms=4, lw=0.8, capsize=2, label=f"{s} start")
    for a in (ax, bx):
        a.axvline(P_C, color="b", ls="--", lw=0.8)
        a.axvline(P_HONEYCOMB, color="gray", ls=":", lw=0.8)
        a.set_xlabel("p0")
    ax.set_xlim(3.55, 4.15)
    ax.set_ylim(-0.02, 0.6)
    ax.set_ylabel("G  [K_A A0]")
    ax.set_title(f"shear modulus, unstretched ({len(sweeps.seeds8(args.quick))} preparations per point)")
    ax.legend(fontsize=6)
    bx.set_ylabel("T1 rate [per cell per unit time]")
    bx.set_title("T1 rate under weak motility (v0 = 0.1)")
    bx.legend(fontsize=7)
    fig.tight_layout()
    savefig(fig, "rigidity_curve" + q)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
