"""Claim (e): Fig. 3c — stretched tissues have a larger var(p) "across all simulations with 3.7 < p0 < 4.5 and 0 < e < 0.5".

Our earlier check (claim 9) covered ⟨p⟩ <= 3.9 only. Here every stretched tissue of the paper's
range is compared with unstretched tissues at its own ⟨p⟩: ``surrogate8`` (the static surrogate
of cyclic stretch, 8 preparations per point, p0 3.7-4.5, e 0.1-0.5) and, as a check on the
surrogate, the real cyclic runs of ``cyclic8`` (p0 3.7-4.5, e 0.2, 0.4). The unstretched curve
var(p)(⟨p⟩) is the mean over preparations of the e = 0 tissues of ``surrogate8`` (p0 3.7-5.3).
Reported per ⟨p⟩ bin: the fraction of stretched tissues above the curve, the median ratio, and the
median excess in units of the between-preparation s.d. of the unstretched var(p).

Run: ``python benchmarks/paper/claim_e_var_p_full_range.py [--quick] [--workers 2]``
"""

from __future__ import annotations

import numpy as np

import sweeps
from _common import P_C, RESULTS, grouped, ok, parser, pyplot, run_sweep, savefig, write_rows

BINS = ((3.70, 3.81), (3.81, 3.90), (3.90, 4.00), (4.00, 4.20), (4.20, 4.50))


def reference(unstretched):
    """(⟨p⟩, var(p), s.d. of var(p) between preparations) of the unstretched tissues, by p0."""
    gm = grouped(unstretched, ("p0",), "mean_p")
    gv = grouped(unstretched, ("p0",), "var_p")
    x = np.array([v[0] for v in gm.values()])
    y = np.array([v[0] for v in gv.values()])
    sd = np.array([v[1] * np.sqrt(v[2]) for v in gv.values()])
    o = np.argsort(x)
    return x[o], y[o], sd[o]


def compare(rows, ref, label):
    rx, ry, rsd = ref
    out = []
    st = [r for r in rows if r["e"] > 0 and 3.7 - 1e-9 <= r["p0"] <= 4.5 + 1e-9 and r["e"] <= 0.5 + 1e-9]
    mp = np.array([r["mean_p"] for r in st])
    vp = np.array([r["var_p"] for r in st])
    inside = (mp >= rx.min()) & (mp <= rx.max())
    refv = np.interp(mp, rx, ry)
    refsd = np.interp(mp, rx, rsd)
    out.append({"claim": f"{label}: stretched tissues outside the unstretched curve's <p> range "
                         f"[{rx.min():.3f}, {rx.max():.3f}]", "value": int((~inside).sum()), "n": len(st)})
    for lo, hi in BINS + ((3.70, 4.50),):
        m = inside & (mp >= lo) & (mp < hi)
        if not m.any():
            continue
        name = f"{label}, <p> in [{lo}, {hi})"
        out += [{"claim": f"{name}: fraction with var(p) above the unstretched curve", "value": float(np.mean(vp[m] > refv[m])),
                 "n": int(m.sum())},
                {"claim": f"{name}: median var(p) ratio", "value": float(np.median(vp[m] / refv[m])), "n": int(m.sum())},
                {"claim": f"{name}: median var(p), stretched", "value": float(np.median(vp[m])), "n": int(m.sum())},
                {"claim": f"{name}: median var(p), unstretched curve at the same <p>", "value": float(np.median(refv[m])),
                 "n": int(m.sum())},
                {"claim": f"{name}: median excess / s.d. between unstretched preparations",
                 "value": float(np.median((vp[m] - refv[m]) / np.maximum(refsd[m], 1e-12))), "n": int(m.sum())}]
    return out, st, mp, vp, refv


def main(argv=None) -> int:
    args = parser(__doc__.splitlines()[0]).parse_args(argv)
    q = "_quick" if args.quick else ""
    sur = ok(run_sweep(sweeps.csv_path("surrogate8", args.quick), sweeps.surrogate8_points(args.quick),
                       workers=args.workers, fresh=args.fresh, plot_only=args.plot_only))
    cyc = ok(run_sweep(sweeps.csv_path("cyclic8", args.quick), sweeps.cyclic8_points(args.quick),
                       workers=args.workers, plot_only=args.plot_only))
    un = [r for r in sur if r["e"] == 0]
    if len(un) < 3:
        print("no unstretched tissues: run without --plot-only")
        return 1
    ref = reference(un)
    summary = []
    s1, st1, mp1, vp1, rv1 = compare(sur, ref, "static surrogate")
    s2, st2, mp2, vp2, rv2 = compare(cyc, ref, "cyclic")
    summary = s1 + s2
    write_rows(RESULTS / f"claim_e_summary{q}.csv", [dict(scene="e", p0=np.nan, e=np.nan, seed=0, **s) for s in summary])
    for s in summary:
        print(f"  {s['claim']}: {s['value']:.4g} (n={s['n']})")
    plt = pyplot()
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(10, 3.8))
    sc = ax.scatter(mp1, vp1, c=[r["e"] for r in st1], s=6, cmap="viridis", vmin=0, vmax=0.5, label="static surrogate")
    ax.scatter(mp2, vp2, c=[r["e"] for r in st2], s=22, marker="*", cmap="viridis", vmin=0, vmax=0.5,
               edgecolors="k", linewidths=0.3, label="cyclic")
    ax.plot(ref[0], ref[1], "k-", lw=1.2, label="unstretched (mean over preparations)")
    ax.fill_between(ref[0], ref[1] - ref[2], ref[1] + ref[2], color="k", alpha=0.15)
    ax.set_yscale("log")
    ax.set_xlim(3.72, 4.5)
    ax.set_xlabel("⟨p⟩")
    ax.set_ylabel("var(p)")
    ax.axvline(P_C, color="b", ls="--", lw=0.8)
    ax.axvline(3.9, color="gray", ls=":", lw=0.8)
    ax.legend(fontsize=6)
    fig.colorbar(sc, ax=ax, label="e")
    bx.scatter(mp1, vp1 / rv1, s=5, c="C0", label="static surrogate")
    bx.scatter(mp2, vp2 / rv2, s=16, c="C3", marker="*", label="cyclic")
    bx.axhline(1, color="k", lw=0.8)
    bx.set_yscale("log")
    bx.set_xlim(3.72, 4.5)
    bx.set_xlabel("⟨p⟩")
    bx.set_ylabel("var(p) / unstretched var(p) at the same ⟨p⟩")
    bx.axvline(3.9, color="gray", ls=":", lw=0.8)
    bx.legend(fontsize=7)
    n = len(sweeps.seeds8(args.quick))
    fig.suptitle(f"Claim (e): Fig. 3c over 3.7 <= p0 <= 4.5, 0 < e <= 0.5 ({n} preparations per point)")
    fig.tight_layout()
    savefig(fig, "claim_e_var_p_full_range" + q)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
