"""Speed of the image front end on a 2048 x 2048 synthetic junction image.

Times, side by side in one run (best of ``--repeat``):

* raw image -> labels (:func:`cvtinfer.front.segmentation.segment_raw`)
* labels -> network (:func:`cvtinfer.front.labels.network_from_labels`)
* raw -> labels -> network -> observables (``measure(extended=False)``)
* ``skimage.segmentation.watershed`` alone on the same elevation and seeds, and our
  bucket-queue watershed on the same input (the flooding step we replace)

* vertices fitted in the raw image (:func:`cvtinfer.front.vertices.refine_vertices`), the step
  the raw path adds once it is wired in

Targets (issue 4): raw -> network <= 3 s, labels -> network <= 0.5 s.
Writes ``benchmarks/results/segment/speed.csv`` and ``speed.md``.

With ``--baseline REF`` (a git commit) the same timings are taken, in the same run, on a copy
of the package at ``REF`` (``git archive``): ``--rounds`` alternating rounds of baseline and ours,
each in a fresh process, best time per step; the table gives both and their ratio. Steps
that ``REF`` lacks are left blank.

With ``--floor`` it also measures the *pixel floor* of the labels -> network step (not a
speed, but the same step): on exactly known near-CVT Voronoi tissues (256 cells, 30 Lloyd
steps) rasterised at cell sizes 10-40 px, Δ_CVT and ⟨p⟩ of the network built from the label
image (pixel-corner vertices vs sub-pixel line intersections) against the exact polygons of the
same cells. Writes ``floor.csv`` and ``floor.md``.

Run: ``python benchmarks/bench_segment_speed.py [--size 2048] [--repeat 3] [--floor]``
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import sys

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))  # the synthetic tissues of the tests

from synthetic_tissues import simple_render, voronoi_tissue  # noqa: E402
from cvtinfer.front._seg_kernels import watershed_levels  # noqa: E402
from cvtinfer.front.labels import network_from_labels
from cvtinfer.front.segmentation import _blur, _local_minima, _normalise, _ridge, segment_raw

OUT = Path(__file__).resolve().parent / "results" / "segment"


def best_of(fn, repeat):
    times = []
    out = None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return min(times), out


def floor(sizes=(10, 15, 20, 26, 40), seeds=(1, 2)) -> None:
    """Δ_CVT / <p> floor of labels -> network on exact Voronoi tissues (see module docstring)."""
    from scipy.spatial import cKDTree

    from synthetic_tissues import exact_voronoi_polygons
    from cvtinfer.geometry.network import Network
    from cvtinfer.observables.summary import measure

    rows = []
    for d in sizes:
        for seed in seeds:
            size = int(d * 16)
            pts, lab = voronoi_tissue(256, (size, size), seed=seed, lloyd=30)
            exact = exact_voronoi_polygons(pts, lab.shape, margin=1.0)
            for sub in (False, True):
                net = network_from_labels(lab, min_edge=0, subpixel=sub)
                ids = np.asarray(net.meta["label"])
                cells = [c for c in range(net.n_cells) if int(ids[c]) in exact]
                ours = Network.from_polygons([net.cell_coordinates(c) for c in cells], tol=1e-6)
                ex = Network.from_polygons([exact[int(ids[c])] for c in cells], tol=1e-6)
                mo, me = measure(ours, extended=False), measure(ex, extended=False)
                dv, _ = cKDTree(net.vertices).query(ex.vertices)
                rows.append({"cell_px": d, "seed": seed, "vertices": "sub-pixel" if sub else "pixel corners",
                             "cells": mo["n_cells"], "delta_cvt": mo["delta_cvt"], "delta_cvt_exact": me["delta_cvt"],
                             "mean_p": mo["mean_p"], "mean_p_exact": me["mean_p"],
                             "vertex_err_median_px": float(np.median(dv))})
    import pandas as pd

    df = pd.DataFrame(rows)
    OUT.mkdir(parents=True, exist_ok=True)
    df.to_csv(OUT / "floor.csv", index=False, float_format="%.5f")
    g = df.groupby(["cell_px", "vertices"]).mean(numeric_only=True).reset_index()
    md = ["# Pixel floor of labels -> network (exact near-CVT Voronoi tissues, mean of %d seeds)" % len(seeds), "",
          "| cell px | vertices | vertex err (px, median) | Δ_CVT | Δ_CVT exact | <p> | <p> exact |",
          "|---|---|---|---|---|---|---|"]
    for _, r in g.iterrows():
        md.append(f"| {r.cell_px:g} | {r.vertices} | {r.vertex_err_median_px:.3f} | {r.delta_cvt:.4f} | "
                  f"{r.delta_cvt_exact:.4f} | {r.mean_p:.4f} | {r.mean_p_exact:.4f} |")
    (OUT / "floor.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))


def timings(size: int, cell: float, repeat: int) -> tuple[list[tuple[str, float]], dict]:
    """Every step's best time on the synthetic image (the package imported is whichever is on the path)."""
    n = int(size**2 / cell**2)
    seeds, labels = voronoi_tissue(n, (size, size), seed=0, lloyd=2)
    img = simple_render(labels, snr=8, blur=1.2)
    # warm up the numba kernels (compilation is cached, but the first call still loads them)
    small, small_info = segment_raw(img[:256, :256], cell_diameter=cell)
    network_from_labels(small)
    network_from_labels(np.where(labels[:256, :256] == np.roll(labels[:256, :256], 1, 0), labels[:256, :256], 0))
    try:
        from cvtinfer.front.vertices import refine_vertices
    except ImportError:  # a baseline without the image vertex fit
        refine_vertices = None
    if refine_vertices is not None:
        refine_vertices(network_from_labels(small), img[:256, :256], line_sigma=small_info["ridge_sigma"])

    rows = []
    t_seg, (lab, info) = best_of(lambda: segment_raw(img, cell_diameter=cell), repeat)
    rows.append(("raw -> labels (cell_diameter given)", t_seg))
    t_seg_est, _ = best_of(lambda: segment_raw(img), 1)
    rows.append(("raw -> labels (cell_diameter estimated)", t_seg_est))
    t_net, net = best_of(lambda: network_from_labels(lab), repeat)
    rows.append(("labels -> network (segmented, touching labels)", t_net))
    t_net_exact, _ = best_of(lambda: network_from_labels(labels), repeat)
    rows.append(("labels -> network (exact labels)", t_net_exact))
    gap = labels.copy()
    b = np.zeros(labels.shape, bool)
    b[:, 1:] |= labels[:, 1:] != labels[:, :-1]
    b[1:, :] |= labels[1:, :] != labels[:-1, :]
    gap[b] = 0
    t_net_gap, _ = best_of(lambda: network_from_labels(gap), repeat)
    rows.append(("labels -> network (1-px junction lines)", t_net_gap))
    try:
        from cvtinfer.observables.summary import measure

        t_obs, _ = best_of(lambda: measure(net, extended=False), repeat)
    except Exception as exc:  # noqa: BLE001 - observables belong to another module; report, do not fail
        print(f"measure() unavailable: {exc}")
        t_obs = float("nan")
    rows.append(("observables measure(extended=False)", t_obs))
    rows.append(("raw -> labels -> network -> observables", t_seg + t_net + t_obs))
    rows.append(("raw -> labels -> network -> observables (diameter estimated)", t_seg_est + t_net + t_obs))
    if refine_vertices is not None:
        t_fit, _ = best_of(lambda: refine_vertices(net, img, line_sigma=info["ridge_sigma"]), repeat)
    else:
        t_fit = float("nan")
    rows.append(("vertices fitted in the image (refine_vertices)", t_fit))
    rows.append(("raw -> labels -> network -> image vertices -> observables", t_seg + t_net + t_fit + t_obs))

    # the flooding step alone: skimage vs ours on identical elevation and seeds
    from skimage.segmentation import watershed

    x = _normalise(img)
    x = x - _blur(x, cell)
    x = x / (np.sqrt(_blur(x * x, cell)) + 1e-3)
    ridge = _ridge(x, float(np.clip(cell / 16, 1, 3)))
    ridge /= max(float(np.percentile(ridge, 99.5)), 1e-6)
    np.clip(ridge, 0, 1, out=ridge)
    seeds_img = _local_minima(_blur(ridge, cell / 6), max(2, int(round(cell / 3))))
    elev = (ridge * 1023).astype(np.int32)
    t_sk, ref = best_of(lambda: watershed(elev, seeds_img, connectivity=1), repeat)
    t_ours, ours = best_of(lambda: watershed_levels(elev, seeds_img.copy(), 1024), repeat)
    agree = float(np.mean(ref == ours))
    rows.append(("skimage.segmentation.watershed alone", t_sk))
    rows.append(("cvtinfer bucket-queue watershed alone", t_ours))
    facts = {"n": n, "agree": agree, "sk_over_ours": t_sk / t_ours, "regions": int(lab.max()), "cells": net.n_cells,
             "interior": int((~net.border).sum())}
    return rows, facts


def subprocess_timings(package: str, size: int, cell: float, repeat: int) -> dict[str, float]:
    """This script's timings in a fresh process importing the package found at ``package``."""
    import json
    import subprocess

    env = dict(os.environ, PYTHONPATH=package)
    out = subprocess.run([sys.executable, __file__, "--json", "--size", str(size), "--cell", str(cell),
                          "--repeat", str(repeat)], env=env, capture_output=True, text=True, check=True)
    return dict(json.loads(out.stdout.strip().splitlines()[-1]))


def side_by_side(ref: str, size: int, cell: float, repeat: int, rounds: int = 3) -> tuple[dict, dict]:
    """Ours and the package at git commit ``ref``, each in its own process, alternating ``rounds`` times.

    Alternating rounds and keeping each step's best time makes the ratio robust to load that
    changes while the benchmark runs (the machine is shared).
    """
    import subprocess
    import tempfile

    root = Path(__file__).resolve().parents[1]
    ours, base = {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        archive = subprocess.run(["git", "archive", ref, "cvtinfer", "sim"], cwd=root, capture_output=True, check=True)
        subprocess.run(["tar", "-x", "-C", tmp], input=archive.stdout, check=True)
        for _ in range(rounds):
            for into, package in ((base, tmp), (ours, str(root))):
                for k, v in subprocess_timings(package, size, cell, repeat).items():
                    into[k] = min(into.get(k, float("inf")), v)
    return ours, base


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--size", type=int, default=2048)
    ap.add_argument("--cell", type=float, default=26.0, help="cell diameter (sqrt of mean area), px")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--floor", action="store_true", help="also measure the Δ_CVT pixel floor")
    ap.add_argument("--baseline", default=None, help="git commit to time side by side (e.g. main)")
    ap.add_argument("--rounds", type=int, default=3, help="alternating rounds with --baseline")
    ap.add_argument("--json", action="store_true", help=argparse.SUPPRESS)  # used for --baseline
    args = ap.parse_args()
    if args.json:
        import json

        rows, _ = timings(args.size, args.cell, args.repeat)
        print(json.dumps(rows))
        return
    if args.floor:
        floor()
    base = {}
    rows, facts = timings(args.size, args.cell, args.repeat)
    if args.baseline:
        ours, base = side_by_side(args.baseline, args.size, args.cell, args.repeat, args.rounds)
        rows = [(name, min(t, ours.get(name, t))) for name, t in rows]

    OUT.mkdir(parents=True, exist_ok=True)
    lines = ["step,seconds" + (",baseline_seconds" if base else "")]
    lines += [f"{name},{t:.4f}" + (f",{base.get(name, float('nan')):.4f}" if base else "") for name, t in rows]
    (OUT / "speed.csv").write_text("\n".join(lines) + "\n")
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    md = [f"# Front-end speed, {args.size}x{args.size} synthetic image, {facts['n']} cells of {args.cell:g} px",
          "", "Best of %d runs, one process, measured side by side in one run "
          "(1-min load average %.1f on %d cores)." % (args.repeat, load, os.cpu_count() or 0), ""]
    if base:
        import subprocess

        ref = subprocess.run(["git", "rev-parse", "--short", args.baseline], cwd=Path(__file__).resolve().parents[1],
                             capture_output=True, text=True).stdout.strip() or args.baseline
        md += [f"Baseline: commit `{ref}` (`{args.baseline}`), timed in the same run: {args.rounds} alternating rounds of "
               "baseline and ours, each in a fresh process, best time per step.", "",
               "| step | s | baseline s | ratio |", "|---|---|---|---|"]
        md += [f"| {name} | {t:.3f} | {base.get(name, float('nan')):.3f} | {t / base[name]:.2f} |" if
               np.isfinite(base.get(name, float("nan"))) else f"| {name} | {t:.3f} | | |" for name, t in rows]
    else:
        md += ["| step | s |", "|---|---|"] + [f"| {name} | {t:.3f} |" for name, t in rows]
    md += ["", f"Our watershed vs skimage on identical input: {facts['agree']:.2%} of pixels get the same label; "
           f"ours is {facts['sk_over_ours']:.1f}x faster.",
           f"Segmented {facts['regions']} regions ({facts['n']} true cells); network {facts['cells']} cells, "
           f"{facts['interior']} interior."]
    (OUT / "speed.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))


if __name__ == "__main__":
    main()
