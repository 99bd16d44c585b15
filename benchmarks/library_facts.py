"""Figures the docs quote about the shipped static library and its held-out answers, from the files.

    python benchmarks/library_facts.py     # prints, and writes benchmarks/results/library/facts.md

* raw micrograph against exact labels, from the same renders (paired rows: one tissue, one view):
  the medians of var(p), area CV and Δ_CVT over the paper's world (uniform cells);
* the shear modulus: for how many tissues it was measured, by p0_eff band, and how many tissues
  fluid by p0_eff (>= 3.81) are rigid (G > sim.rigidity.FLUID_G);
* the share of the library's own rows outside its adequacy envelope, per model;
* the held-out heterogeneous fluid p0_eff error by p0_eff band and input
  (``benchmarks/results/realtissue/answers_static.csv``, from ``bench_real_tissue.py static``);
* rigidity (G >= G_SOLID) by p0_eff band and cell-size spread, and the out-of-fold phase accuracy
  of a classifier trained on each phase definition, scored against each (raw model), with how
  well P(solid) is calibrated for polydisperse tissues near the transition;
* which renders have a label-image row beside their raw row, by junction width, spread and cell
  size (a label image the front end could not measure when the library was built has none);
* the front end's error of the mean cell area, log(measured / true), by input and phase (what
  the reference-area interval holds);
* the hexagon fraction of the library's honeycomb-started solids by preparation and tension
  fluctuations (how much order a thermal-noise preparation leaves).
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


def rigid_by_spread(lib: pd.DataFrame) -> pd.DataFrame:
    """Share of tissues rigid by their measured G, by p0_eff band and cell-size spread sigma_area."""
    from cvtinfer.inference.model import G_SOLID

    t = lib.drop_duplicates("seed")
    t = t[np.isfinite(t["shear_modulus"])]
    spread = pd.cut(t["sigma_area"], [-0.01, 0.05, 0.3, 1.0], labels=["<0.05", "0.05-0.3", ">0.3"]).astype(str)
    rigid = t["shear_modulus"] >= G_SOLID
    return t.assign(band=_band(t["p0_eff"]), spread=spread, rigid=rigid).groupby(["band", "spread"])["rigid"].agg(
        ["count", "sum", "mean"])


def phase_by_definition() -> tuple[pd.DataFrame, pd.DataFrame]:
    """Out-of-fold phase accuracy of classifiers trained on each definition, scored against each
    (raw model of the static library), and P(solid) against the rigid share for polydisperse
    (sigma_area > 0.25) tissues at p0_eff 3.75-4.2."""
    from cvtinfer.inference.library import Library
    from cvtinfer.inference.model import solid_labels
    from cvtinfer.inference.validation import cross_validate

    lib = Library.load("static")
    inf = lib.card["inference"]
    table = lib.training_table
    acc, calib = {}, None
    for trained in ("p0_eff", "shear_modulus"):
        cv = cross_validate(table, method=inf["method"], features=inf["features"], targets=("p0_eff",), k=inf["k"],
                            phase_by=trained)
        said = cv["p_solid"].to_numpy() >= 0.5
        for scored in ("p0_eff", "shear_modulus"):
            y = solid_labels(cv, scored)
            known = np.isfinite(y)
            acc[(f"trained by {trained}", f"scored by {scored}")] = float((said[known] == (y[known] > 0.5)).mean())
        if trained == "shear_modulus":
            y = solid_labels(cv, "shear_modulus")
            near = (np.isfinite(y) & (table["sigma_area"].to_numpy() > 0.25) & (cv["p0_eff"].to_numpy() > 3.75)
                    & (cv["p0_eff"].to_numpy() < 4.2))
            bins = pd.cut(cv["p_solid"][near], [0, 0.1, 0.9, 0.99, 1.0], include_lowest=True).astype(str)
            calib = pd.DataFrame({"p_solid": bins, "rigid": y[near]}).groupby("p_solid")["rigid"].agg(["count", "mean"])
    table_acc = pd.Series(acc).unstack()
    return table_acc, calib


def label_rows_kept(lib: pd.DataFrame) -> pd.DataFrame:
    """Share of raw rows whose render also has a label-image row, by junction width, spread and cell size."""
    raw = lib[lib["input"] == "raw"]
    have = lib[lib["input"] == "labels"][["seed", "view"]].assign(labels=True)
    m = raw.merge(have, on=["seed", "view"], how="left")
    m["labels"] = m["labels"].fillna(False).astype(bool)
    parts = {
        "junction_width_px": pd.cut(m["junction_width_px"], [0, 1.5, 2.0, 2.5, 3.1]),
        "sigma_area": pd.cut(m["sigma_area"], [-0.01, 0.1, 0.2, 0.3, 0.4, 0.5]),
        "cell_diameter_px": pd.cut(m["cell_diameter_px"], [0, 20, 30, 45, 70]),
    }
    frames = [m.groupby(b.astype(str))["labels"].agg(["count", "mean"]).assign(by=name).rename_axis("bin")
              for name, b in parts.items()]
    return pd.concat(frames).reset_index().set_index(["by", "bin"])


def area_error(lib: pd.DataFrame) -> pd.DataFrame:
    """5 %, 50 %, 95 % of log(measured / true mean cell area) by input and phase (by measured G)."""
    from cvtinfer.inference.model import G_SOLID

    img = lib[lib["input"].isin(["raw", "labels"])]
    r = np.log(img["mean_area"] / (np.pi * img["cell_diameter_px"] ** 2 / 4.0))
    phase = np.where(img["shear_modulus"] >= G_SOLID, "solid", "fluid")
    return pd.DataFrame({"input": img["input"], "phase": phase, "r": r}).dropna().groupby(["input", "phase"])["r"].agg(
        count="count", q05=lambda x: x.quantile(0.05), q50="median", q95=lambda x: x.quantile(0.95))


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


def hexagons_by_preparation(lib: pd.DataFrame) -> pd.DataFrame:
    """How much order a preparation leaves: the share of varied honeycomb-started solids
    (p0_eff < 3.81, label images) with P(6) > 0.8, and their median P(6), by preparation and by
    the tension fluctuations of every phase (weak: sigma < 0.03)."""
    d = lib[(lib["input"] == "labels") & (lib["p0_eff"] < 3.81) & (lib["world"] == "varied")
            & (lib["start"] == "honeycomb")]
    d = d.assign(ordered=d["p6"] > 0.8, tension=np.where(d["tension_sigma"] < 0.03, "weak", "stronger"))
    return d.groupby(["prep", "tension"]).agg(count=("p6", "size"), share_p6_above_0_8=("ordered", "mean"),
                                              median_p6=("p6", "median"))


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
    parts += ["## Rigid (G >= 1e-4) by p0_eff band and cell-size spread", "", _markdown(rigid_by_spread(lib)), ""]
    acc, calib = phase_by_definition()
    parts += ["## Phase accuracy out of fold, by the definition trained on and scored against (raw model)", "",
              _markdown(acc), "", "P(solid) of the classifier trained on G against the rigid share, polydisperse "
              "tissues (sigma_area > 0.25) at p0_eff 3.75-4.2:", "", _markdown(calib), ""]
    parts += ["## Renders with a label-image row beside their raw row", "", _markdown(label_rows_kept(lib)), ""]
    parts += ["## log(measured / true mean cell area), by input and phase", "", _markdown(area_error(lib)), ""]
    parts += ["## Order left by the preparation: honeycomb-started varied solids (label images)", "",
              _markdown(hexagons_by_preparation(lib)), ""]
    held = ROOT / "benchmarks" / "results" / "realtissue" / "heldout_heterogeneous.csv"
    if held.exists():
        h = pd.read_csv(held)
        h = h[(h["input"] == "labels") & (h["p0_eff"] < 3.81) & (h["start"] == "honeycomb")]
        parts += ["Held-out heterogeneous honeycomb-started solids (labels), median P(6) by preparation:", "",
                  _markdown(h.groupby("prep")["p6"].agg(["count", "median"])), ""]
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
