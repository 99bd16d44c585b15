"""Choose the inference model by measured accuracy: kNN (several k), gradient boosting, extra trees.

For every candidate: cross-validation grouped by seed on the library's image views, and end to
end on held-out rendered raw images (see ``bench_inference_e2e.py``); also the time to fit the
model once (what ``Library.load(...).infer`` pays on first use).

Run::

    python benchmarks/bench_inference_methods.py --library /path/to/library.csv --n 100

Writes ``benchmarks/results/library/methods.csv``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_inference_e2e import RESULTS, evaluate, holdout_set, summary  # noqa: E402

CANDIDATES = [("knn", 5), ("knn", 10), ("knn", 20), ("gbr", 10), ("trees", 10)]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--library", required=True)
    ap.add_argument("--scene", default="static")
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--p0-max", type=float, default=5.8)
    ap.add_argument("--methods", default=",".join(f"{m}:{k}" for m, k in CANDIDATES))
    a = ap.parse_args(argv)

    from cvtinfer.inference.features import select_features
    from cvtinfer.inference.validation import calibrate_intervals, cross_validate, summarize_errors
    from cvtinfer.inference.library import Library

    base = Library.read(a.library)
    hold = holdout_set(a.scene, a.n, p0_range=(3.7, a.p0_max))
    rows = []
    for spec in a.methods.split(","):
        method, k = spec.split(":")
        k = int(k)
        table = base.training_table
        feats = select_features(table.columns, table=table)
        t0 = time.perf_counter()
        cal = calibrate_intervals(table, method=method, features=feats, k=k)
        t_cal = time.perf_counter() - t0
        cv = summarize_errors(cross_validate(table, method=method, features=feats, k=k, calibration=cal))
        lib = Library(base.table, {**base.card, "inference": {"method": method, "k": k, "features": feats,
                                                              "calibration": cal}}, name=base.name)
        t0 = time.perf_counter()
        lib.model()
        t_fit = time.perf_counter() - t0
        e2e = summary(evaluate(lib, hold))
        row = {"method": method, "k": k, "fit_s": t_fit, "calibrate_s": t_cal}
        for src, s in (("cv", cv), ("e2e", e2e)):
            for part in ("all", "solid", "fluid"):
                for col in ("mae_e", "mae_p0", "mae_p0_eff", "phase_acc", "cover_e", "cover_p0_eff"):
                    row[f"{src}_{part}_{col}"] = s.loc[part, col]
        rows.append(row)
        print(f"{method:6s} k={k:2d}  fit {t_fit:.2f} s | CV: MAE e {cv.loc['all', 'mae_e']:.3f} "
              f"(solid {cv.loc['solid', 'mae_e']:.3f}, fluid {cv.loc['fluid', 'mae_e']:.3f}), "
              f"p0_eff fluid {cv.loc['fluid', 'mae_p0_eff']:.3f}, phase {cv.loc['all', 'phase_acc']:.3f} | "
              f"e2e: MAE e {e2e.loc['all', 'mae_e']:.3f} (solid {e2e.loc['solid', 'mae_e']:.3f}, "
              f"fluid {e2e.loc['fluid', 'mae_e']:.3f}), p0_eff fluid {e2e.loc['fluid', 'mae_p0_eff']:.3f}, "
              f"phase {e2e.loc['all', 'phase_acc']:.3f}, cover e {e2e.loc['all', 'cover_e']:.2f} "
              f"p0_eff {e2e.loc['all', 'cover_p0_eff']:.2f}", flush=True)
    RESULTS.mkdir(parents=True, exist_ok=True)
    pd.DataFrame(rows).to_csv(RESULTS / "methods.csv", index=False)


if __name__ == "__main__":
    main()
