"""Batch throughput of ``cvtinfer analyze``: 1 and 2 local workers, and a local Dask cluster.

Renders ``--images`` raw micrographs (~250 cells, 24 px cells), then analyses them with
:func:`cvtinfer.batch.run_tasks` (inference with the shipped static library, every output
written) three ways, timing wall clock from the first task to the last result, worker start-up
included. Writes ``benchmarks/results/batch/throughput.json`` and prints a table.

    python benchmarks/bench_batch.py [--images 16]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path


def make_images(folder: Path, n: int) -> list[Path]:
    import tifffile

    from cvtinfer.front.render import render_network, voronoi_network

    paths = []
    for k in range(n):
        r = render_network(voronoi_network(256, seed=k, lloyd=8), cell_diameter_px=24, snr=10, seed=k)
        p = folder / f"img{k:03d}.tif"
        tifffile.imwrite(p, (r.image * 1000).astype("float32"))
        paths.append(p)
    return paths


def timed(tasks, opts, **kw) -> float:
    from cvtinfer.batch import run_tasks

    t0 = time.perf_counter()
    done = list(run_tasks(tasks, opts, **kw))
    assert all(s["status"] == "ok" for s in done), [s.get("error") for s in done if s["status"] != "ok"]
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--images", type=int, default=16)
    args = ap.parse_args()
    from cvtinfer.options import AnalyzeOptions

    opts = AnalyzeOptions(scene="static")
    rows = []
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        files = make_images(d, args.images)

        def tasks(name):
            return [{"path": str(f), "stem": f.stem, "out": str(d / name)} for f in files]

        timed(tasks("warm")[:1], opts)  # numba kernels compiled and cached before timing anything
        for label, kw in (("1 worker (in-process)", {"workers": 1}), ("2 workers (process pool)", {"workers": 2})):
            rows.append({"how": label, "seconds": timed(tasks(label[:1]), opts, **kw)})
        from distributed import Client, LocalCluster

        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
                Client(cluster) as client:
            rows.append({"how": "local Dask cluster (2 workers)", "seconds": timed(tasks("dask"), opts,
                                                                                  scheduler=client)})
    base = rows[0]["seconds"]
    print(f"{args.images} images (256-cell raw micrographs, inference, all outputs written)")
    print(f"{'how':<32} {'s':>7} {'images/min':>11} {'speed-up':>9}")
    for r in rows:
        r["images_per_min"] = 60 * args.images / r["seconds"]
        r["speedup"] = base / r["seconds"]
        print(f"{r['how']:<32} {r['seconds']:>7.1f} {r['images_per_min']:>11.1f} {r['speedup']:>9.2f}")
    out = Path(__file__).resolve().parent / "results" / "batch" / "throughput.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"images": args.images, "rows": rows}, indent=1) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
