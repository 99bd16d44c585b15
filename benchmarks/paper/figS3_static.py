"""Fig. S3: static stretch collapses on p0_eff = p0 / (1 + e) in the fluid.

Paper claims checked (printed, and in ``figS3_summary.csv``): good collapse of Δ_CVT on
p0_eff in the fluid for all static stretches; ⟨p⟩ cannot go below 3.72 (honeycomb). Also
scored: how well (⟨p⟩, P(6)) identify e across seeds (this sweep has two seeds per point).

Run: ``python benchmarks/paper/figS3_static.py [--quick] [--workers 2]``
"""

from __future__ import annotations

import sweeps
from _collapse import analyse, figure
from _common import RESULTS, ok, parser, run_sweep, write_rows


def main(argv=None) -> int:
    args = parser(__doc__.splitlines()[0]).parse_args(argv)
    rows = ok(run_sweep(sweeps.csv_path("static", args.quick), sweeps.static_points(args.quick),
                        workers=args.workers, fresh=args.fresh, plot_only=args.plot_only))
    none = ok(run_sweep(sweeps.csv_path("none", args.quick), sweeps.none_points(args.quick),
                        workers=args.workers, plot_only=args.plot_only))
    if not rows or not none:
        print("missing tissues: run without --plot-only")
        return 1
    q = "_quick" if args.quick else ""
    summary = analyse(rows, none, "static")
    write_rows(RESULTS / f"figS3_summary{q}.csv",
               [dict(scene="static", p0=float("nan"), e=float("nan"), seed=0, **s) for s in summary])
    for s in summary:
        print(f"  {s['claim']}: {s['value']:.4g} (n={s['n']})")
    figure(rows, none, "static", "Fig. S3 static stretch", f"figS3_static{q}", "p0 / (1 + e)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
