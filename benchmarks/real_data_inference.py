"""What the libraries answer on the real images of ../shared/data/real, side by side (issue 11, item 4).

    python benchmarks/real_data_inference.py [--root ../shared/data/real] LIBRARY [LIBRARY ...]

Every real input is analysed as a user would (``cvtinfer.analyze``) with each library given (a
shipped name or a library CSV):

* MDCK (Armengol-Collado et al. 2023): the raw stacks Image1 and Image53 (junction channel, z-max),
  their published hand polygons as a network, and the same polygons rasterised to a label image
  (how a lab's hand segmentation arrives);
* EpiTools: its label image; ForSys: two skeleton frames; Skeletor: the raw frames and their
  skeletons (two cell types: histoblasts and larval cells).

For each: the measured ⟨p⟩, var(p), area CV and P(6); the inferred e, p0_eff (90 % intervals) and
phase; whether the answer is backed (``confident``), the adequacy verdict and the segmentation's
plausibility. Then, per MDCK field, whether the raw image and the hand polygons of the same field
give overlapping intervals. Writes numbers only (the data may not be shipped) to
``benchmarks/results/real/inference_<library>.csv`` and ``benchmarks/results/real/inference.md``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np
import pandas as pd

HERE = Path(__file__).resolve().parent
OUT = HERE / "results" / "real"
sys.path.insert(0, str(HERE))
from real_images import find_root, hand_polygons  # noqa: E402


def rasterised(net) -> np.ndarray:
    """The hand polygons as a label image (0 outside every polygon), pixel centres inside each."""
    from skimage.draw import polygon as fill

    v = net.vertices
    shape = (int(np.ceil(v[:, 1].max())) + 3, int(np.ceil(v[:, 0].max())) + 3)
    labels = np.zeros(shape, np.int32)
    for c in range(net.n_cells):
        xy = v[net.cell_vertices[net.cell_offsets[c]:net.cell_offsets[c + 1]]]
        rr, cc = fill(xy[:, 1], xy[:, 0], shape)
        labels[rr, cc] = c + 1
    return labels


def inputs(root: Path) -> list[tuple[str, object, dict]]:
    """(name, path or object, analyze keywords) of every real input."""
    from cvtinfer.io.images import read_image

    mdck = root / "armengol2023_mdck"
    out = []
    for name in ("Image1", "Image53"):
        out.append((f"MDCK {name} raw", read_image(mdck / "data" / "tif" / f"{name}.tif", channel=1, project="max"),
                    {"kind": "raw"}))
        hand = hand_polygons(root, name)
        out.append((f"MDCK {name} hand polygons", hand, {"kind": "network"}))
        out.append((f"MDCK {name} hand polygons as labels", rasterised(hand), {"kind": "labels"}))
    out.append(("MDCK Image53 8-bit composite", mdck / "scripts" / "Example" / "Image.tif", {"channel": 1}))
    epi = root / "epitools" / "sample_data" / "8bitDataset"
    out.append(("EpiTools labels", epi / "test_image-projected-segmented.tif", {}))
    for t in ("t_0", "t_4"):
        out.append((f"ForSys skeleton {t}", root / "forsys" / "examples" / "data" / "in_vivo" / f"{t}.tif", {}))
    skel = root / "skeletor_pupal_abdomen"
    for f in sorted(skel.rglob("*.tif")):
        out.append((f"Skeletor {f.relative_to(skel)}", f, {}))
    return out


def analyse(lib, name: str, source, kw: dict) -> dict:
    """One input through cvtinfer.analyze: its observables and the answer, flattened."""
    import cvtinfer
    from cvtinfer.errors import CvtinferError

    try:
        res = cvtinfer.analyze(source, library=lib, **kw)
    except CvtinferError as exc:
        return {"input": name, "error": str(exc)[:200]}
    o, a = res.observables, res.inference
    row = {"input": name, "kind": res.kind, "n_cells": o["n_cells"], "mean_p": o["mean_p"], "var_p": o["var_p"],
           "area_cv": o.get("area_cv"), "p6": o["p6"], "delta_cvt": o["delta_cvt"],
           "plausible": res.quality.get("plausible") if isinstance(res.quality, dict) else None,
           "model_input": a.get("model_input", "raw"), "confident": a.get("confident"),
           "in_distribution": a["in_distribution"], "adequacy": a.get("adequacy", {}).get("verdict"),
           "phase": a["phase"], "p_solid": a["p_solid"], "phase_definition": a.get("phase_definition", "p0_eff < 3.81"),
           "phase_identified": a.get("identifiable", {}).get("phase")}
    for t in ("e", "p0", "p0_eff", "sigma_area", "shear_modulus"):
        if t in a:
            band = a[t].get("model_interval", [a[t]["low"], a[t]["high"]])
            row.update({t: a[t]["value"], f"{t}_low": a[t]["low"], f"{t}_high": a[t]["high"],
                        f"{t}_model_low": band[0], f"{t}_model_high": band[1]})
    return row


def overlaps(df: pd.DataFrame) -> list[dict]:
    """Per MDCK field: do the raw image's and the hand polygons' intervals overlap?"""
    out = []
    for field in ("Image1", "Image53"):
        raw = df[df["input"] == f"MDCK {field} raw"]
        for hand_name in (f"MDCK {field} hand polygons", f"MDCK {field} hand polygons as labels"):
            hand = df[df["input"] == hand_name]
            if raw.empty or hand.empty or "e_low" not in df:
                continue
            r, h = raw.iloc[0], hand.iloc[0]
            rec = {"field": field, "against": hand_name.split(f"{field} ")[1]}
            for t in ("e", "p0_eff"):
                for kind, (lo, hi) in (("reported", (f"{t}_low", f"{t}_high")),
                                       ("model", (f"{t}_model_low", f"{t}_model_high"))):
                    rec[f"{t}_{kind}_overlap"] = bool(max(r[lo], h[lo]) <= min(r[hi], h[hi]))
            out.append(rec)
    return out


def _interval(row, t, model=False) -> str:
    lo, hi = (f"{t}_model_low", f"{t}_model_high") if model else (f"{t}_low", f"{t}_high")
    if t not in row or not isinstance(row[t], float) or math.isnan(row[t]):
        return "–"
    return f"{row[t]:.3f} [{row[lo]:.3f}, {row[hi]:.3f}]"


def markdown(results: dict[str, pd.DataFrame]) -> str:
    lines = ["# Real images: what each library answers", "",
             "`python benchmarks/real_data_inference.py " + " ".join(map(_shown, results)) + "` (numbers only; the data are "
             "not shipped). *backed* = the answer is confident (adequate model, plausible segmentation); an "
             "answer that is not backed reports the library's whole range, and the model's own interval is "
             "given in brackets after it.", ""]
    for name, df in results.items():
        defs = sorted(set(df["phase_definition"].dropna())) if "phase_definition" in df else []
        lines += [f"## library `{_shown(name)}`", "",
                  f"*phase*: solid means {', '.join(defs) or 'p0_eff < 3.81'}; P(solid) in brackets, `*` where the "
                  "phase is identified. *G*: the inferred shear modulus (K_A A0), where the library has it.", "",
                  "| input | kind → model | cells | ⟨p⟩ | var(p) | area CV | e | p0_eff | G | phase | backed | adequacy |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for _, r in df.iterrows():
            if isinstance(r.get("error"), str):
                lines.append(f"| {r['input']} | error: {r['error']} |" + " |" * 10)
                continue
            e = _interval(r, "e") if r["confident"] else f"not backed ({_interval(r, 'e', True)})"
            pe = _interval(r, "p0_eff") if r["confident"] else f"not backed ({_interval(r, 'p0_eff', True)})"
            g = _interval(r, "shear_modulus", not r["confident"])
            star = "*" if r.get("phase_identified") is True else ""
            lines.append(f"| {r['input']} | {r['kind']} → {r['model_input']} | {int(r['n_cells'])} | {r['mean_p']:.3f} "
                         f"| {r['var_p']:.4f} | {r['area_cv']:.3f} | {e} | {pe} | {g} | {r['phase']}{star} ({r['p_solid']:.2f}) "
                         f"| {'yes' if r['confident'] else 'no'} | {r['adequacy']} |")
        ov = overlaps(df)
        if ov:
            lines += ["", "Raw image against the hand polygons of the same field (model intervals):", ""]
            for o in ov:
                lines.append(f"* {o['field']} vs {o['against']}: e {'overlap' if o['e_model_overlap'] else 'DISJOINT'}, "
                             f"p0_eff {'overlap' if o['p0_eff_model_overlap'] else 'DISJOINT'}")
        lines.append("")
    if any(_shown(n) == "static_0_1.csv" for n in results):
        lines.append("(`static_0_1.csv` is cvtinfer 0.1's shipped static library: `git show e1a6a9d^:models/static.csv`, "
                     "and its `.json` card beside it.)")
    return "\n".join(lines)


def _shown(name: str) -> str:
    """A library as the report names it: a shipped name, or a CSV's file name (no local folders)."""
    return Path(name).name if name.endswith(".csv") else name


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("libraries", nargs="+")
    ap.add_argument("--root")
    args = ap.parse_args(argv)
    from cvtinfer.inference.library import Library

    root = find_root(args.root)
    items = inputs(root)
    results = {}
    OUT.mkdir(parents=True, exist_ok=True)
    for name in args.libraries:
        lib = Library.load(name)
        df = pd.DataFrame([analyse(lib, *item) for item in items])
        tag = Path(name).stem
        df.to_csv(OUT / f"inference_{tag}.csv", index=False)
        results[name] = df
        cols = [c for c in ("input", "kind", "model_input", "n_cells", "mean_p", "var_p", "area_cv", "e", "e_low",
                            "e_high", "p0_eff", "p0_eff_low", "p0_eff_high", "phase", "confident", "adequacy")
                if c in df]
        print(f"\n== library {name}")
        print(df[cols].round(3).to_string(index=False))
        print(json.dumps(overlaps(df), indent=1))
    (OUT / "inference.md").write_text(markdown(results))


if __name__ == "__main__":
    main()
