"""Are the held-out cyclic tissues just above p0_eff = 3.81 rigid? (the phase by rigidity, checked)

``benchmarks/cyclic_library_compare.py`` scores the phase against the label ``p0_eff < 3.81``,
because its held-out cyclic tissues carry no measured shear modulus. This script simulates again
(same scene, seed and parameters as :func:`bench_inference_e2e.holdout_set`) every held-out tissue
with ``p0_eff`` in ``--band`` and measures its G as a library row's is
(:func:`sim.rigidity.library_columns`), then scores the shipped cyclic library's phase against it.

Run: ``python benchmarks/cyclic_rigidity_check.py [--band 3.7:4.0]``; writes
``benchmarks/results/library/cyclic_rigidity_check.csv``.
"""

from __future__ import annotations

import argparse
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
RESULTS = HERE / "results" / "library"


def _g(args) -> float:
    i, p0, e = args
    import sim
    from bench_inference_e2e import HOLDOUT_SEED0

    scene = sim.scenes.get("cyclic", p0=p0, e=e, seed=HOLDOUT_SEED0 + int(i))
    return sim.rigidity.library_columns(sim.simulate(scene), scene)["shear_modulus"]


def main(argv=None) -> None:
    import bench_inference_e2e as e2e

    from cvtinfer.inference.library import Library
    from cvtinfer.inference.model import G_SOLID

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--band", default="3.7:4.0")
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args(argv)
    lo, hi = map(float, a.band.split(":"))
    hold = pd.concat([e2e.holdout_set("cyclic", 24, p0_range=(3.7, 5.8), workers=a.workers),
                      e2e.holdout_set("cyclic", 40, p0_range=(3.7, 4.3), seed=1, workers=a.workers)],
                     ignore_index=True)
    band = hold[(hold["p0_eff"] >= lo) & (hold["p0_eff"] < hi)].copy()
    with ProcessPoolExecutor(a.workers) as pool:
        band["shear_modulus"] = list(pool.map(_g, zip(band["i"], band["p0"], band["e"])))
    pred = e2e.evaluate(Library.load("cyclic"), band)
    band["p_solid"] = pred["p_solid"].to_numpy()
    band["rigid"] = band["shear_modulus"] >= G_SOLID
    band["said_solid"] = band["p_solid"] >= 0.5
    RESULTS.mkdir(parents=True, exist_ok=True)
    cols = ["i", "p0", "e", "p0_eff", "shear_modulus", "rigid", "p_solid", "said_solid"]
    band[cols].to_csv(RESULTS / "cyclic_rigidity_check.csv", index=False)
    print(band[cols].round(4).to_string(index=False))
    ok = band["shear_modulus"].notna()
    print(f"\n{int(ok.sum())} tissues with p0_eff in [{lo}, {hi}): phase by rigidity right for "
          f"{int((band['rigid'] == band['said_solid'])[ok].sum())}; by the label p0_eff < 3.81 for "
          f"{int(((band['p0_eff'] < 3.81) == band['said_solid'])[ok].sum())}; rigid above 3.81: "
          f"{int((band['rigid'] & (band['p0_eff'] >= 3.81)).sum())} of {int((band['p0_eff'] >= 3.81).sum())}")


if __name__ == "__main__":
    main()
