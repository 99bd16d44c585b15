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


def library_crosscheck(rows) -> list[dict]:
    """Compare this sweep with the shipped ``static`` library's exact-network rows.

    Both are the static scene at N = 256 measured as exact networks, with independent seeds
    (the library derives its own); their seed-mean observables at the common (p0, e) should
    agree within seed noise. Empty when no static library is shipped.
    """
    import numpy as np

    try:
        from cvtinfer.inference.library import Library
        table = Library.load("static").table
    except Exception as exc:  # noqa: BLE001 - no library shipped (yet): nothing to compare
        print(f"  (no shipped static library to compare with: {exc})")
        return []
    if "view" in table:
        table = table[table["view"] == "exact"]
    out = []
    mine: dict = {}
    for r in rows:
        mine.setdefault((round(r["p0"], 6), round(r["e"], 6)), []).append(r)
    lib = table.groupby([table["p0"].round(6), table["e"].round(6)])
    for k in ("mean_p", "p6", "delta_cvt", "var_p"):
        diffs = []
        for key, grp in lib:
            if key in mine:
                diffs.append(float(grp[k].mean()) - float(np.mean([r[k] for r in mine[key]])))
        if diffs:
            out.append({"claim": f"shipped static library (exact view) - this sweep: mean |d {k}|",
                        "value": float(np.mean(np.abs(diffs))), "n": len(diffs)})
    return out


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
    summary = analyse(rows, none, "static") + library_crosscheck(rows)
    write_rows(RESULTS / f"figS3_summary{q}.csv",
               [dict(scene="static", p0=float("nan"), e=float("nan"), seed=0, **s) for s in summary])
    for s in summary:
        print(f"  {s['claim']}: {s['value']:.4g} (n={s['n']})")
    figure(rows, none, "static", "Fig. S3 static stretch", f"figS3_static{q}", "p0 / (1 + e)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
