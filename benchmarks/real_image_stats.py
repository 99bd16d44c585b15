"""Imaging characteristics of real junction micrographs, and the estimator checked on rendered truth.

    python benchmarks/real_image_stats.py [--root ../shared/data/real] [--quick]

:func:`cvtinfer.front.imaging.estimate_imaging` on

* every raw image in the real-data folder (kind ``raw`` by auto-detection; label images and
  skeletons have no imaging to measure), and
* rendered vertex-model tissues of known settings (:func:`cvtinfer.front.render.render_network`):
  a base setting and one knob changed at a time, plus an MDCK-like combination, so that every
  estimate stands next to the value it should read.

Writes ``benchmarks/results/real/imaging_stats.csv`` (one row per image: source, settings as
``true_<key>`` for rendered ones, estimates) and ``imaging_stats.md`` (the real images' table, and
the validation table: truth vs estimate for the knob that was changed). Numbers only; no image
of the unlicensed data is written.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
OUT = HERE / "results" / "real"
sys.path.insert(0, str(HERE))

from real_images import find_root  # noqa: E402

#: the base rendering, then one change per row: (label, changed settings, keys that should follow)
BASE = dict(cell_diameter_px=30.0, junction_width_px=1.5, blur_px=1.0, snr=10.0, background=0.1, illumination=0.3,
            intensity_cv=0.25)
VARIANTS = [
    ("base", {}),
    ("d 16", dict(cell_diameter_px=16.0)),
    ("d 45", dict(cell_diameter_px=45.0)),
    ("blur 0.7", dict(blur_px=0.7)),
    ("blur 2", dict(blur_px=2.0)),
    ("width 3", dict(junction_width_px=3.0)),
    ("snr 4", dict(snr=4.0)),
    ("snr 25", dict(snr=25.0)),
    ("background 0.3", dict(background=0.3)),
    ("illumination 0", dict(illumination=0.0)),
    ("illumination 0.6", dict(illumination=0.6)),
    ("intensity_cv 0", dict(intensity_cv=0.0)),
    ("intensity_cv 0.5", dict(intensity_cv=0.5)),
    ("texture 0.2", dict(junction_texture=0.2)),
    ("texture 0.4", dict(junction_texture=0.4)),
    ("vertex 0.3", dict(vertex_brightness=0.3)),
    ("vertex 0.8", dict(vertex_brightness=0.8)),
    ("curvature 0.04", dict(junction_curvature=0.04)),
    ("curvature 0.08", dict(junction_curvature=0.08)),
    ("angle relax 0.5", dict(junction_angle_relax=0.5)),
    ("angle relax 1", dict(junction_angle_relax=1.0)),
    ("nuclei 0.15", dict(nuclei=0.15, cytoplasm=0.05)),
    ("cytoplasm 0.15", dict(cytoplasm=0.15)),
    ("psf anisotropy 0.3 @ 30", dict(psf_anisotropy=0.3, psf_angle_deg=30.0)),
    ("psf anisotropy 0.6 @ 120", dict(psf_anisotropy=0.6, psf_angle_deg=120.0)),
    ("poisson noise", dict(noise="poisson")),
    ("offset 0.5", dict(offset=0.5)),
    ("MDCK-like", dict(cell_diameter_px=42.0, junction_width_px=2.0, blur_px=1.3, snr=6.0, background=0.15,
                       illumination=0.5, intensity_cv=0.35, junction_texture=0.25, junction_curvature=0.07,
                       junction_angle_relax=0.5, noise="poisson")),
]
#: estimate key -> the rendering parameter it estimates (validated one to one)
PAIRS = {
    "cell_diameter_px": "cell_diameter_px", "snr": "snr", "background": "background",
    "illumination": "illumination", "intensity_cv": "intensity_cv", "junction_texture": "junction_texture",
    "vertex_brightness": "vertex_brightness", "nuclei": "nuclei", "junction_curvature": "junction_curvature",
    "psf_anisotropy": "psf_anisotropy", "psf_angle_deg": "psf_angle_deg",
}
SHOW = ["cell_diameter_px", "profile_sd_px", "junction_width_px", "blur_px", "snr", "noise_ratio_peak", "background",
        "dark_fraction", "illumination", "intensity_cv", "junction_texture", "vertex_brightness", "nuclei",
        "junction_curvature", "junction_bend_deg", "psf_anisotropy", "psf_angle_deg", "n_cells"]


def profile_sd(settings: dict) -> float:
    """The junction profile s.d. a rendering should read: box width and blur combined."""
    return math.sqrt(settings["junction_width_px"] ** 2 / 12.0 + settings["blur_px"] ** 2)


def rendered_rows(quick: bool) -> list[dict]:
    from cvtinfer.front.imaging import estimate_imaging
    from cvtinfer.front.render import render_network
    from cvtinfer.geometry.network import load_network

    net = load_network(HERE / "results" / "segmentation" / "tissues" / "vm_p3.90_e0.2.npz")
    rows = []
    variants = VARIANTS[:4] if quick else VARIANTS
    for label, change in variants:
        settings = {**BASE, **change}
        r = render_network(net, seed=1, **settings)
        t = time.perf_counter()
        est = estimate_imaging(r.image)
        row = {"source": "rendered", "image": label, "seconds": round(time.perf_counter() - t, 2)}
        row.update({f"true_{k}": v for k, v in settings.items()})
        row["true_profile_sd_px"] = profile_sd(settings)
        row.update(est)
        rows.append(row)
        print(label, {k: round(est[k], 3) for k in PAIRS}, flush=True)
    return rows


def real_rows(root: Path) -> list[dict]:
    from cvtinfer.errors import CvtinferError
    from cvtinfer.front.imaging import estimate_imaging
    from cvtinfer.io.images import read_image

    rows = []
    for f in sorted(root.rglob("*.tif")):
        img = read_image(f)
        if img.kind != "raw":
            continue
        t = time.perf_counter()
        try:
            est = estimate_imaging(img.data)
            note = ""
        except CvtinferError as exc:
            est, note = {}, exc.message
        rows.append({"source": "real", "image": str(f.relative_to(root)), "seconds": round(time.perf_counter() - t, 2),
                     "note": note, **est})
        print(rows[-1]["image"], {k: round(est.get(k, math.nan), 3) for k in PAIRS}, flush=True)
    return rows


def fmt(v) -> str:
    if isinstance(v, (float, np.floating)):
        return "" if not np.isfinite(v) else f"{v:.3g}"
    return str(v)


def markdown(real: pd.DataFrame, rend: pd.DataFrame) -> str:
    lines = ["# Imaging characteristics: real micrographs, and the estimator on rendered truth", "",
             "Generated by `python benchmarks/real_image_stats.py`; definitions in `cvtinfer/front/imaging.py`. "
             "Keys named like a parameter of `render_network` estimate it; the validation table below says "
             "how well.", "", "## Real raw images", ""]
    cols = ["image"] + SHOW
    if len(real):
        lines += ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
        for _, r in real.iterrows():
            lines.append("| " + " | ".join(fmt(r.get(c, "")) for c in cols) + " |")
    lines += ["", "## Validation on rendered images (vertex-model tissue, 256 cells; one setting changed at a time)", "",
              "Base: " + ", ".join(f"{k}={v}" for k, v in BASE.items()) + ". Each cell: estimate (truth).", ""]
    keys = ["profile_sd_px"] + list(PAIRS)
    lines += ["| rendering | " + " | ".join(keys) + " | junction_bend_deg | noise_ratio_peak |",
              "|" + "---|" * (len(keys) + 3)]
    for _, r in rend.iterrows():
        cells = []
        for k in keys:
            truth = r.get(f"true_{PAIRS.get(k, k)}", np.nan)
            if k in ("vertex_brightness", "nuclei", "junction_texture", "junction_curvature", "psf_anisotropy") and \
                    not np.isfinite(truth if isinstance(truth, float) else np.nan):
                truth = 0.0
            if k == "psf_angle_deg" and not r.get("true_psf_anisotropy", 0):
                cells.append("")
                continue
            cells.append(f"{fmt(r[k])} ({fmt(truth)})")
        lines.append(f"| {r['image']} | " + " | ".join(cells) + f" | {fmt(r['junction_bend_deg'])} | "
                     f"{fmt(r['noise_ratio_peak'])} |")
    lines += ["", "### How far each estimate is from its truth (rows where the truth is not 0)", "",
              "| estimate | rows | median estimate / truth | range |", "|---|---|---|---|"]
    for k in keys:
        if k == "psf_angle_deg":
            continue
        truth = rend.get(f"true_{PAIRS.get(k, k)}")
        if truth is None:
            continue
        t = pd.to_numeric(truth, errors="coerce")
        sel = t.notna() & (t != 0) & rend[k].notna()
        if k == "illumination":
            sel &= rend.image.ne("MDCK-like")
        if sel.sum() < 2:
            continue
        ratio = rend.loc[sel, k] / t[sel]
        lines.append(f"| {k} | {int(sel.sum())} | {ratio.median():.3g} | {ratio.min():.3g}-{ratio.max():.3g} |")
    lines += ["", "Truth of `profile_sd_px` is `sqrt(junction_width_px² / 12 + blur_px²)`; `nuclei` rows also have "
              "cytoplasm; `noise_ratio_peak` should read 1 for Gaussian noise and `sqrt(1 / background)` "
              "(3.2 here) for `noise=\"poisson\"`. `junction_width_px` and `blur_px` separately are only "
              "determined for junctions wider than about twice the blur (see the csv).", ""]
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--root", default=None)
    ap.add_argument("--quick", action="store_true", help="four renderings and no real data")
    args = ap.parse_args()
    OUT.mkdir(parents=True, exist_ok=True)
    rend = pd.DataFrame(rendered_rows(args.quick))
    real = pd.DataFrame() if args.quick else pd.DataFrame(real_rows(find_root(args.root)))
    pd.concat([real, rend], ignore_index=True).to_csv(OUT / "imaging_stats.csv", index=False, float_format="%.5g")
    md = markdown(real, rend)
    (OUT / "imaging_stats.md").write_text(md)
    print(md)


if __name__ == "__main__":
    main()
