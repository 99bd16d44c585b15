"""Cost of repeated ``cvtinfer.analyze`` calls on one image with the default shipped library.

Run from the repository root: ``python benchmarks/bench_analyze_repeat.py``. Shipped libraries
are loaded and fitted once per process, so calls after the first pay only for the image.
"""

import time

import cvtinfer

PATH = "sample_data/synthetic_labels.tif"

if __name__ == "__main__":
    t = time.perf_counter()
    cvtinfer.analyze(PATH)
    first = time.perf_counter() - t
    t = time.perf_counter()
    for _ in range(3):
        cvtinfer.analyze(PATH)
    print(f"first analyze() call {first:.2f} s (imports, library fit); next 3 calls {time.perf_counter() - t:.2f} s")
