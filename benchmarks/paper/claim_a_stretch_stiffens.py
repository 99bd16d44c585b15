"""Claim (a): "stretching ... stiffens the tissue and potentially induces a fluid-to-solid transition".

Measured on the ``static8`` and ``cyclic8`` sweeps (8 preparations per point; one seed = one
preparation, branched into every e): the shear modulus G and the T1 rate under weak motility of
each tissue after the protocol, against the same preparation at e = 0 (the same seed's e = 0
tissue of the same scene). A tissue counts as solid when G >= FLUID_G (1e-4 K_A A0) and as
fluid below. G of a cyclic tissue is measured in the state it feels (the static stretch
sqrt(1 + e), :func:`sim.rigidity.felt_state`).

Run: ``python benchmarks/paper/claim_a_stretch_stiffens.py [--quick] [--workers 2]``
"""

from __future__ import annotations

import numpy as np

import sweeps
from _common import P_C, RESULTS, ok, parser, pyplot, run_sweep, savefig, write_rows

FLUID_G = 1e-4


def felt_p0_eff(scene: str, p0, e):
    p0, e = np.asarray(p0, float), np.asarray(e, float)
    return p0 / np.sqrt(1 + e) if scene == "cyclic" else p0 / (1 + e)


def paired(rows: list[dict]) -> list[tuple[dict, dict]]:
    """(stretched, same preparation at e = 0) pairs."""
    base = {(r["p0"], r["seed"]): r for r in rows if r["e"] == 0}
    return [(r, base[(r["p0"], r["seed"])]) for r in rows if r["e"] > 0 and (r["p0"], r["seed"]) in base]


def analyse(rows: list[dict], scene: str) -> tuple[list[dict], list[dict]]:
    n_all = len(rows)
    fails = sum(1 for r in rows if not np.isfinite(r.get("shear_modulus", np.nan)))
    rows = [r for r in rows if np.isfinite(r.get("shear_modulus", np.nan))]
    summary, table = [], []
    pairs = paired(rows)
    if not pairs:
        return summary, table
    g1 = np.array([a["shear_modulus"] for a, _ in pairs])
    g0 = np.array([b["shear_modulus"] for _, b in pairs])
    t1 = np.array([a["t1_rate"] for a, _ in pairs])
    t0 = np.array([b["t1_rate"] for _, b in pairs])
    was_solid = g0 >= FLUID_G
    summary += [
        {"claim": f"{scene}: stretched tissues stiffer than their own preparation at e=0 (G1 > G0)",
         "value": float(np.mean(g1 > g0)), "n": len(pairs)},
        {"claim": f"{scene}: ... among pairs where either is solid (G >= FLUID_G)",
         "value": float(np.mean((g1 > g0)[np.maximum(g0, g1) >= FLUID_G])), "n": int(np.sum(np.maximum(g0, g1) >= FLUID_G))},
        {"claim": f"{scene}: ... among preparations solid at e=0: G1/G0 median",
         "value": float(np.median(g1[was_solid] / g0[was_solid])) if was_solid.any() else float("nan"),
         "n": int(was_solid.sum())},
        {"claim": f"{scene}: fluid at e=0 -> solid after stretch (fraction of the fluid preparations)",
         "value": float(np.mean(g1[~was_solid] >= FLUID_G)) if (~was_solid).any() else float("nan"),
         "n": int((~was_solid).sum())},
        {"claim": f"{scene}: solid at e=0 -> fluid after stretch (count)", "value": int(np.sum(was_solid & (g1 < FLUID_G))),
         "n": int(was_solid.sum())},
        {"claim": f"{scene}: T1 rate lower after stretch or both zero", "value": float(np.mean((t1 < t0) | ((t1 == 0) & (t0 == 0)))),
         "n": len(pairs)},
        {"claim": f"{scene}: T1 rate zero after stretch where G >= FLUID_G", "value": float(np.mean(t1[g1 >= FLUID_G] == 0))
         if (g1 >= FLUID_G).any() else float("nan"), "n": int((g1 >= FLUID_G).sum())},
    ]
    # where the stretched tissue becomes solid, in terms of the felt p0_eff
    pe = felt_p0_eff(scene, [a["p0"] for a, _ in pairs], [a["e"] for a, _ in pairs])
    solid = g1 >= FLUID_G
    for lo, hi in ((0, 3.6), (3.6, 3.75), (3.75, 3.85), (3.85, 3.95), (3.95, 5)):
        m = (pe >= lo) & (pe < hi)
        if m.any():
            summary.append({"claim": f"{scene}: fraction solid after stretch, felt p0_eff in [{lo}, {hi})",
                            "value": float(np.mean(solid[m])), "n": int(m.sum())})
    summary.append({"claim": f"{scene}: tissues whose shear modulus could not be measured (relaxation not converged)",
                    "value": fails, "n": n_all})
    keys = sorted({(r["p0"], r["e"]) for r in rows})
    for p0, e in keys:
        sel = [r for r in rows if r["p0"] == p0 and r["e"] == e]
        g = np.array([r["shear_modulus"] for r in sel])
        t = np.array([r["t1_rate"] for r in sel])
        table.append({"scene": scene, "p0": p0, "e": e, "seed": 0, "p0_eff_felt": float(felt_p0_eff(scene, p0, e)),
                      "G_mean": float(g.mean()), "G_sem": float(g.std(ddof=1) / np.sqrt(len(g))) if len(g) > 1 else 0.0,
                      "frac_solid": float(np.mean(g >= FLUID_G)), "t1_mean": float(t.mean()),
                      "t1_sem": float(t.std(ddof=1) / np.sqrt(len(t))) if len(t) > 1 else 0.0, "n": len(sel)})
    return summary, table


def main(argv=None) -> int:
    args = parser(__doc__.splitlines()[0]).parse_args(argv)
    q = "_quick" if args.quick else ""
    data = {
        "static": ok(run_sweep(sweeps.csv_path("static8", args.quick), sweeps.static8_points(args.quick),
                               workers=args.workers, fresh=args.fresh, plot_only=args.plot_only)),
        "cyclic": ok(run_sweep(sweeps.csv_path("cyclic8", args.quick), sweeps.cyclic8_points(args.quick),
                               workers=args.workers, fresh=args.fresh, plot_only=args.plot_only)),
    }
    summary, table = [], []
    for scene, rows in data.items():
        s, t = analyse(rows, scene)
        summary += s
        table += t
    if not table:
        print("no tissues: run without --plot-only")
        return 1
    write_rows(RESULTS / f"claim_a_summary{q}.csv", [dict(scene="a", p0=np.nan, e=np.nan, seed=0, **s) for s in summary])
    write_rows(RESULTS / f"claim_a_table{q}.csv", table)
    for s in summary:
        print(f"  {s['claim']}: {s['value']:.4g} (n={s['n']})")

    plt = pyplot()
    fig, axes = plt.subplots(2, 3, figsize=(13, 7))
    for row, scene in enumerate(("static", "cyclic")):
        tab = [t for t in table if t["scene"] == scene]
        p0s = sorted({t["p0"] for t in tab})
        cmap = plt.get_cmap("plasma")
        for i, p0 in enumerate(p0s):
            tt = sorted((t for t in tab if t["p0"] == p0), key=lambda t: t["e"])
            c = cmap(i / max(1, len(p0s) - 1))
            axes[row, 0].errorbar([t["e"] for t in tt], [t["G_mean"] for t in tt], [t["G_sem"] for t in tt], fmt="o-",
                                  ms=3, color=c, capsize=2, label=f"p0 = {p0:.1f}")
            axes[row, 1].errorbar([t["e"] for t in tt], [t["t1_mean"] for t in tt], [t["t1_sem"] for t in tt],
                                  fmt="o-", ms=3, color=c, capsize=2)
        rows = [r for r in data[scene] if np.isfinite(r.get("shear_modulus", np.nan))]
        pe = felt_p0_eff(scene, [r["p0"] for r in rows], [r["e"] for r in rows])
        sc = axes[row, 2].scatter(pe, [max(r["shear_modulus"], 1e-6) for r in rows], c=[r["e"] for r in rows], s=8,
                                  cmap="viridis", vmin=0, vmax=0.5)
        axes[row, 2].set_yscale("log")
        axes[row, 2].axhline(FLUID_G, color="gray", lw=0.8, ls=":")
        axes[row, 2].axvline(P_C, color="b", ls="--", lw=0.8)
        axes[row, 0].set_ylabel(f"{scene}: G [K_A A0]")
        axes[row, 1].set_ylabel("T1 rate [per cell per unit time]")
        axes[row, 2].set_ylabel("G (1e-6 floor)")
        axes[row, 2].set_xlabel("felt p0_eff = p0/(1+e)" if scene == "static" else "felt p0_eff = p0/sqrt(1+e)")
        axes[row, 0].set_xlabel("e")
        axes[row, 1].set_xlabel("e")
        axes[row, 0].legend(fontsize=6, ncol=2)
        fig.colorbar(sc, ax=axes[row, 2], label="e")
    n = len(sweeps.seeds8(args.quick))
    fig.suptitle(f"Claim (a): shear modulus and T1 rate after static and cyclic stretch ({n} preparations per point)")
    fig.tight_layout()
    savefig(fig, "claim_a_stretch_stiffens" + q)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
