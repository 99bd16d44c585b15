"""Figures the docs quote about the shipped static library and its held-out answers, from the files.

    python benchmarks/library_facts.py     # prints, and writes benchmarks/results/library/facts.md

* raw micrograph against exact labels, from the same renders (paired rows: one tissue, one view):
  the medians of var(p), area CV and Δ_CVT over the paper's world (uniform cells);
* the shear modulus: for how many tissues it was measured, by p0_eff band, and how many tissues
  fluid by p0_eff (>= 3.81) are rigid (G > sim.rigidity.FLUID_G);
* the share of the library's own rows outside its adequacy envelope, per model;
* the held-out heterogeneous fluid p0_eff error by p0_eff band and input
  (``benchmarks/results/realtissue/answers_static.csv``, from ``bench_real_tissue.py static``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "results" / "library" / "facts.md"
BANDS = [0.0, 3.81, 3.9, 4.0, 4.2, 9.0]


def _markdown(df: pd.DataFrame) -> str:
    """A DataFrame as a Markdown table (no tabulate dependency)."""
    df = df.reset_index()
    rows = [list(map(str, df.columns)), ["---"] * len(df.columns)]
    rows += [[f"{v:.4g}" if isinstance(v, float) else str(v) for v in r] for r in df.itertuples(index=False)]
    return "\n".join("| " + " | ".join(r) + " |" for r in rows)


def _band(x: pd.Series) -> pd.Series:
    return pd.cut(x, BANDS, right=False).astype(str)


def raw_against_labels(lib: pd.DataFrame) -> pd.DataFrame:
    """Medians of three observables over the paper's world, raw rows against their labels twins."""
    paper = lib[lib["world"] == "paper"]
    pairs = paper.pivot_table(index=["seed", "view"], columns="input", values=["var_p", "area_cv", "delta_cvt"])
    pairs = pairs.dropna()
    return pd.DataFrame({k: {"raw": float(pairs[(k, "raw")].median()), "labels": float(pairs[(k, "labels")].median())}
                         for k in ("var_p", "area_cv", "delta_cvt")}).T.assign(n_pairs=len(pairs))


def shear_modulus_coverage(lib: pd.DataFrame) -> tuple[pd.DataFrame, str]:
    """Share of tissues with a measured G by p0_eff band, and the rigid tissues that are fluid by p0_eff."""
    import sim

    t = lib.drop_duplicates("seed")
    measured = np.isfinite(t["shear_modulus"])
    table = t.assign(band=_band(t["p0_eff"]), measured=measured).groupby("band")["measured"].agg(["count", "mean"])
    fluid = t[measured & (t["p0_eff"] >= 3.81)]
    rigid = fluid[fluid["shear_modulus"] > sim.rigidity.FLUID_G]
    line = (f"{measured.mean():.1%} of {len(t)} tissues have a G; of the {len(fluid)} with a G that are fluid by "
            f"p0_eff >= 3.81, {len(rigid)} have G > {sim.rigidity.FLUID_G:g} ({(rigid['sigma_p0'] > 0).mean():.0%} of "
            f"those with a spread of p0, {int((rigid['world'] == 'paper').sum())} in the paper's world)")
    return table, line


def heldout_fluid_error(answers: pd.DataFrame) -> pd.DataFrame:
    """Mean |p0_eff error| of the measured held-out heterogeneous fluids, by band and input."""
    h = answers[(answers["set"] == "heterogeneous") & answers["measured"].astype(bool) & (answers["p0_eff"] >= 3.81)]
    err = (h["p0_eff_pred"] - h["p0_eff"]).abs()
    return h.assign(err=err, band=_band(h["p0_eff"])).groupby(["input", "band"])["err"].agg(["count", "mean"])


def envelope_share() -> str:
    """How many of each model's own training rows fall outside its envelope."""
    from cvtinfer.inference.library import Library

    out = []
    for kind in ("raw", "labels"):
        lib = Library.load("static").for_input(kind)
        ad = lib.adequacy()
        rows = lib.training_table.to_dict("records")
        share = np.mean([bool(ad.outside_envelope(r)) for r in rows])
        out.append(f"{kind} model: {share:.2%} of its {len(rows)} rows outside the envelope")
    return "; ".join(out)


def main() -> None:
    lib = pd.read_csv(ROOT / "models" / "static.csv")
    parts = ["# Figures about the shipped static library", "",
             "`python benchmarks/library_facts.py` (from `models/static.csv` and "
             "`benchmarks/results/realtissue/answers_static.csv`).", "",
             "## Raw micrograph against exact labels (paper's world, paired renders)", "",
             _markdown(raw_against_labels(lib)), ""]
    table, line = shear_modulus_coverage(lib)
    parts += ["## Shear modulus measured, by p0_eff band", "", _markdown(table), "", line, ""]
    parts += ["## The adequacy envelope on the library's own rows", "", envelope_share(), ""]
    answers = ROOT / "benchmarks" / "results" / "realtissue" / "answers_static.csv"
    if answers.exists():
        parts += ["## Held-out heterogeneous fluids: |p0_eff error| by band", "",
                  _markdown(heldout_fluid_error(pd.read_csv(answers))), ""]
    text = "\n".join(parts)
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
