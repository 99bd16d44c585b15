"""The front end on every image of ../shared/data/real, next to what the sources publish.

    python benchmarks/real_images.py [--root ../shared/data/real] [--no-figure]

Front-end variants, measured side by side in one run (the first is the front end as it was
before curvature-aware edge fits and image vertex fits; its output is bit-identical to it):

* ``lines`` -- ``network_from_labels(curvature=False)``: lines fitted to whole edges;
* ``curves`` -- ``network_from_labels()`` (default): parabola tangents where edges bend;
* ``image`` -- ``curves`` then :func:`cvtinfer.front.vertices.refine_vertices` on the raw image
  (raw images only);
* ``corners`` (MDCK diagnostics only) -- the watershed's pixel-corner triple points, no sub-pixel fit.

Writes (numbers only, except ``mdck_overlay.png``, drawn on the MIT-licensed 8-bit composite of
Image53 that the source repository ships under ``scripts/Example/``) under
``benchmarks/results/real/``:

* ``real_images.csv``: per file and variant: kind, cell diameter, cells / interior cells, ⟨p⟩,
  var(p), P(6), Δ_CVT, 4-fold vertices, seconds;
* ``epitools_vs_published.csv``: EpiTools' own per-cell stats (area, perimeter, neighbours)
  against ours on its label image, matched by label;
* ``mdck_vs_published.csv``: per MDCK image and variant, our segmentation of the raw stack
  (channel 1, z-max) against the published polygons (Armengol-Collado et al. 2023,
  ``derived/*_Polygon.json``, 1-based [x, y]), cells matched by centroid: per-cell Δp (mean,
  median |Δp|), side agreement, vertex distances, and the diagnostics of ``FINDINGS.md``;
* ``cross_reference.csv``: raw-image segmentations against other tools' segmentations of the
  same field (EpiTools' labels of its projection, Skeletor's final skeletons of its frames);
* ``summary.md``: the tables in words; ``mdck_overlay.png`` (with ``--figure``, the default).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

from cvtinfer.front.labels import network_from_labels
from cvtinfer.front.segmentation import segment
from cvtinfer.front.vertices import refine_vertices
from cvtinfer.geometry.network import Network
from cvtinfer.io.images import ImageInput, read_image

HERE = Path(__file__).resolve().parent
OUT = HERE / "results" / "real"
VARIANTS = ("lines", "curves", "image")
MDCK = (("Image1", 35.0), ("Image53", 43.0))


def find_root(arg: str | None) -> Path:
    """The real-data folder: ``--root``, ``$CVTINFER_REAL_DATA`` or ``shared/data/real`` next to a parent folder."""
    for cand in [arg, os.environ.get("CVTINFER_REAL_DATA")] + [p / "shared" / "data" / "real" for p in HERE.parents]:
        if cand and Path(cand).is_dir():
            return Path(cand).resolve()
    raise SystemExit("real data folder not found; pass --root")


def front_end(img, variant: str, *, cell_diameter: float | None = None):
    """Labels and network of one image with one front-end variant."""
    labels, info = segment(img, cell_diameter=cell_diameter, return_info=True)
    net = network_from_labels(labels, vertex_exclusion=info.get("vertex_exclusion"), curvature=variant != "lines")
    if variant == "image" and img.kind == "raw":
        net = refine_vertices(net, img.data, line_sigma=info["ridge_sigma"])
    return labels, info, net


def _stats(net: Network) -> dict:
    from cvtinfer.observables.summary import measure

    m = measure(net, extended=False)
    return {k: m[k] for k in ("n_cells", "mean_p", "var_p", "p6", "delta_cvt")}


def run_all(root: Path) -> list[dict]:
    rows = []
    for f in sorted(root.rglob("*.tif")):
        rel = str(f.relative_to(root))
        img = read_image(f)
        for variant in VARIANTS:
            if variant == "image" and img.kind != "raw":
                continue
            t = time.perf_counter()
            _, info, net = front_end(img, variant)
            rows.append({"file": rel, "variant": variant, "kind": img.kind,
                         "cell_diameter": info.get("cell_diameter", ""), "cells": net.n_cells,
                         "interior": int((~net.border).sum()), **_stats(net), "n_4fold": net.meta["n_4fold"],
                         "seconds": round(time.perf_counter() - t, 2)})
            print(rows[-1], flush=True)
    return rows


def epitools(root: Path) -> tuple[list[dict], dict]:
    import pandas as pd

    d = root / "epitools" / "sample_data" / "8bitDataset"
    pub = pd.read_csv(d / "test_image-projected-segmented-stats.csv")
    img = read_image(d / "test_image-projected-segmented.tif")
    summ = {}
    for variant in ("lines", "curves"):
        net = network_from_labels(segment(img), min_edge=0, curvature=variant == "curves")
        ours = pd.DataFrame({"label": net.meta["label"], "our_area": net.cell_area(),
                             "our_perimeter": net.cell_perimeter(), "our_sides": net.cell_sides,
                             "our_neighbours": np.diff(net.cell_neighbours[1]), "border": net.border})
        # the label image is relabelled 1..K in order, which keeps EpiTools' 1..94 ids
        m = pub.merge(ours, on="label")
        inner = m[~m.border]
        summ[variant] = {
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


# ------------------------------------------------------------------ comparing two segmentations
def match_cells(ref: Network, net: Network, ref_use: np.ndarray | None = None):
    """Cells of ``ref`` with a complete cell of ``net`` within 0.3 sqrt(median area) of their centroid."""
    from scipy.spatial import cKDTree

    d, j = cKDTree(net.cell_centroid()).query(ref.cell_centroid())
    ok = (d < 0.3 * np.sqrt(np.median(ref.cell_area()))) & ~net.border[j]
    if ref_use is not None:
        ok &= ref_use
    return ok, j


def shape_index(net: Network) -> np.ndarray:
    return net.cell_perimeter() / np.sqrt(net.cell_area())


def mutual_vertices(ref: Network, net: Network, rmax: float = 5.0):
    """Vertices of ``ref`` and ``net`` that are each other's nearest, closer than ``rmax`` px."""
    from scipy.spatial import cKDTree

    d, i = cKDTree(net.vertices).query(ref.vertices)
    _, back = cKDTree(ref.vertices).query(net.vertices)
    return (back[i] == np.arange(ref.n_vertices)) & (d < rmax), i, d


def fermat_pull(ref: Network, net: Network) -> float:
    """Mean first-order change of the summed length of the three edges at a 3-fold ``ref`` vertex
    when it moves to its ``net`` counterpart (px): 0 for displacements that do not favour a
    direction, > 0 when ``net`` sits farther from the length-minimising (Fermat) point."""
    mut, i, _ = mutual_vertices(ref, net)
    nb = [[] for _ in range(ref.n_vertices)]
    for a, b in ref.edge_vertices:
        nb[a].append(b)
        nb[b].append(a)
    out = []
    for v in np.flatnonzero(mut & (ref.vertex_n_cells == 3)):
        if len(nb[v]) != 3:
            continue
        e = ref.vertices[nb[v]] - ref.vertices[v]
        u = e / np.linalg.norm(e, axis=1)[:, None]
        out.append(-(u @ (net.vertices[i[v]] - ref.vertices[v])).sum())
    return float(np.mean(out)) if out else float("nan")


def stem_fraction(ref: Network, net: Network, max_angle: float = 20.0) -> float:
    """Of the ``ref`` 3-fold vertices that sit along one of ``net``'s junctions from ``net``'s vertex
    (offset within ``max_angle`` degrees of a branch, offset > 0.7 px), the fraction that sit along
    the stem (the branch opposite the widest angle). Isotropic offsets give 1/3; our own errors on
    rendered MDCK-like images read 0.45-0.50 (benchmarks/results/real/summary.md)."""
    from scipy.spatial import cKDTree

    d, i = cKDTree(ref.vertices).query(net.vertices)
    _, back = cKDTree(net.vertices).query(ref.vertices)
    mut = (back[i] == np.arange(net.n_vertices)) & (d < 6) & (net.vertex_n_cells == 3)
    nb = [[] for _ in range(net.n_vertices)]
    for a, b in net.edge_vertices:
        nb[a].append(b)
        nb[b].append(a)
    along = []
    for v in np.flatnonzero(mut):
        off = ref.vertices[i[v]] - net.vertices[v]
        r = np.hypot(*off)
        if len(nb[v]) != 3 or r < 0.7:
            continue
        e = net.vertices[nb[v]] - net.vertices[v]
        e /= np.linalg.norm(e, axis=1)[:, None]
        cos = e @ off / r
        k = int(np.argmax(cos))
        if np.degrees(np.arccos(np.clip(cos[k], -1, 1))) > max_angle:
            continue
        ang = np.arctan2(e[:, 1], e[:, 0])
        order = np.argsort(ang)
        gaps = np.diff(np.r_[ang[order], ang[order][0] + 2 * np.pi])
        stem = order[(int(np.argmax(gaps)) + 2) % 3]
        along.append(k == stem)
    return float(np.mean(along)) if along else float("nan")


def compare(ref: Network, net: Network, ref_use: np.ndarray | None = None) -> dict:
    """Per-cell agreement of ``net`` with the reference ``ref``."""
    ok, j = match_cells(ref, net, ref_use)
    dp = shape_index(net)[j[ok]] - shape_index(ref)[ok]
    mut, _, dv = mutual_vertices(ref, net)
    ds = net.cell_sides[j[ok]] - ref.cell_sides[ok]
    return {"matched": int(ok.sum()), "dp_mean": float(dp.mean()), "dp_median_abs": float(np.median(np.abs(dp))),
            "dp_within_0.015": float(np.mean(np.abs(dp) <= 0.015)), "sides_equal": float(np.mean(ds == 0)),
            "sides_within_1": float(np.mean(np.abs(ds) <= 1)), "sides_more": float(np.mean(ds > 0)),
            "sides_fewer": float(np.mean(ds < 0)), "vertex_dist_median": float(np.median(dv[mut])),
            "vertex_dist_p90": float(np.quantile(dv[mut], 0.9)), "fermat_pull_px": fermat_pull(ref, net),
            "stem_fraction": stem_fraction(ref, net),
            "area_ratio_median": float(np.median(net.cell_area()[j[ok]] / ref.cell_area()[ok]))}


def with_reference_vertices(ref: Network, net: Network) -> Network:
    """``net`` with every vertex that has a mutual counterpart in ``ref`` moved onto it (topology kept)."""
    mut, i, _ = mutual_vertices(ref, net)
    back = np.full(net.n_vertices, -1)
    back[i[mut]] = np.flatnonzero(mut)
    v = net.vertices.copy()
    moved = back >= 0
    v[moved] = ref.vertices[back[moved]]
    return Network(v, net.cell_vertices, net.cell_offsets, border=net.border)


def surrounded(ref: Network) -> np.ndarray:
    """(C,) cells of ``ref`` with a ``ref`` cell across every edge (inside the traced region)."""
    ec = ref.edge_cells
    out = np.ones(ref.n_cells, bool)
    out[ec[ec[:, 1] < 0, 0]] = False
    return out


def topology_causes(ref: Network, net: Network) -> dict:
    """Why matched cells surrounded by reference cells differ in side count: a short edge present
    in one network only (the cells' neighbours are otherwise the same), or a neighbour that the
    other network splits or merges (a segmentation difference)."""
    inside = surrounded(ref)
    ok, j = match_cells(ref, net, inside)
    m = {int(c): int(j[c]) for c in np.flatnonzero(match_cells(ref, net)[0])}
    matched_ours = set(m.values())

    def neighbours(n, c):
        ec, length = n.edge_cells, n.edge_length()
        s = (ec[:, 0] == c) | (ec[:, 1] == c)
        return {int(b if a == c else a): float(L) for (a, b), L in zip(ec[s], length[s])}

    out = {"surrounded": int(ok.sum()), "same": 0, "short_edge_only": 0, "segmentation": 0}
    short = []
    for c in np.flatnonzero(ok):
        oc = m[int(c)]
        if ref.cell_sides[c] == net.cell_sides[oc]:
            out["same"] += 1
            continue
        hn, on = neighbours(ref, int(c)), neighbours(net, oc)
        hset = {m.get(a, -1 - a) for a in hn}
        split = any(a not in matched_ours for a in set(on) - hset) or any(a not in m for a in hn)
        if split:
            out["segmentation"] += 1
        else:
            out["short_edge_only"] += 1
            short += [on[a] for a in set(on) - hset] + [hn[a] for a in hn if m[a] not in on]
    out["sides_equal_surrounded"] = out["same"] / out["surrounded"] if out["surrounded"] else float("nan")
    out["short_edge_lengths_median_px"] = float(np.median(short)) if short else float("nan")
    return out


def hand_polygons(root: Path, name: str) -> Network:
    pub = json.loads((root / "armengol2023_mdck" / "derived" / f"{name}_Polygon.json").read_text())
    return Network.from_polygons([np.asarray(c["vertices"], float) - 1.0 for c in pub["cells"]], tol=1e-6)


def mdck(root: Path) -> tuple[list[dict], dict]:
    """Every variant against the published polygons, and the diagnostics of FINDINGS.md."""
    import tifffile

    rows, nets = [], {}
    for name, diameter in MDCK:
        pnet = hand_polygons(root, name)
        path = root / "armengol2023_mdck" / "data" / "tif" / f"{name}.tif"
        img = read_image(path, channel=1, project="max")
        for variant in VARIANTS + ("corners",):
            if variant == "corners":  # diagnostic: pixel-corner triple points of the watershed, no sub-pixel fit
                net = network_from_labels(labels, subpixel=False)
            else:
                labels, info, net = front_end(img, variant)
            nets[name, variant] = net
            row = {"image": name, "variant": variant, "cell_diameter": info["cell_diameter"],
                   **compare(pnet, net), **topology_causes(pnet, net)}
            # what is left when our vertices are put where the hand placed them (topology only)
            swapped = compare(pnet, with_reference_vertices(pnet, net))
            row["dp_mean_with_hand_vertices"] = swapped["dp_mean"]
            row["sides_equal_short_edges_resolved"] = _sides_if_short_resolved(row)
            rows.append(row)
            print({k: (round(v, 4) if isinstance(v, float) else v) for k, v in row.items()}, flush=True)
        # repeatability: the three z-planes segmented one by one (same settings)
        stack = tifffile.imread(path)
        zn = []
        for z in range(stack.shape[0]):
            zi = ImageInput.from_array(stack[z, 1].astype(np.float32), kind="raw")
            zn.append(front_end(zi, "image", cell_diameter=diameter)[2])
        image_row = next(r for r in rows if r["image"] == name and r["variant"] == "image")
        for a, b in ((0, 1), (1, 2)):
            _, _, d = mutual_vertices(zn[a], zn[b])
            image_row[f"z{a}{b}_vertex_dist_median"] = float(np.median(d[d < 5]))
    return rows, nets


def _sides_if_short_resolved(row: dict) -> float:
    """Side agreement of the surrounded cells if every short-edge-only disagreement agreed."""
    n = row["surrounded"]
    return (row["same"] + row["short_edge_only"]) / n if n else float("nan")


#: rendering settings that read like the MDCK images (benchmarks/results/real/imaging_stats.md)
MDCK_LIKE = dict(cell_diameter_px=42.0, junction_width_px=2.0, blur_px=1.3, snr=6.0, background=0.15,
                 illumination=0.5, intensity_cv=0.35, junction_texture=0.25, junction_curvature=0.07,
                 junction_angle_relax=0.5, noise="poisson")


def mdck_like_rendered() -> list[dict]:
    """The same comparison on rendered tissues imaged like the MDCK stacks, against their exact polygons."""
    from cvtinfer.front.render import render_network
    from cvtinfer.geometry.network import load_network

    rows = []
    for name in ("vm_p3.90_e0.2", "vm_p4.10_e0"):
        tissue = load_network(HERE / "results" / "segmentation" / "tissues" / f"{name}.npz")
        for seed in (1, 2):
            r = render_network(tissue, seed=seed, **MDCK_LIKE)
            img = ImageInput.from_array(r.image, kind="raw")
            for variant in VARIANTS:
                _, _, net = front_end(img, variant, cell_diameter=MDCK_LIKE["cell_diameter_px"])
                rows.append({"tissue": name, "seed": seed, "variant": variant, **compare(r.network, net,
                                                                                      ~r.network.border)})
    import pandas as pd

    df = pd.DataFrame(rows).groupby(["tissue", "variant"], sort=False).mean(numeric_only=True).reset_index()
    print(df.to_string())
    return df.drop(columns="seed").to_dict("records")


def cross_reference(root: Path) -> list[dict]:
    """Raw-image segmentations against another tool's segmentation of the same field."""
    pairs = [("epitools/sample_data/8bitDataset/test_image-projected.tif",
              "epitools/sample_data/8bitDataset/test_image-projected-segmented.tif", "EpiTools labels"),
             ("skeletor_pupal_abdomen/Images/Frame_1.tif",
              "skeletor_pupal_abdomen/Final_Skeleton/Final_Skeleton_Frame_1.tif", "Skeletor final skeleton"),
             ("skeletor_pupal_abdomen/Images/Frame_4.tif",
              "skeletor_pupal_abdomen/Final_Skeleton/Final_Skeleton_Frame_4.tif", "Skeletor final skeleton")]
    rows = []
    for raw, ref, what in pairs:
        ref_img = read_image(root / ref)
        rnet = network_from_labels(segment(ref_img), curvature=False)
        img = read_image(root / raw)
        for variant in VARIANTS:
            _, info, net = front_end(img, variant)
            row = {"raw": raw, "reference": what, "variant": variant, **compare(rnet, net, ~rnet.border)}
            rows.append(row)
            print({k: (round(v, 4) if isinstance(v, float) else v) for k, v in row.items()}, flush=True)
    return rows


# ------------------------------------------------------------------ the figure
def figure(root: Path, nets: dict, out: Path) -> None:
    """Ours against the hand polygons on the MIT-licensed composite of Image53: a crop and vertex close-ups."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import tifffile

    comp = tifffile.imread(root / "armengol2023_mdck" / "scripts" / "Example" / "Image.tif")[..., 1]
    pnet = hand_polygons(root, "Image53")
    ours = nets["Image53", "image"]
    old = nets["Image53", "lines"]
    fig = plt.figure(figsize=(15, 7.6), layout="constrained")
    grid = fig.add_gridspec(2, 4, width_ratios=[2, 1, 1, 1])
    ax = fig.add_subplot(grid[:, 0])
    x0, y0, s = 150, 150, 150
    _draw(ax, comp, [(pnet, "c", "published (hand)"), (ours, "r", "cvtinfer")], (x0, y0, s))
    ax.legend(loc="lower left", fontsize=8)
    ax.set_title("Image53 (MIT-licensed composite): hand vs ours", fontsize=10)
    mut, i, d = mutual_vertices(pnet, ours)
    pick = np.flatnonzero(mut & (pnet.vertex_n_cells == 3) & (d > 1.5) & (d < 4))[:6]
    for k, v in enumerate(pick):
        a = fig.add_subplot(grid[k // 3, 1 + k % 3])
        x, y = pnet.vertices[v]
        _draw(a, comp, [(pnet, "c", None), (old, "y", None), (ours, "r", None)], (x - 12, y - 12, 24), marker=True)
        a.set_title(f"vertex {v}: hand-ours {d[v]:.1f} px", fontsize=8)
    fig.suptitle("cyan: published hand polygons; red: cvtinfer (variant image); yellow: cvtinfer before "
                 "(variant lines)", fontsize=10)
    fig.savefig(out, dpi=90)
    plt.close(fig)


def _draw(ax, img, nets, box, marker=False):
    x0, y0, s = box
    ax.imshow(img, cmap="gray", vmin=np.percentile(img, 1), vmax=np.percentile(img, 99.7), interpolation="nearest")
    for net, col, label in nets:
        first = True
        for a, b in net.edge_vertices:
            p, q = net.vertices[a], net.vertices[b]
            if min(p.min(), q.min()) < -1:
                continue
            ax.plot([p[0], q[0]], [p[1], q[1]], "-", color=col, lw=1.0, label=label if first else None)
            first = False
        if marker:
            ax.plot(net.vertices[:, 0], net.vertices[:, 1], "o", mfc="none", color=col, ms=6)
    ax.set_xlim(x0, x0 + s)
    ax.set_ylim(y0 + s, y0)
    ax.set_xticks([])
    ax.set_yticks([])


# ------------------------------------------------------------------ output
def _write_csv(path: Path, rows: list[dict]) -> None:
    import pandas as pd

    pd.DataFrame(rows).to_csv(path, index=False, float_format="%.4f")


def _md_table(rows: list[dict], cols: list[str]) -> list[str]:
    def f(v):
        return f"{v:.4g}" if isinstance(v, float) else str(v)

    return ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)] + [
        "| " + " | ".join(f(r.get(c, "")) for c in cols) + " |" for r in rows]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--root", default=None)
    ap.add_argument("--no-figure", action="store_true")
    args = ap.parse_args()
    root = find_root(args.root)
    OUT.mkdir(parents=True, exist_ok=True)
    md_rows, nets = mdck(root)
    _write_csv(OUT / "mdck_vs_published.csv", md_rows)
    if not args.no_figure:
        figure(root, nets, OUT / "mdck_overlay.png")
    rend = mdck_like_rendered()
    _write_csv(OUT / "mdck_like_rendered.csv", rend)
    xref = cross_reference(root)
    _write_csv(OUT / "cross_reference.csv", xref)
    rows = run_all(root)
    _write_csv(OUT / "real_images.csv", rows)
    epi_rows, epi = epitools(root)
    _write_csv(OUT / "epitools_vs_published.csv", epi_rows)
    lines = ["# Real images: cvtinfer front end vs published numbers", "",
             "Generated by `python benchmarks/real_images.py`. Variants: `lines` (the front end before this "
             "change: lines through whole edges), `curves` (curvature-aware edge fits, the label-only default), "
             "`image` (curves, then vertices fitted in the raw image). Numbers only; the images are not shipped.",
             "", "## MDCK: our segmentation of the raw stack vs the published hand polygons", ""]
    lines += _md_table(md_rows, ["image", "variant", "matched", "dp_mean", "dp_median_abs", "dp_within_0.015",
                                 "sides_equal", "sides_within_1", "vertex_dist_median", "fermat_pull_px",
                                 "stem_fraction",
                                 "dp_mean_with_hand_vertices", "surrounded", "sides_equal_surrounded",
                                 "short_edge_only", "segmentation", "sides_equal_short_edges_resolved",
                                 "short_edge_lengths_median_px"])
    lines += ["", "z-plane repeatability (variant `image`, median vertex distance between planes, px): " + ", ".join(
        f"{r['image']}: z0-z1 {r.get('z01_vertex_dist_median', float('nan')):.2f}, z1-z2 "
        f"{r.get('z12_vertex_dist_median', float('nan')):.2f}" for r in md_rows if r["variant"] == "image"), "",
        "## The same comparison on rendered tissues imaged like the MDCK stacks (truth: the exact polygons)",
        "", "Settings: " + ", ".join(f"{k}={v}" for k, v in MDCK_LIKE.items()) + "; two seeds each.", ""]
    lines += _md_table(rend, ["tissue", "variant", "matched", "dp_mean", "dp_median_abs", "dp_within_0.015",
                              "sides_equal", "vertex_dist_median", "fermat_pull_px", "stem_fraction"])
    lines += ["", "## Raw images against other tools' segmentations of the same field", ""]
    lines += _md_table(xref, ["raw", "reference", "variant", "matched", "dp_mean", "dp_median_abs", "sides_equal",
                              "vertex_dist_median", "fermat_pull_px"])
    lines += ["", "## Every file", ""]
    lines += _md_table(rows, ["file", "variant", "kind", "cell_diameter", "cells", "interior", "mean_p", "var_p", "p6",
                              "delta_cvt", "n_4fold", "seconds"])
    lines += ["", "## EpiTools label image vs its published per-cell stats (interior cells)", ""]
    for variant, s in epi.items():
        lines += [f"- {variant}: " + ", ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}"
                                               for k, v in s.items())]
    (OUT / "summary.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
