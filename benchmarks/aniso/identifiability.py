"""How much of an imposed shape anisotropy a tissue keeps: solid against fluid, with and without activity.

An affine stretch of ratio ``(1 + e_aniso)**2`` gives cells whose mean shape tensor has
``shape_log_ratio = 2 ln(1 + e_aniso)``; what the tissue shows after the hold, over that, is the
fraction of the imposed anisotropy it *kept*. Read from a tensor library's exact networks
(``view == "exact"``, no imaging), binned by phase (``p0_eff`` against 3.81) and by the
junction-tension fluctuations of the tissue (``tension_sigma``, the activity that drives
rearrangements). Also the cross-validated error of ``e_aniso`` per bin, from the library's
raw image views (grouped by tissue).

Run: ``python benchmarks/aniso/identifiability.py [--library models/aniso_static.csv]``; writes
``benchmarks/results/aniso/identifiability.csv`` / ``.md`` and ``identifiability.png``.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[2]
OUT = ROOT / "benchmarks" / "results" / "aniso"


def kept(table: pd.DataFrame) -> pd.DataFrame:
    """Per exact-view tissue with e_aniso >= 0.05: the kept fraction of the affine shape anisotropy."""
    t = table[(table["view"] == "exact") & (table["e_aniso"] >= 0.05)].copy()
    t["affine_log_ratio"] = 2 * np.log1p(t["e_aniso"])
    t["kept"] = t["shape_log_ratio"] / t["affine_log_ratio"]
    t["phase"] = np.where(t["p0_eff"] < 3.81, "solid", "fluid")
    sig = t["tension_sigma"] if "tension_sigma" in t else pd.Series(0.0, index=t.index)
    t["activity"] = pd.cut(sig.fillna(0.0), [-1, 0.03, 0.08, 1.0], labels=["σ < 0.03", "0.03-0.08", "σ > 0.08"])
    return t


def cv_errors(table: pd.DataFrame, lib_card: dict) -> pd.DataFrame:
    from cvtinfer.inference.validation import cross_validate

    inf = lib_card["inference"]
    img = table[table["view"] != "exact"]
    if "input" in img:  # the raw micrographs, as the card's own model (label images have theirs)
        img = img[img["input"] == "raw"]
    img = img.reset_index(drop=True)
    cv = cross_validate(img, method=inf["method"], features=inf["features"], targets=("e_aniso",), k=inf["k"])
    img = img.assign(e_aniso_pred=cv["e_aniso_pred"].to_numpy())
    return img


def main(argv=None) -> pd.DataFrame:
    from cvtinfer.inference.library import Library

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--library", default=str(ROOT / "models" / "aniso_static.csv"))
    args = ap.parse_args(argv)
    lib = Library.read(args.library)
    t = kept(lib.table)
    img = cv_errors(lib.table, lib.card)
    img["phase"] = np.where(img["p0_eff"] < 3.81, "solid", "fluid")
    sig = img["tension_sigma"].fillna(0.0) if "tension_sigma" in img else pd.Series(0.0, index=img.index)
    img["activity"] = pd.cut(sig, [-1, 0.03, 0.08, 1.0], labels=["σ < 0.03", "0.03-0.08", "σ > 0.08"])
    rows = []
    for (ph, act), g in t.groupby(["phase", "activity"], observed=True):
        h = img[(img.phase == ph) & (img.activity == act)]
        rows.append({"phase": ph, "activity": str(act), "n_tissues": len(g),
                     "kept_median": float(g["kept"].median()), "kept_q10": float(g["kept"].quantile(0.1)),
                     "kept_q90": float(g["kept"].quantile(0.9)),
                     "cv_mae_e_aniso": float(np.mean(np.abs(h.e_aniso_pred - h.e_aniso))) if len(h) else math.nan,
                     "sd_e_aniso": float(h.e_aniso.std()) if len(h) else math.nan})
    res = pd.DataFrame(rows)
    OUT.mkdir(parents=True, exist_ok=True)
    res.to_csv(OUT / "identifiability.csv", index=False)
    lines = ["| phase | junction-tension fluctuations | tissues | anisotropy kept (median, 10-90 %) | CV MAE(e_aniso) | sd of e_aniso |",
             "|---|---|---|---|---|---|"]
    for _, r in res.iterrows():
        lines.append(f"| {r.phase} | {r.activity} | {r.n_tissues} | {r.kept_median:.2f} ({r.kept_q10:.2f}-{r.kept_q90:.2f}) | "
                     f"{r.cv_mae_e_aniso:.3f} | {r.sd_e_aniso:.3f} |")
    (OUT / "identifiability.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.5, 3.6), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    sig = t["tension_sigma"].fillna(0.0) if "tension_sigma" in t else np.zeros(len(t))
    sc = ax.scatter(t["p0_eff"], t["kept"], c=sig, s=10, cmap="viridis")
    fig.colorbar(sc, ax=ax, label="junction-tension fluctuations σ")
    ax.axvline(3.81, color="k", ls="--", lw=0.8)
    ax.axhline(1.0, color="0.5", ls=":", lw=0.8)
    ax.set_xlabel("p0_eff")
    ax.set_ylabel("shape anisotropy kept (measured / affine)")
    ax.set_title("exact networks of the tensor library, e_aniso >= 0.05", fontsize=9)
    fig.savefig(OUT / "identifiability.png", dpi=110)
    return res


if __name__ == "__main__":
    main()
