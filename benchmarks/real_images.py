"""The front end on every image of ../shared/data/real, next to what the sources publish.

Writes (numbers only; no image, overlay or crop of the unlicensed data) under
``benchmarks/results/real/``:

* ``real_images.csv``: per file: kind chosen, cell diameter, cells / interior cells, ⟨p⟩,
  var(p), P(6), Δ_CVT, 4-fold vertices, seconds;
* ``epitools_vs_published.csv``: EpiTools' own per-cell stats (area, perimeter, neighbours)
  against ours on its label image, matched by label;
* ``mdck_vs_published.csv``: the published MDCK polygons (Armengol-Collado et al. 2023,
  ``derived/*_Polygon.json``, 1-based [x, y]) as a Network, against our segmentation of the
  raw stack (channel 1, z-max), cells matched by centroid;
* ``summary.md``: the tables in words.

Run: ``python benchmarks/real_images.py [--root ../shared/data/real]``
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

from cvtinfer.io.images import read_image
from cvtinfer.front.labels import network_from_labels
from cvtinfer.geometry.network import Network
from cvtinfer.front.segmentation import segment

HERE = Path(__file__).resolve().parent
OUT = HERE / "results" / "real"


def _root(arg: str | None) -> Path:
    for cand in [arg, os.environ.get("CVTINFER_REAL_DATA"), HERE.parent / ".." / "shared" / "data" / "real"]:
        if cand and Path(cand).is_dir():
            return Path(cand).resolve()
    raise SystemExit("real data folder not found; pass --root")


def _stats(net: Network) -> dict:
    try:
        from cvtinfer.observables.summary import measure

        m = measure(net, extended=False)
        return {k: m[k] for k in ("n_cells", "mean_p", "var_p", "p6", "delta_cvt")}
    except Exception as exc:  # noqa: BLE001 - report what the observables module says, keep going
        inner = ~net.border
        p = net.cell_perimeter()[inner] / np.sqrt(net.cell_area()[inner])
        return {"n_cells": int(inner.sum()), "mean_p": float(p.mean()), "var_p": float(p.var()),
                "p6": float(np.mean(net.cell_sides[inner] == 6)), "delta_cvt": float("nan"),
                "note": f"measure failed: {exc}"}


def run_all(root: Path) -> list[dict]:
    rows = []
    for f in sorted(root.rglob("*.tif")):
        rel = str(f.relative_to(root))
        t = time.perf_counter()
        img = read_image(f)
        lab, info = segment(img, return_info=True)
        net = network_from_labels(lab, path=f, vertex_exclusion=info.get("vertex_exclusion"))
        s = _stats(net)
        rows.append({"file": rel, "kind": img.kind, "cell_diameter": info.get("cell_diameter", ""),
                     "cells": net.n_cells, "interior": int((~net.border).sum()), **s,
                     "n_4fold": net.meta["n_4fold"], "seconds": round(time.perf_counter() - t, 2)})
        print(rows[-1])
    return rows


def epitools(root: Path) -> tuple[list[dict], dict]:
    import pandas as pd

    d = root / "epitools" / "sample_data" / "8bitDataset"
    pub = pd.read_csv(d / "test_image-projected-segmented-stats.csv")
    img = read_image(d / "test_image-projected-segmented.tif")
    net = network_from_labels(segment(img), min_edge=0)
    ours = pd.DataFrame({"label": net.meta["label"], "our_area": net.cell_area(),
                         "our_perimeter": net.cell_perimeter(), "our_sides": net.cell_sides,
                         "our_neighbours": np.diff(net.cell_neighbours[1]), "border": net.border})
    # the label image is relabelled 1..K in order, which keeps EpiTools' 1..94 ids
    m = pub.merge(ours, on="label")
    inner = m[~m.border]
    summ = {
        "cells": int(len(m)), "interior": int(len(inner)),
        "area_ratio_median": float(np.median(inner.our_area / inner.area)),
        "perimeter_ratio_median": float(np.median(inner.our_perimeter / inner.perimeter)),
        "neighbours_equal": float(np.mean(inner.our_neighbours == inner.neighbours)),
        "published_mean_p": float(np.mean(inner.perimeter / np.sqrt(inner.area))),
        "our_mean_p": float(np.mean(inner.our_perimeter / np.sqrt(inner.our_area))),
        "published_p6": float(np.mean(inner.neighbours == 6)),
        "our_p6": float(np.mean(inner.our_sides == 6)),
    }
    cols = ["label", "area", "our_area", "perimeter", "our_perimeter", "neighbours", "our_neighbours",
            "our_sides", "border"]
    return m[cols].to_dict("records"), summ


def mdck(root: Path) -> list[dict]:
    from scipy.spatial import cKDTree

    out = []
    for name in ("Image1", "Image53"):
        pub = json.loads((root / "armengol2023_mdck" / "derived" / f"{name}_Polygon.json").read_text())
        polys = [np.asarray(c["vertices"], float) - 1.0 for c in pub["cells"]]
        pnet = Network.from_polygons(polys, tol=1e-6)
        img = read_image(root / "armengol2023_mdck" / "data" / "tif" / f"{name}.tif", channel=1, project="max")
        lab, info = segment(img, return_info=True)
        net = network_from_labels(lab, vertex_exclusion=info["vertex_exclusion"])
        inner = ~net.border
        pc = pnet.cell_centroid()
        oc = net.cell_centroid()
        tree = cKDTree(oc)
        d, j = tree.query(pc)
        scale = np.sqrt(np.median(pnet.cell_area()))
        ok = (d < 0.3 * scale) & inner[j]
        pp = pnet.cell_perimeter() / np.sqrt(pnet.cell_area())
        op = net.cell_perimeter() / np.sqrt(net.cell_area())
        row = {
            "image": name, "published_cells": pnet.n_cells, "our_interior_cells": int(inner.sum()),
            "cell_diameter": info["cell_diameter"], "matched": int(ok.sum()),
            "sides_equal": float(np.mean(pnet.cell_sides[ok] == net.cell_sides[j[ok]])),
            "sides_within_1": float(np.mean(np.abs(pnet.cell_sides[ok] - net.cell_sides[j[ok]]) <= 1)),
            "published_mean_p": float(pp.mean()), "our_mean_p_matched": float(op[j[ok]].mean()),
            "published_mean_p_matched": float(pp[ok].mean()),
            "our_mean_p_all_interior": float(op[inner].mean()),
            "area_ratio_median": float(np.median(net.cell_area()[j[ok]] / pnet.cell_area()[ok])),
            "centroid_offset_median_px": float(np.median(d[ok])),
        }
        for n in (4, 5, 6, 7, 8):
            row[f"published_P{n}"] = float(np.mean(pnet.cell_sides == n))
            row[f"our_P{n}"] = float(np.mean(net.cell_sides[inner] == n))
        out.append(row)
        print(row)
    return out


def _write_csv(path: Path, rows: list[dict]) -> None:
    import pandas as pd

    pd.DataFrame(rows).to_csv(path, index=False, float_format="%.4f")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--root", default=None)
    args = ap.parse_args()
    root = _root(args.root)
    OUT.mkdir(parents=True, exist_ok=True)
    rows = run_all(root)
    _write_csv(OUT / "real_images.csv", rows)
    epi_rows, epi = epitools(root)
    _write_csv(OUT / "epitools_vs_published.csv", epi_rows)
    md_rows = mdck(root)
    _write_csv(OUT / "mdck_vs_published.csv", md_rows)
    lines = ["# Real images: cvtinfer front end vs published numbers", "",
             "Default settings (kind auto, cell diameter estimated). Numbers only; the images are not shipped.", "",
             "| file | kind | d (px) | cells | interior | <p> | var(p) | P(6) | Δ_CVT | 4-fold | s |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['file']} | {r['kind']} | {r['cell_diameter']} | {r['cells']} | {r['interior']} | "
                     f"{r['mean_p']:.3f} | {r['var_p']:.4f} | {r['p6']:.3f} | {r['delta_cvt']:.4f} | "
                     f"{r['n_4fold']} | {r['seconds']} |")
    lines += ["", "## EpiTools label image vs its published per-cell stats (interior cells)", ""]
    lines += [f"- {k}: {v:.4g}" if isinstance(v, float) else f"- {k}: {v}" for k, v in epi.items()]
    lines += ["", "## MDCK: published polygons vs our segmentation of the raw stack (channel 1, z-max)", ""]
    for r in md_rows:
        lines += [f"### {r['image']}", ""] + [f"- {k}: {v:.4g}" if isinstance(v, float) else f"- {k}: {v}"
                                              for k, v in r.items() if k != "image"] + [""]
    (OUT / "summary.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
