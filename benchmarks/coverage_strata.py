"""Do the 90 % intervals cover 85–95 % in every stratum of a library's own prior? (issue 11)

The conformal intervals are calibrated per interval group (predicted phase × predicted cell-size
spread, :func:`cvtinfer.inference.model.interval_groups`); this script checks them *per stratum*
— phase (by the library's own definition) × cell-size variability × blur × start — from grouped
out-of-fold predictions of the shipped library (every view of a tissue in one fold), for raw
images and for label images, side by side with one quantile over the whole prior (``global``).
The group quantiles are computed from these same out-of-fold predictions, so overall coverage is
0.90 by construction; the finer strata (blur, start, true variability) are the check. Held-out strata of tissues made the way no library
is are in ``benchmarks/bench_real_tissue.py``; this is the within-prior check.

Run::

    python benchmarks/coverage_strata.py [static] [--targets e,p0,p0_eff,shear_modulus]

Writes ``benchmarks/results/library/coverage_strata_<library>.csv`` and ``.md``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd

OUT = Path(__file__).resolve().parent / "results" / "library"
LOW, HIGH = 0.85, 0.95


def strata(table: pd.DataFrame, p_solid: np.ndarray) -> pd.DataFrame:
    """The stratum labels of each library row (predicted phase, so that a user could use them too)."""
    return pd.DataFrame({
        "phase": np.where(p_solid >= 0.5, "solid", "fluid"),
        "variability": np.where(table["sigma_area"].to_numpy(float) > 0.15, "sigma_area>0.15", "sigma_area<=0.15"),
        "blur": np.where(table["blur_px"].to_numpy(float) > 1.6, "blur>1.6", "blur<=1.6"),
        "start": table["start"].fillna("scene").astype(str).to_numpy(),
    }, index=table.index)


def coverage_table(lib, targets, *, grouped: bool = True) -> pd.DataFrame:
    """Per stratum (and overall): n and the out-of-fold coverage of each target's interval
    (``grouped=False``: with one conformal quantile over the whole prior)."""
    from cvtinfer.inference.validation import coverage, cross_validate

    inf = lib.card["inference"]
    table = lib.training_table
    targets = [t for t in targets if t in inf["targets"]]
    fitted = list(inf["targets"])  # all of them: the interval groups use the predicted sigma_area
    calibration = dict(inf["calibration"])
    if not grouped:
        calibration.pop("q_group", None)
    cv = cross_validate(table, method=inf["method"], features=inf["features"], targets=fitted, k=inf["k"],
                        calibration=calibration, phase_by=inf.get("phase_by", "p0_eff"))
    s = strata(table, cv["p_solid"].to_numpy())
    rows = []
    for keys, idx in [(("all",), cv.index), *((k, g.index) for k, g in s.groupby(list(s.columns)))]:
        d = cv.loc[idx]
        rec = {"stratum": " ".join(keys), "n": len(d)}
        for t in targets:
            rec[f"cover_{t}"] = coverage(d[t], d[f"{t}_low"], d[f"{t}_high"], target=t)
        rows.append(rec)
    return pd.DataFrame(rows)


def main(argv=None) -> None:
    from cvtinfer.inference.library import Library

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("library", nargs="?", default="static")
    ap.add_argument("--targets", default="e,p0,p0_eff,shear_modulus")
    args = ap.parse_args(argv)
    root = Library.load(args.library)
    targets = args.targets.split(",")
    frames = []
    for kind in root.inputs:
        for grouped in (False, True):
            t = coverage_table(root.for_input(kind), targets, grouped=grouped)
            frames.append(t.assign(input=kind, quantile="per group" if grouped else "global"))
    df = pd.concat(frames, ignore_index=True)
    OUT.mkdir(parents=True, exist_ok=True)
    tag = Path(args.library).stem
    df.to_csv(OUT / f"coverage_strata_{tag}.csv", index=False)
    cols = [c for c in df.columns if c.startswith("cover_")]
    lines = [f"# 90 % interval coverage per stratum of the `{args.library}` library's prior", "",
             f"`python benchmarks/coverage_strata.py {args.library}`: grouped out-of-fold predictions (every view "
             "of a tissue in one fold); phase is the predicted one (by the library's phase definition), "
             "variability is the true sigma_area above or below 0.15. *global*: one conformal quantile over the "
             "whole prior; *per group*: one per interval group (what the library uses). The group quantiles come "
             "from these same out-of-fold rows: overall coverage is 0.90 by construction.", ""]
    for how in ("global", "per group"):
        strat = df[(df["stratum"] != "all") & (df["quantile"] == how)]
        lines.append(f"* {how}: strata outside {LOW:.2f}–{HIGH:.2f}: "
                     + ", ".join(f"{c[6:]} {int(((strat[c] < LOW) | (strat[c] > HIGH)).sum())} of "
                                 f"{int(strat[c].notna().sum())}" for c in cols) + "; range "
                     + ", ".join(f"{c[6:]} {strat[c].min():.2f}–{strat[c].max():.2f}" for c in cols) + ".")
    lines += ["", "| input | stratum | n | " + " | ".join(f"{c[6:]} global / per group" for c in cols) + " |",
              "|---|---|---|" + "---|" * len(cols)]
    wide = df.pivot_table(index=["input", "stratum", "n"], columns="quantile", values=cols, sort=False)
    for (kind, stratum, n), r in wide.iterrows():
        lines.append(f"| {kind} | {stratum} | {n} | "
                     + " | ".join(f"{r[(c, 'global')]:.2f} / {r[(c, 'per group')]:.2f}" for c in cols) + " |")
    (OUT / f"coverage_strata_{tag}.md").write_text("\n".join(lines) + "\n")
    pd.set_option("display.width", 200)
    print(df.round(3).to_string(index=False))
    print("\n" + "\n".join(lines[4:6]))


if __name__ == "__main__":
    main()
