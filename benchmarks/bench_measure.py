"""Speed of ``cvtinfer.observables.summary.measure`` on a 256-cell periodic tissue and a 10 000-cell image network.

Targets (issue 3): 256-cell periodic ≤ 5 ms, 10 000-cell open network ≤ 0.5 s, after warm-up.
Every figure is also given as a ratio to ``scipy.spatial.Voronoi`` alone on the same centroids,
timed side by side in the same run, because absolute times on a shared machine are noisy.

Each repetition measures a *fresh* :class:`~cvtinfer.geometry.network.Network` built from the arrays
(as the library does for every simulated tissue), so cached geometry does not flatter it.

Run::

    python benchmarks/bench_measure.py            # Lloyd-relaxed Voronoi tissues (deterministic)
    python benchmarks/bench_measure.py --sim      # the 256-cell tissue from sim (static, p0 3.9, e 0.2)
    python benchmarks/bench_measure.py --quick    # fewer repetitions

Without ``--quick`` a third network is traced from a 2000 × 2000 label image by
``cvtinfer.front.labels`` (four-fold vertices, as images have). Writes
``benchmarks/results/measure/bench_measure.csv``, ``.md`` and ``.png``.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path

import numpy as np
from scipy.spatial import Voronoi

from cvtinfer.geometry.voronoi import voronoi_tessellation, voronoi_of_centroids
from cvtinfer.geometry.network import Network
from cvtinfer.observables.summary import measure

OUT = Path(__file__).resolve().parent / "results" / "measure"


def lloyd_points(n: int, steps: int, seed: int, periodic: bool) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    L = np.sqrt(n)
    pts = rng.uniform(0, L, (n, 2))
    box = np.array([L, L])
    for _ in range(steps):
        vor = voronoi_of_centroids(pts, box=box)
        pts = np.mod(vor.region_moments()[1], L)
    return pts, box if periodic else None


def periodic_tissue(use_sim: bool) -> tuple[Network, str]:
    if use_sim:
        import sim

        t = sim.simulate(sim.scenes.static(p0=3.9, e=0.2, seed=1, n_cells=256))
        return Network.from_tissue(t), "sim static p0=3.9 e=0.2 (256 cells)"
    pts, box = lloyd_points(256, 3, seed=1, periodic=True)
    return voronoi_tessellation(pts, box=box), "periodic Voronoi, 3 Lloyd steps (256 cells)"


def open_network() -> tuple[Network, str]:
    pts, _ = lloyd_points(10_000, 2, seed=2, periodic=True)  # disordered but cell-like
    return voronoi_tessellation(pts), "open Voronoi window, 2 Lloyd steps (10 000 generators)"


def label_network() -> tuple[Network, str] | None:
    """10 000 cells traced from a 2000 x 2000 label image by cvtinfer.front.labels (4-fold vertices and all)."""
    try:
        from cvtinfer.front.labels import network_from_labels
    except ImportError:  # pragma: no cover - before the labels module exists
        return None
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(3)
    size, n = 2000, 10_000
    pts, _ = lloyd_points(n, 2, seed=3, periodic=True)
    pts = pts * (size / np.sqrt(n))
    yy, xx = np.mgrid[0:size, 0:size]
    _, lab = cKDTree(pts).query(np.stack([xx.ravel(), yy.ravel()], 1).astype(float) + rng.uniform(0, 1e-6, 2))
    net = network_from_labels((lab + 1).reshape(size, size).astype(np.int32))
    return net, f"labels -> network, 2000 px image ({net.meta.get('n_4fold', '?')} four-fold vertices)"


def best_of(fn, reps: int) -> tuple[float, float, float]:
    """Median and minimum wall time, and median CPU time of this process (less hurt by a busy machine)."""
    wall, cpu = [], []
    for _ in range(reps):
        t, c = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    return float(np.median(wall)), float(np.min(wall)), float(np.median(cpu))


def bench(net: Network, label: str, reps: int) -> list[dict]:
    arrays = (np.asarray(net.vertices), np.asarray(net.cell_vertices), np.asarray(net.cell_offsets))
    box, border = net.box, np.asarray(net.border)

    def fresh():
        return Network(*arrays, box=box, border=border)

    centroids = np.asarray(net.cell_centroid())
    measure(fresh())  # warm-up (imports, caches of Qhull)
    rows = []
    t_vor = best_of(lambda: Voronoi(centroids), reps)
    t_net = best_of(fresh, reps)
    t_fast = best_of(lambda: measure(fresh(), extended=False), reps)
    t_full = best_of(lambda: measure(fresh(), extended=True), reps)
    for name, t in (
        ("scipy Voronoi(centroids) alone", t_vor),
        ("Network(...) construction", t_net),
        ("measure(extended=False)", t_fast),
        ("measure(extended=True)", t_full),
    ):
        rows.append(
            {
                "network": label,
                "cells": net.n_cells,
                "what": name,
                "median_ms": 1e3 * t[0],
                "min_ms": 1e3 * t[1],
                "cpu_ms": 1e3 * t[2],
                "ratio_to_voronoi": t[0] / t_vor[0],
                "cpu_ratio_to_voronoi": t[2] / t_vor[2],
            }
        )
    return rows


def plot(df, path: Path) -> None:
    """CPU time of each step, one panel per network (log scale)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    nets = list(dict.fromkeys(df.network))
    fig, axes = plt.subplots(len(nets), 1, figsize=(8, 1.9 * len(nets)), squeeze=False)
    for ax, name in zip(axes[:, 0], nets):
        d = df[df.network == name]
        ax.barh(d.what, d.cpu_ms, color=["0.6", "0.8", "C0", "C1"][: len(d)])
        ax.set_xscale("log")
        ax.set_title(f"{name}: {int(d.cells.iloc[0])} cells", fontsize=9)
        for y, (v, r) in enumerate(zip(d.cpu_ms, d.cpu_ratio_to_voronoi)):
            ax.text(v, y, f" {v:.1f} ms ({r:.1f}x)", va="center", fontsize=8)
        ax.tick_params(labelsize=8)
    axes[-1, 0].set_xlabel("CPU time per call (ms, median)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sim", action="store_true", help="use sim for the 256-cell periodic tissue")
    ap.add_argument("--quick", action="store_true", help="fewer repetitions")
    args = ap.parse_args()
    load = " ".join(f"{x:.1f}" for x in os.getloadavg()) if hasattr(os, "getloadavg") else "n/a"
    print(f"load average {load} on {os.cpu_count()} CPUs")
    rows = []
    net, label = periodic_tissue(args.sim)
    rows += bench(net, label, reps=10 if args.quick else 40)
    net, label = open_network()
    rows += bench(net, label, reps=2 if args.quick else 5)
    if not args.quick:
        got = label_network()
        if got is not None:
            rows += bench(*got, reps=5)

    import pandas as pd

    df = pd.DataFrame(rows)
    OUT.mkdir(parents=True, exist_ok=True)
    df.to_csv(OUT / "bench_measure.csv", index=False)
    with open(OUT / "bench_measure.md", "w") as fh:
        fh.write(f"# measure() timings\n\n{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, "
                 f"{platform.processor() or platform.machine()}, Python {platform.python_version()}; "
                 "median over repetitions, each on a freshly built Network (construction included "
                 "in the measure rows). Shared machine: trust the ratios more than the milliseconds.\n\n")
        fh.write(f"Load average at the start: {load}.\n\n")
        fh.write("| network | cells | what | median ms | min ms | CPU ms | × scipy Voronoi (wall) | × (CPU) |\n"
                 "|---|---|---|---|---|---|---|---|\n")
        for r in rows:
            fh.write(f"| {r['network']} | {r['cells']} | {r['what']} | {r['median_ms']:.2f} | {r['min_ms']:.2f} | "
                     f"{r['cpu_ms']:.2f} | {r['ratio_to_voronoi']:.2f} | {r['cpu_ratio_to_voronoi']:.2f} |\n")
    plot(df, OUT / "bench_measure.png")
    with pd.option_context("display.width", 160, "display.max_colwidth", 60):
        print(df.to_string(index=False, float_format=lambda x: f"{x:.2f}"))
    print(f"wrote {OUT / 'bench_measure.csv'} and .md")


if __name__ == "__main__":
    main()
