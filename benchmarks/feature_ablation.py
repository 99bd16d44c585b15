"""What the size-topology features add: cross-validated accuracy with and without them.

    python benchmarks/feature_ablation.py [LIBRARY]    # default: the shipped static library

Junction tension ties a stretched cell's area to its number of sides (Lewis's law) and sets its
corner angles, while a tissue near its rest area keeps the target areas its cells were born
with. ``area_n_corr``, ``lewis_slope`` and ``area_excess_corr`` (``docs/observables.md``)
measure those couplings. (``angle_dev``, the junction angles' deviation from 120°, is measured
but not a feature: it reads the junction-tension fluctuations as much as the stretch, and with it
the held-out heterogeneous tissues' intervals covered e in 0.83 / 0.78 (raw / labels) against
0.87 / 0.84 without: ``benchmarks/results/realtissue/summary_static_with_angle_dev.csv``, from
``bench_real_tissue.py static`` with ``angle_dev`` added to the features and the library refitted.) This script fits the library's model (its
card's method and features) with and without them, grouped cross-validation exactly as the
card's (:func:`cvtinfer.inference.validation.cross_validate`, same folds), per input (raw images,
exact labels), and reports MAE(e) in the solid and MAE(p0_eff) in the fluid (phase by the
tissue's measured rigidity), over the whole prior and over its varied tissues (cell-size spread
at least 0.15, as the held-out heterogeneous set has), with the rank correlation of each feature
with e among the varied solids. Writes ``benchmarks/results/library/feature_ablation.md``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "results" / "library" / "feature_ablation.md"
NEW = ("area_n_corr", "lewis_slope", "area_excess_corr")


def _score(oof: pd.DataFrame, table: pd.DataFrame) -> dict:
    import sim

    g = table["shear_modulus"].to_numpy(float)
    solid = g > sim.rigidity.FLUID_G
    varied = table["sigma_area"].to_numpy(float) >= 0.15
    err_e = np.abs(oof["e_pred"] - oof["e"]).to_numpy()
    err_p = np.abs(oof["p0_eff_pred"] - oof["p0_eff"]).to_numpy()
    return {"solid MAE(e)": err_e[solid].mean(), "fluid MAE(p0_eff)": err_p[~solid].mean(),
            "varied solid MAE(e)": err_e[solid & varied].mean(), "varied fluid MAE(p0_eff)": err_p[~solid & varied].mean(),
            "rows": len(table)}


def main(argv=None) -> None:
    from scipy.stats import spearmanr

    from cvtinfer.inference.library import Library
    from cvtinfer.inference.validation import cross_validate

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("library", nargs="?", default=str(ROOT / "models" / "static.csv"))
    a = ap.parse_args(argv)
    lib = Library.read(a.library)
    card = lib.card
    inf = card["inference"]
    table = lib.table
    missing = [f for f in NEW if f not in table]
    if missing:
        raise SystemExit(f"{a.library}: the library has no column {', '.join(missing)}; rebuild it")
    lines = [f"# Size-topology features: cross-validated accuracy with and without them ({Path(a.library).name})", "",
             "`python benchmarks/feature_ablation.py` (the card's method and folds; phase by measured rigidity; "
             "'varied': cell-size spread sigma_area >= 0.15).", ""]
    rows = []
    for inp, model in (("raw", inf), ("labels", card.get("inference_by_input", {}).get("labels", inf))):
        t = table[(table["input"] == inp) & table["shear_modulus"].notna()].reset_index(drop=True)
        feats = list(model["features"]) if "features" in model else list(inf["features"])
        for name, fs in (("with", feats), ("without", [f for f in feats if f not in NEW])):
            oof = cross_validate(t, method=model.get("method", inf["method"]), features=fs, targets=("e", "p0_eff"),
                                 k=model.get("k", inf["k"]), phase_by=model.get("phase_by", inf.get("phase_by", "p0_eff")))
            rows.append({"input": inp, "features": name, **_score(oof, t)})
            print(rows[-1], flush=True)
    res = pd.DataFrame(rows)
    lines += ["| input | features | rows | solid MAE(e) | fluid MAE(p0_eff) | varied solid MAE(e) | varied fluid MAE(p0_eff) |",
              "|---|---|---|---|---|---|---|"]
    lines += [f"| {r.input} | {r.features} | {r.rows} | {r['solid MAE(e)']:.4f} | {r['fluid MAE(p0_eff)']:.4f} | "
              f"{r['varied solid MAE(e)']:.4f} | {r['varied fluid MAE(p0_eff)']:.4f} |" for _, r in res.iterrows()]
    import sim

    lines += ["", "Spearman rank correlation with e among varied solids (sigma_area >= 0.15, G > FLUID_G):", "",
              "| feature | raw | labels |", "|---|---|---|"]
    for f in (c for c in (*NEW, "angle_dev") if c in table):
        rho = []
        for inp in ("raw", "labels"):
            t = table[(table["input"] == inp) & (table["shear_modulus"] > sim.rigidity.FLUID_G) & (table["sigma_area"] >= 0.15)]
            rho.append(spearmanr(t[f], t["e"]).statistic)
        lines.append(f"| `{f}` | {rho[0]:+.2f} | {rho[1]:+.2f} |")
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
