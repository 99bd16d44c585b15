"""Fig. S4: quenching p0 to p0_t = p0 / (1 + e) behaves like stretch.

Paper claims checked (printed, and in ``figS4_summary.csv``): Δ_CVT and ⟨p⟩ hardly tell the
degree of quench apart, while the pair (⟨p⟩, P(6)) does, within and about the solid phase.

Run: ``python benchmarks/paper/figS4_quench.py [--quick] [--workers 2]``
"""

from __future__ import annotations

import numpy as np

import sweeps
from _collapse import analyse, figure
from _common import RESULTS, column, ok, parser, run_sweep, write_rows


def main(argv=None) -> int:
    args = parser(__doc__.splitlines()[0]).parse_args(argv)
    rows = ok(run_sweep(sweeps.csv_path("quench", args.quick), sweeps.quench_points(args.quick),
                        workers=args.workers, fresh=args.fresh, plot_only=args.plot_only))
    none = ok(run_sweep(sweeps.csv_path("none", args.quick), sweeps.none_points(args.quick),
                        workers=args.workers, plot_only=args.plot_only))
    if not rows or not none:
        print("missing tissues: run without --plot-only")
        return 1
    q = "_quick" if args.quick else ""
    summary = analyse(rows, none, "quench")
    # compare with static stretch at the same (p0, e), where both were simulated
    static = {(r["p0"], r["e"]): r for r in ok(run_sweep(sweeps.csv_path("static", args.quick),
                                                          sweeps.static_points(args.quick), plot_only=True))
              if r["seed"] == 1}
    pairs = [(r, static[(r["p0"], r["e"])]) for r in rows if (r["p0"], r["e"]) in static and r["e"] > 0]
    for k in ("mean_p", "p6", "delta_cvt", "var_p"):
        if pairs:
            diff = np.array([a[k] - b[k] for a, b in pairs])
            summary.append({"claim": f"quench - static at same (p0,e): mean |d {k}|",
                            "value": float(np.mean(np.abs(diff))), "n": len(pairs)})
    write_rows(RESULTS / f"figS4_summary{q}.csv",
               [dict(scene="quench", p0=float("nan"), e=float("nan"), seed=0, **s) for s in summary])
    for s in summary:
        print(f"  {s['claim']}: {s['value']:.4g} (n={s['n']})")
    figure(rows, none, "quench", "Fig. S4 quench", f"figS4_quench{q}", "p0_t = p0 / (1 + e)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
