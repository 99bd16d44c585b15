"""End-to-end accuracy: rendered raw images of simulated tissues with seeds no library used.

Each held-out tissue is simulated at a random, off-grid (p0, e), rendered as a raw junction
micrograph at a random resolution, blur and noise level (cell diameter 16-36 px, SNR 5-20),
and analysed exactly as a user's image is (``cvtinfer.analyze(image, kind="raw")``); the
library then infers e, p0, p0_eff and the phase. Reported: MAE, bias, phase accuracy and the
coverage of the 90 % intervals, overall and for the truly solid and fluid tissues separately,
for the library measured like images ("image views") and, as the control, for the same
library fitted on the exactly measured periodic networks ("exact view").

Run::

    python benchmarks/bench_inference_e2e.py --library models/static.csv --scene static --n 100
    python benchmarks/bench_inference_e2e.py --library models/cyclic.csv --scene cyclic --n 24

Writes ``benchmarks/results/library/e2e_<name>.csv`` (per image) and ``e2e_<name>_summary.csv``.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd

RESULTS = Path(__file__).resolve().parent / "results" / "library"
HOLDOUT_SEED0 = 7_000_000_000  # library seeds are 62-bit hashes; these are never derived


def _one_image(args):
    scene, i, p0, e, render, overrides = args
    import sim

    from cvtinfer.pipeline import analyze
    from cvtinfer.geometry.network import Network
    from cvtinfer.front.render import render_network

    t0 = time.process_time()
    try:
        tissue = sim.simulate(sim.scenes.get(scene, p0=p0, e=e, seed=HOLDOUT_SEED0 + i, **overrides))
    except sim.SimulationError as exc:
        return {"i": i, "error": str(exc)}
    r = render_network(Network.from_tissue(tissue), seed=HOLDOUT_SEED0 + i, **render)
    obs = analyze(r.image, kind="raw", infer=False).observables
    return {"i": i, "p0": p0, "e": e, **{f"render_{k}": v for k, v in render.items()}, **obs,
            "cpu_s": time.process_time() - t0}


def holdout_set(scene: str = "static", n: int = 120, *, p0_range=(3.7, 5.8), e_range=(0.0, 0.5), seed: int = 0,
                workers: int = 2, overrides: dict | None = None, cache: bool = True) -> pd.DataFrame:
    """Observables of ``n`` held-out rendered raw images (cached under benchmarks/results/library)."""
    import sim

    path = RESULTS / f"holdout_{scene}_{n}_{seed}_p0-{p0_range[0]:g}-{p0_range[1]:g}.csv"
    if cache and path.exists() and not overrides:
        return pd.read_csv(path)
    rng = np.random.default_rng(seed)
    jobs = []
    for i in range(n):
        p0 = float(rng.uniform(*p0_range))
        e = float(rng.uniform(*e_range))
        render = {"cell_diameter_px": float(rng.uniform(16, 36)), "snr": float(rng.uniform(5, 20)),
                  "blur_px": float(rng.uniform(0.8, 1.6)), "junction_width_px": float(rng.uniform(1.2, 2.2))}
        jobs.append((scene, i, p0, e, render, dict(overrides or {})))
    with ProcessPoolExecutor(workers) as pool:
        rows = list(pool.map(_one_image, jobs))
    ok = [r for r in rows if "error" not in r]
    df = pd.DataFrame(ok)
    df["e_eff"] = [sim.scenes.get(scene, p0=4.0, e=e).meaning().e_eff for e in df["e"]]  # from the effects
    df["p0_eff"] = df["p0"] / (1 + df["e_eff"])
    df["seed"] = df["i"]
    df.attrs["n_failed"] = len(rows) - len(ok)
    if cache and not overrides:
        RESULTS.mkdir(parents=True, exist_ok=True)
        df.to_csv(path, index=False)
    return df


def evaluate(lib, holdout: pd.DataFrame) -> pd.DataFrame:
    """Run ``lib.infer`` on every held-out image; one row of predictions per image."""
    out = []
    for _, row in holdout.iterrows():
        r = lib.infer(row.to_dict())
        d = {"p0": row["p0"], "e": row["e"], "p0_eff": row["p0_eff"], "p_solid": r["p_solid"],
             "in_distribution": r["in_distribution"]}
        for t in ("e", "p0", "p0_eff"):
            d[f"{t}_pred"], d[f"{t}_low"], d[f"{t}_high"] = r[t]["value"], r[t]["low"], r[t]["high"]
        out.append(d)
    return pd.DataFrame(out)


def summary(pred: pd.DataFrame) -> pd.DataFrame:
    """MAE, coverage, phase accuracy (solid/fluid) plus bias of e and p0_eff."""
    from cvtinfer.inference.model import P_RIGIDITY
    from cvtinfer.inference.validation import summarize_errors

    s = summarize_errors(pred)
    solid = pred["p0_eff"] < P_RIGIDITY
    for name, m in (("all", np.ones(len(pred), bool)), ("solid", solid), ("fluid", ~solid)):
        for t in ("e", "p0_eff"):
            s.loc[name, f"bias_{t}"] = float((pred[f"{t}_pred"] - pred[t])[m].mean()) if m.any() else math.nan
        s.loc[name, "in_dist"] = float(pred["in_distribution"][m].mean()) if m.any() else math.nan
    return s


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--library", default="static", help="shipped name or library CSV")
    ap.add_argument("--scene", default="static")
    ap.add_argument("--n", type=int, default=120)
    ap.add_argument("--p0-max", type=float, default=None,
                    help="largest held-out p0 (default: the top of the library's own p0 range, else 5.8)")
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args(argv)

    from cvtinfer.inference.library import Library

    lib = Library.load(a.library)
    # truths outside the library's prior cannot be covered: by default hold out only what it spans
    p0_max = a.p0_max if a.p0_max is not None else float((lib.card.get("grid", {}).get("p0") or [3.7, 5.8])[1])
    t0 = time.perf_counter()
    hold = holdout_set(a.scene, a.n, p0_range=(3.7, p0_max), workers=a.workers)
    print(f"held-out images: {len(hold)} with p0 3.7-{p0_max:g} ({time.perf_counter() - t0:.0f} s)")
    name = Path(a.library).stem if a.scene == "static" or Path(a.library).stem == a.scene else f"{Path(a.library).stem}_on_{a.scene}"
    pred = evaluate(lib, hold)
    RESULTS.mkdir(parents=True, exist_ok=True)
    pred.to_csv(RESULTS / f"e2e_{name}.csv", index=False)
    s = summary(pred)
    s.to_csv(RESULTS / f"e2e_{name}_summary.csv")
    print(f"library {name} measured like images (views {sorted(set(lib.training_table['view']))}):")
    print(s.round(3).T.to_string())
    if "view" in lib.table and (lib.table["view"] == "exact").any():
        exact = Library(lib.table[lib.table["view"] == "exact"].reset_index(drop=True),
                        {**lib.card, "inference": {k: v for k, v in lib.card.get("inference", {}).items()
                                                   if k in ("method", "k")} | {"views": ["exact"]}},
                        name=name + "_exact")
        pe = evaluate(exact, hold)
        pe.to_csv(RESULTS / f"e2e_{name}_exactview.csv", index=False)
        se = summary(pe)
        se.to_csv(RESULTS / f"e2e_{name}_exactview_summary.csv")
        print("control: the same library fitted on exactly measured networks:")
        print(se.round(3).T.to_string())
    return s


if __name__ == "__main__":
    sys.exit(main() is None)
