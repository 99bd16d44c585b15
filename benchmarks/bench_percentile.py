"""``cvtinfer.front._order.percentile`` against ``np.percentile`` on the arrays the front end reads.

The raw front end takes tail percentiles of whole images (normalisation [0.5, 99.8], ridge scale
99.5, junction-width mask 0.98 quantile, vertex-fit scaling [1, 99.5]). This renders library-like
raw images at 16, 24 and 36 px per cell, takes each of those percentiles of the normalised image
both ways, interleaved in one run, and prints and writes (``benchmarks/results/speed/percentile.md``)
the median time per call and the ratio; it also checks that every value is numpy's bit for bit.

Run: ``python benchmarks/bench_percentile.py [--repeat 30]``
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

OUT = Path(__file__).resolve().parent / "results" / "speed" / "percentile.md"
CALLS = (("normalise", [0.5, 99.8]), ("ridge scale", 99.5), ("junction mask", 98.0), ("vertex fit", [1.0, 99.5]))


def main(argv=None) -> int:
    from cvtinfer.front._order import percentile
    from cvtinfer.front.render import render_network, voronoi_network
    from cvtinfer.front.segmentation import _normalise

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=30)
    args = ap.parse_args(argv)
    net = voronoi_network(256, seed=1, lloyd=3)
    rows = []
    for d in (16, 24, 36):
        img = _normalise(np.asarray(render_network(net, cell_diameter_px=d, seed=2).image, dtype=np.float32))
        for what, q in CALLS:
            assert np.array_equal(percentile(img, q), np.percentile(img, q))
            t_np, t_ours = [], []
            for _ in range(args.repeat):  # interleaved, so load changes hit both alike
                t0 = time.perf_counter()
                np.percentile(img, q)
                t1 = time.perf_counter()
                percentile(img, q)
                t2 = time.perf_counter()
                t_np.append(t1 - t0)
                t_ours.append(t2 - t1)
            a, b = np.median(t_np) * 1e3, np.median(t_ours) * 1e3
            rows.append((f"{img.shape[0]}x{img.shape[1]}", what, q, a, b, b / a))
    lines = ["# Tail percentiles of a raw image: `_order.percentile` against `np.percentile`", "",
             f"`python benchmarks/bench_percentile.py --repeat {args.repeat}` (median ms per call, interleaved in one "
             "run on the shared 2-core machine; every value equal to numpy's bit for bit).", "",
             "| image | call | q | np.percentile ms | _order ms | ratio |", "|---|---|---|---|---|---|"]
    lines += [f"| {s} | {w} | {q} | {a:.2f} | {b:.2f} | {r:.2f} |" for s, w, q, a, b, r in rows]
    ratios = [r for *_, r in rows]
    lines += ["", f"Ratio {min(ratios):.2f}–{max(ratios):.2f} (median {np.median(ratios):.2f})."]
    md = "\n".join(lines) + "\n"
    OUT.write_text(md)
    print(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
