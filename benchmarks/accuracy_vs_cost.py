"""What accuracy costs: CPU time to build a library vs its end-to-end error on raw images.

Factors (one at a time around a base, subsampled so that the sweep stays affordable on a shared
2-core machine):

* **seeds per grid point** and **grid spacing** -- subsets of one dense library (the shipped
  ``static`` one by default): its tissues have seeds derived from (protocol, p0, e, seed), so a
  subset *is* the library a smaller build would have produced; its cost is the dense build's CPU
  time per tissue times the tissues kept;
* **cells per tissue** (64 ... 1024) and **preparation/relaxation steps** (x1/4 ... x2) -- built
  here on a coarse grid (p0 3.7:5.7:0.2, e 0:0.5:0.1, 1 seed, one image view ``img24``); the
  build with 256 cells and x1 steps is their common base.

Every library is scored on the same held-out rendered raw images (256 cells, the paper's
protocol, random off-grid p0 and e, unseen seeds; ``bench_inference_e2e.py``).

Run::

    python benchmarks/accuracy_vs_cost.py --dense models/static.csv --n 100

Writes ``benchmarks/results/library/accuracy_vs_cost.csv`` and ``accuracy_vs_cost.png``;
built sweep libraries are cached in ``benchmarks/results/library/sweep/`` (delete to rebuild).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_inference_e2e import RESULTS, evaluate, holdout_set, summary  # noqa: E402

COARSE = {"p0": "3.7:5.7:0.2", "e": "0:0.5:0.1", "seeds": 1}
COARSE_VIEW = "img24"
STEP_KEYS = ("prep_motility_steps", "prep_relax_steps", "steps", "ramp_steps")
STEP_BASE = {"prep_motility_steps": 3000, "prep_relax_steps": 3000, "steps": 5000, "ramp_steps": 1000}


def _on_grid(values: pd.Series, start: float, step: float) -> np.ndarray:
    k = (values.to_numpy(float) - start) / step
    return np.abs(k - np.round(k)) < 1e-6


def subset(table: pd.DataFrame, *, p0_step=None, e_step=None, seeds=None, p0_max=None) -> pd.DataFrame:
    m = np.ones(len(table), bool)
    if p0_step:
        m &= _on_grid(table["p0"], 3.7, p0_step)
    if e_step:
        m &= _on_grid(table["e"], 0.0, e_step)
    if seeds:
        m &= table["seed"].to_numpy() < seeds
    if p0_max:
        m &= table["p0"].to_numpy(float) <= p0_max + 1e-9
    return table[m].reset_index(drop=True)


def score(table: pd.DataFrame, card: dict, hold: pd.DataFrame, name: str) -> dict:
    from cvtinfer.inference.library import Library

    # point errors and phase do not depend on the interval calibration: skip its cross-validation
    inf = {k: v for k, v in card.get("inference", {}).items() if k in ("method", "k")}
    inf["calibration"] = {"q": {}, "sigma_floor": {}, "distance_q99": None}
    lib = Library(table, {**card, "inference": inf}, name=name)
    s = summary(evaluate(lib, hold))
    return {f"{part}_{c}": s.loc[part, c] for part in ("all", "solid", "fluid")
            for c in ("mae_e", "mae_p0", "mae_p0_eff", "phase_acc", "bias_p0_eff")}


def build(name: str, overrides: dict, workers: int) -> tuple[pd.DataFrame, dict]:
    from cvtinfer.calibration.build import DEFAULT_VIEWS, calibrate

    out = RESULTS / "sweep" / f"{name}.csv"
    views = [v for v in DEFAULT_VIEWS if v.name in ("exact", COARSE_VIEW)]
    if not out.exists():
        calibrate("static", out, p0=COARSE["p0"], e=COARSE["e"], seeds=COARSE["seeds"], workers=workers,
                  overrides=overrides, views=views, progress=True, resume=True)
    return pd.read_csv(out), json.loads(out.with_suffix(".json").read_text())


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dense", default=str(Path(__file__).resolve().parents[1] / "models" / "static.csv"))
    ap.add_argument("--n", type=int, default=100, help="held-out images")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--cells", default="64,256,1024")
    ap.add_argument("--step-factors", default="0.25,0.5,2")
    ap.add_argument("--plot-only", action="store_true")
    a = ap.parse_args(argv)

    from cvtinfer.inference.library import Library

    csv = RESULTS / "accuracy_vs_cost.csv"
    if not a.plot_only:
        dense = Library.read(a.dense)
        card = dense.card
        grid = card["grid"]
        n_dense = card["n_tissues"] + card.get("n_failed", 0)
        cpu_per = card["cpu_s"] / n_dense
        hold = holdout_set("static", a.n, workers=a.workers)
        print(f"dense library {a.dense}: {n_dense} tissues, {cpu_per:.2f} CPU s per tissue; {len(hold)} held-out images")
        rows = []

        def add(factor, value, table, cpu_s, card_, note=""):
            r = {"factor": factor, "value": value, "n_tissues": int(table.groupby(["p0", "e", "seed"]).ngroups),
                 "cpu_s": cpu_s, "note": note, **score(table, card_, hold, f"{factor}={value}")}
            rows.append(r)
            print(f"{factor:>8s} = {value!s:>6s}: {r['n_tissues']:4d} tissues, {cpu_s:7.0f} CPU s | MAE e "
                  f"{r['all_mae_e']:.3f} (solid {r['solid_mae_e']:.3f}, fluid {r['fluid_mae_e']:.3f}), "
                  f"p0_eff fluid {r['fluid_mae_p0_eff']:.3f}, phase {r['all_phase_acc']:.3f}", flush=True)

        p0_step = round(grid["p0"][1] - grid["p0"][0], 10)
        e_step = round(grid["e"][1] - grid["e"][0], 10)
        for seeds in range(1, grid["seeds"] + 1):
            t = subset(dense.table, seeds=seeds)
            add("seeds", seeds, t, cpu_per * t.groupby(["p0", "e", "seed"]).ngroups, card)
        for ps in sorted({p0_step, 2 * p0_step, 4 * p0_step}):
            t = subset(dense.table, p0_step=ps)
            add("p0_step", ps, t, cpu_per * t.groupby(["p0", "e", "seed"]).ngroups, card)
        for es in sorted({e_step, 2 * e_step}):
            t = subset(dense.table, e_step=es)
            add("e_step", es, t, cpu_per * t.groupby(["p0", "e", "seed"]).ngroups, card)
        # coarse-grid builds (one image view): cells and steps; cells=256 x1 steps is their base
        for c in [int(x) for x in a.cells.split(",") if x]:
            t, cc = build(f"cells{c}", {"n_cells": c}, a.workers)
            add("cells", c, t, cc["cpu_s"], {**cc, "inference": card.get("inference", {})}, "coarse grid")
        for f in [float(x) for x in a.step_factors.split(",") if x]:
            ov = {k: int(round(STEP_BASE[k] * f)) for k in STEP_KEYS}
            t, cc = build(f"steps{f:g}", ov, a.workers)
            add("steps", f, t, cc["cpu_s"], {**cc, "inference": card.get("inference", {})}, "coarse grid")
        df = pd.DataFrame(rows)
        RESULTS.mkdir(parents=True, exist_ok=True)
        df.to_csv(csv, index=False)
    df = pd.read_csv(csv)
    plot(df, RESULTS / "accuracy_vs_cost.png")
    print(df.round(3).to_string())


def pareto(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    order = np.argsort(x)
    best, keep = np.inf, []
    for i in order:
        if y[i] < best:
            keep.append(i)
            best = y[i]
    return np.array(keep, int)


def plot(df: pd.DataFrame, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    metrics = [("all_mae_e", "MAE(e), all"), ("solid_mae_e", "MAE(e), solid"),
               ("fluid_mae_p0_eff", "MAE(p0_eff), fluid"), ("all_phase_acc", "phase accuracy")]
    fig, axes = plt.subplots(1, len(metrics), figsize=(4.2 * len(metrics), 3.8))
    colours = {f: f"C{i}" for i, f in enumerate(dict.fromkeys(df["factor"]))}
    for ax, (col, label) in zip(axes, metrics):
        for f, g in df.groupby("factor", sort=False):
            ax.scatter(g["cpu_s"], g[col], color=colours[f], label=f, s=25)
            for _, r in g.iterrows():
                ax.annotate(str(r["value"]), (r["cpu_s"], r[col]), fontsize=7, xytext=(3, 3), textcoords="offset points")
        y = df[col].to_numpy(float) * (-1 if col.endswith("acc") else 1)
        front = pareto(df["cpu_s"].to_numpy(float), y)
        ax.plot(df["cpu_s"].to_numpy()[front], df[col].to_numpy()[front], "k--", lw=0.8, label="Pareto front")
        ax.set_xscale("log")
        ax.set_xlabel("CPU seconds to build the library")
        ax.set_ylabel(label)
    axes[0].legend(fontsize=7)
    fig.suptitle("Library cost vs end-to-end error on held-out rendered raw images (static scene)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    main()
