"""Whole-process cost of ``cvtinfer analyze`` with and without inference (issue 12, item 0).

    python benchmarks/bench_analyze_process.py [--rounds 5] [--image sample_data/synthetic_raw.tif]

Each round runs, as separate processes and in alternating order, ``cvtinfer analyze IMAGE --out
DIR`` and the same with ``--no-infer``, first on the machine as it is ("idle"), then with one
other CPU-bound process running ("loaded": a pure-Python busy loop per core but one). The ratio
with/without inference is taken per round (the two runs of a round see the same machine) and its
median reported; the target is <= 1.5 in both conditions. Writes
``benchmarks/results/analyze/process.csv`` and ``process.md``.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "benchmarks" / "results" / "analyze"


def _busy(stop) -> None:
    x = 0
    while not stop.is_set():
        for i in range(100_000):
            x += i * i


def one_run(image: str, infer: bool) -> float:
    """Wall seconds of one ``cvtinfer analyze`` process."""
    with tempfile.TemporaryDirectory() as out:
        cmd = [sys.executable, "-m", "cvtinfer", "analyze", image, "--out", out, "--no-plot"]
        if not infer:
            cmd.append("--no-infer")
        t = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True, cwd=ROOT)
        return time.perf_counter() - t


def rounds(image: str, n: int, condition: str) -> list[dict]:
    rows = []
    for r in range(n):
        order = (True, False) if r % 2 == 0 else (False, True)
        t = {infer: one_run(image, infer) for infer in order}
        rows.append({"condition": condition, "round": r, "with_inference_s": t[True], "no_infer_s": t[False],
                     "ratio": t[True] / t[False]})
        print(f"{condition:7s} round {r}: {t[True]:.2f} s / {t[False]:.2f} s = {rows[-1]['ratio']:.2f}", flush=True)
    return rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--image", default="sample_data/synthetic_raw.tif")
    args = ap.parse_args(argv)
    one_run(args.image, True)  # warm the numba cache and the file cache: every later run is like a user's second
    rows = rounds(args.image, args.rounds, "idle")
    stop = mp.Event()
    hogs = [mp.Process(target=_busy, args=(stop,)) for _ in range(max(1, (os.cpu_count() or 2) - 1))]
    for h in hogs:
        h.start()
    try:
        rows += rounds(args.image, args.rounds, "loaded")
    finally:
        stop.set()
        for h in hogs:
            h.join()
    OUT.mkdir(parents=True, exist_ok=True)
    import pandas as pd

    df = pd.DataFrame(rows)
    df.to_csv(OUT / "process.csv", index=False)
    lines = ["# `cvtinfer analyze` as whole processes, with and without inference", "",
             f"`python benchmarks/bench_analyze_process.py --rounds {args.rounds}` on `{args.image}`; "
             f"{os.cpu_count()} cores; loaded = {len(hogs)} busy process(es) beside it. "
             "Ratio = with inference / `--no-infer`, per round, then the median (target <= 1.5).", "",
             "| condition | median with inference (s) | median --no-infer (s) | median ratio | max ratio |",
             "|---|---|---|---|---|"]
    for cond, g in df.groupby("condition", sort=False):
        lines.append(f"| {cond} | {statistics.median(g.with_inference_s):.2f} | {statistics.median(g.no_infer_s):.2f} "
                     f"| {statistics.median(g.ratio):.2f} | {g.ratio.max():.2f} |")
    (OUT / "process.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
