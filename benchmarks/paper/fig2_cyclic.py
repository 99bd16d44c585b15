"""Fig. 2a-c: Δ_CVT under cyclic stretch, against p0, against ⟨p⟩ and against p0_eff.

Paper claims checked (printed, and in ``fig2_summary.csv``):

* (a) at fixed p0, increasing stretch e lowers Δ_CVT;
* (b) Δ_CVT against the measured ⟨p⟩ collapses onto the unstretched curve (Fig. 1);
* (c) against p0_eff the fluid (p0_eff > 3.81) collapses; the paper takes the time-averaged
  stretch e/2, p0_eff = p0 / (1 + e/2). The fast-cycle average of the forces gives
  p0_eff = p0 <1/s> = p0 / sqrt(1 + e) instead; both are scored here.

Collapse is scored as the RMS distance of the stretched tissues' Δ_CVT from the unstretched
curve (linear interpolation in p0 of the unstretched sweep) evaluated at the x of each panel.

Run: ``python benchmarks/paper/fig2_cyclic.py [--quick] [--workers 2]``
"""

from __future__ import annotations

import math

import numpy as np

import sweeps
from _common import (P_C, P_HONEYCOMB, RESULTS, column, grouped, ok, parser, pyplot, run_sweep,
                     savefig, write_rows)


def p0_eff_half(p0, e):
    """The paper's p0_eff for cyclic stretch: p0 / (1 + e/2)."""
    return np.asarray(p0) / (1.0 + np.asarray(e) / 2.0)


def p0_eff_fast(p0, e):
    """Fast-cycle average: p0 <1/s> with s between 1 and 1 + e sinusoidally = p0 / sqrt(1 + e)."""
    return np.asarray(p0) / np.sqrt(1.0 + np.asarray(e))


def reference(rows_none, x_name="p0", y_name="delta_cvt"):
    """Unstretched curve (x sorted, mean y over seeds) for interpolation."""
    g = grouped(rows_none, (x_name,), y_name)
    x = np.array([k[0] for k in g])
    y = np.array([v[0] for v in g.values()])
    return x, y


def collapse_rms(x, y, ref_x, ref_y, mask):
    """RMS of y - ref(x) over ``mask`` restricted to the range of the reference curve."""
    m = mask & (x >= ref_x.min()) & (x <= ref_x.max())
    if not m.any():
        return float("nan"), 0
    d = y[m] - np.interp(x[m], ref_x, ref_y)
    return float(np.sqrt(np.mean(d * d))), int(m.sum())


def load(quick, workers=1, fresh=False, plot_only=False):
    cyc = ok(run_sweep(sweeps.csv_path("cyclic", quick), sweeps.cyclic_points(quick),
                       workers=workers, fresh=fresh, plot_only=plot_only))
    none = ok(run_sweep(sweeps.csv_path("none", quick), sweeps.none_points(quick),
                        workers=workers, plot_only=plot_only))
    return cyc, none


def main(argv=None) -> int:
    args = parser(__doc__.splitlines()[0]).parse_args(argv)
    cyc, none = load(args.quick, args.workers, args.fresh, args.plot_only)
    if not cyc or not none:
        print("missing tissues: run without --plot-only")
        return 1
    p0, e, d = column(cyc, "p0"), column(cyc, "e"), column(cyc, "delta_cvt")
    mp = column(cyc, "mean_p")
    ref_p0, ref_d = reference(none)
    _, ref_mp = reference(none, y_name="mean_p")
    es = sorted(set(e.tolist()))
    p0s = sorted(set(p0.tolist()))

    # (a) monotone decrease with e at fixed p0
    # (seed means; per seed as well, since a seed is one preparation followed through all e)
    g = grouped(cyc, ("p0", "e"), "delta_cvt")
    seeds = sorted({r["seed"] for r in cyc})
    mono = []
    for p in p0s:
        dd = np.array([g[(p, ev)][0] for ev in es if (p, ev) in g])
        per_seed = 0
        for s_ in seeds:
            sel = np.isclose(p0, p) & (np.array([r["seed"] for r in cyc]) == s_)
            ds = d[sel][np.argsort(e[sel])]
            per_seed += int(np.sum(np.diff(ds) < 0))
        mono.append({"p0": p, "steps_down": int(np.sum(np.diff(dd) < 0)), "steps": len(dd) - 1,
                     "steps_down_per_seed": per_seed, "steps_per_seed": (len(dd) - 1) * len(seeds),
                     "delta_e0": float(dd[0]), "delta_emax": float(dd[-1])})
    n_down = sum(m["steps_down"] for m in mono)
    n_steps = sum(m["steps"] for m in mono)
    n_down_s = sum(m["steps_down_per_seed"] for m in mono)
    n_steps_s = sum(m["steps_per_seed"] for m in mono)

    # (b, c) collapse onto the unstretched curve
    stretched = e > 0
    pe_half, pe_fast = p0_eff_half(p0, e), p0_eff_fast(p0, e)
    # unstretched curve as a function of its own <p> (monotone in p0 above the honeycomb)
    order = np.argsort(ref_mp)
    scores = {}
    scores["vs p0 (no rescaling)"] = collapse_rms(p0, d, ref_p0, ref_d, stretched)
    scores["vs <p>"] = collapse_rms(mp, d, ref_mp[order], ref_d[order], stretched)
    for label, pe in (("vs p0/(1+e/2), paper", pe_half), ("vs p0/sqrt(1+e), fast-cycle", pe_fast)):
        scores[label + ", fluid p0_eff>3.81"] = collapse_rms(pe, d, ref_p0, ref_d, stretched & (pe > P_C))
        scores[label + ", solid p0_eff<3.81"] = collapse_rms(pe, d, ref_p0, ref_d, stretched & (pe < P_C))
    # signed offset from the unstretched curve at equal <p> ("slightly reduced Delta_CVT" near the solid)
    ref_at_mp = np.interp(mp, ref_mp[order], ref_d[order])
    for lo, hi in ((3.70, 3.90), (3.90, 4.6)):
        m = stretched & (mp > lo) & (mp <= hi) & (mp >= ref_mp.min())
        if m.any():
            scores[f"signed mean (stretched - unstretched) at equal <p>, {lo} < <p> <= {hi}"] = (
                float(np.mean(d[m] - ref_at_mp[m])), int(m.sum()))
            scores[f"fraction below the unstretched curve, {lo} < <p> <= {hi}"] = (
                float(np.mean(d[m] < ref_at_mp[m])), int(m.sum()))
    # fluid <p> against the two p0_eff predictions
    fluid = stretched & (pe_fast > 3.9)
    mp_err_half = float(np.mean(np.abs(mp[fluid] - pe_half[fluid]))) if fluid.any() else float("nan")
    mp_err_fast = float(np.mean(np.abs(mp[fluid] - pe_fast[fluid]))) if fluid.any() else float("nan")

    summary = [{"claim": "Delta_CVT (seed mean) falls with e at fixed p0 (grid steps)", "value": n_down,
                "n": n_steps},
               {"claim": "Delta_CVT falls with e at fixed p0, per seed (grid steps)", "value": n_down_s,
                "n": n_steps_s}]
    for k, (v, n) in scores.items():
        summary.append({"claim": k if k.startswith(("signed", "fraction")) else f"collapse RMS {k}",
                        "value": v, "n": n})
    summary.append({"claim": "fluid (p0/sqrt(1+e) > 3.9): mean |<p> - p0/(1+e/2)|", "value": mp_err_half,
                    "n": int(fluid.sum())})
    summary.append({"claim": "fluid (p0/sqrt(1+e) > 3.9): mean |<p> - p0/sqrt(1+e)|", "value": mp_err_fast,
                    "n": int(fluid.sum())})
    name = "fig2_summary" + ("_quick" if args.quick else "")
    write_rows(RESULTS / f"{name}.csv", [dict(scene="cyclic", p0=float("nan"), e=float("nan"), seed=0, **s)
                                        for s in summary])
    write_rows(RESULTS / f"fig2_monotone{'_quick' if args.quick else ''}.csv",
               [dict(scene="cyclic", e=float("nan"), seed=0, **m) for m in mono])
    for m in mono:
        print(f"  p0={m['p0']:.2f}: Delta_CVT {m['delta_e0']:.4f} (e=0) -> {m['delta_emax']:.4f} "
              f"(e={es[-1]}), {m['steps_down']}/{m['steps']} steps down "
              f"({m['steps_down_per_seed']}/{m['steps_per_seed']} per seed)")
    for s in summary:
        print(f"  {s['claim']}: {s['value']:.4g} (n={s['n']})")

    plt = pyplot()
    fig, axes = plt.subplots(1, 4, figsize=(15, 3.6))
    cmap = plt.get_cmap("viridis")
    for i, ev in enumerate(es):
        sel = np.isclose(e, ev)
        o = np.argsort(p0[sel])
        axes[0].plot(p0[sel][o], d[sel][o], "o-", ms=3, color=cmap(i / max(1, len(es) - 1)),
                     label=f"e = {ev:.1f}")
    axes[0].axvline(P_C, color="b", ls="--", lw=0.8)
    axes[0].set_xlabel("p0")
    axes[0].set_ylabel("Δ_CVT")
    axes[0].set_title("(a) cyclic stretch")
    axes[0].legend(fontsize=7)
    pcm = plt.get_cmap("plasma")
    norm = plt.Normalize(min(p0s), max(p0s))
    for ax, x, xl, title in ((axes[1], mp, "⟨p⟩", "(b) against ⟨p⟩"),
                             (axes[2], pe_half, "p0 / (1 + e/2)", "(c) paper's p0_eff"),
                             (axes[3], pe_fast, "p0 / √(1 + e)", "(c') fast-cycle p0_eff")):
        sc = ax.scatter(x[stretched], d[stretched], c=p0[stretched], cmap=pcm, norm=norm, s=14,
                        label="stretched")
        if ax is axes[1]:
            ax.plot(ref_mp[order], ref_d[order], "k-", lw=1.2, label="unstretched")
        else:
            ax.plot(ref_p0, ref_d, "k-", lw=1.2, label="unstretched (x = p0)")
        ax.axvline(P_C, color="b", ls="--", lw=0.8)
        ax.axvline(P_HONEYCOMB, color="gray", ls=":", lw=0.8)
        ax.set_xlabel(xl)
        ax.set_title(title)
        ax.legend(fontsize=7)
    fig.colorbar(sc, ax=axes[1:], label="p0", shrink=0.8)
    savefig(fig, "fig2_cyclic" + ("_quick" if args.quick else ""))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
