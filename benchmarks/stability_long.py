"""Long-mode stability runs: 10⁵-step simulations at the corners of the (p0, e) grid.

For every corner (p0 = 3.5, 4.6; e = 0, 0.6), scene (static, cyclic), start (honeycomb,
Voronoi) and seed, one tissue of N cells is simulated for the full preparation plus 10⁵ steps
of the main phase (static: held stretch; cyclic: 2 000 periods at ζ = 100), then checked with
the stability suite's independent validity checks (``tests/stability/stabhelpers.py``:
finite, confluent, positive areas, no self-intersection, Σ A = box area, V - E + F = 0,
3-fold vertices) and measured. A second table sweeps Δt at two corners and records which
steps are refused (SimulationError) and which give a valid tissue — never a NaN one.

Writes ``benchmarks/results/stability/long_runs.csv``, ``dt_sweep.csv`` and
``long_runs.png``, and prints a summary.

Usage::

    python benchmarks/stability_long.py            # N = 256, 3 seeds (about 3-5 min on 2 cores)
    python benchmarks/stability_long.py --quick    # N = 64, 1 seed, honeycomb only (< 1 min)
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "stability"))

import sim  # noqa: E402
from cvtinfer.geometry.network import Network  # noqa: E402
from cvtinfer.observables.summary import measure  # noqa: E402
from stabhelpers import HONEYCOMB_P, check_tissue  # noqa: E402

OUT = ROOT / "benchmarks" / "results" / "stability"
CORNERS = list(itertools.product(("static", "cyclic"), (3.5, 4.6), (0.0, 0.6)))
DTS = (0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 5.0)


def run_one(scene_name, p0, e, start, seed, n_cells, main_steps):
    kw = dict(n_cells=n_cells, start=start)
    kw.update(dict(steps=main_steps) if scene_name == "static" else dict(cycles=main_steps // 50))
    scene = sim.scenes.get(scene_name, p0=p0, e=e, seed=seed, **kw)
    row = dict(scene=scene_name, p0=p0, e=e, start=start, seed=seed, n_cells=n_cells, steps=scene.total_steps)
    t0 = time.perf_counter()
    try:
        t = sim.simulate(scene)
    except sim.SimulationError as exc:
        row.update(wall_s=time.perf_counter() - t0, outcome="SimulationError", error=str(exc))
        return row
    row["wall_s"] = time.perf_counter() - t0
    try:
        areas, _ = check_tissue(t)
        obs = measure(Network.from_tissue(t), extended=False)
    except AssertionError as exc:
        row.update(outcome="INVALID", error=str(exc))
        return row
    box_area = float(np.prod(t.box))
    row.update(
        outcome="valid", error="", n_t1=t.meta["n_t1"], n_repairs=t.meta["n_crossing_repairs"],
        energy_per_cell=t.meta["energy"] / n_cells, min_area=float(areas.min()),
        area_sum_rel_err=abs(areas.sum() - box_area) / box_area,
        mean_p=obs["mean_p"], var_p=obs["var_p"], p6=obs["p6"], delta_cvt=obs["delta_cvt"],
        all_finite=all(math.isfinite(v) for v in obs.values()),
    )
    return row


def dt_sweep(n_cells):
    rows = []
    for p0, e in ((3.5, 0.6), (4.6, 0.6)):
        for dt in DTS:
            scene = sim.scenes.static(p0=p0, e=e, seed=1, n_cells=n_cells, dt=dt,
                                      prep_motility_steps=1000, prep_relax_steps=1000, steps=1500, ramp_steps=500)
            try:
                t = sim.simulate(scene)
                check_tissue(t)
                rows.append(dict(p0=p0, e=e, dt=dt, outcome="valid", message=""))
            except sim.SimulationError as exc:
                rows.append(dict(p0=p0, e=e, dt=dt, outcome="SimulationError", message=str(exc)))
            except AssertionError as exc:
                rows.append(dict(p0=p0, e=e, dt=dt, outcome="INVALID", message=str(exc)))
    return rows


def plot(df, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ok = df[df.outcome == "valid"]
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    labels = [f"{r.scene}\np0 {r.p0}\ne {r.e}" for r in ok.drop_duplicates(["scene", "p0", "e"]).itertuples()]
    for ax, col, ref in ((axes[0], "mean_p", HONEYCOMB_P), (axes[1], "delta_cvt", None)):
        for i, (key, g) in enumerate(ok.groupby(["scene", "p0", "e"], sort=False)):
            for start, m, c in (("honeycomb", "o", "C0"), ("voronoi", "s", "C1")):
                sel = g[g.start == start]
                ax.plot(np.full(len(sel), i) + (0.12 if start == "voronoi" else -0.12), sel[col], m,
                        color=c, mfc="none", label=start if i == 0 else None)
        if ref is not None:
            ax.axhline(ref, color="grey", lw=0.8, ls="--", label="honeycomb 3.722")
            ax.axhline(4.6, color="grey", lw=0.8, ls=":", label="p0 = 4.6")
        ax.set_xticks(range(len(labels)), labels, fontsize=7)
        ax.set_ylabel(col)
        ax.legend(fontsize=7)
    fig.suptitle("10⁵-step runs at the grid corners (valid tissues only)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main(argv=None):
    import pandas as pd

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="N = 64, one seed, honeycomb start only")
    ap.add_argument("--steps", type=int, default=100_000, help="main-phase steps (default 100000)")
    args = ap.parse_args(argv)
    n_cells, seeds, starts = (64, (1,), ("honeycomb",)) if args.quick else (256, (1, 2, 3), ("honeycomb", "voronoi"))
    OUT.mkdir(parents=True, exist_ok=True)
    suffix = "_quick" if args.quick else ""
    rows = []
    t0 = time.perf_counter()
    for (scene_name, p0, e), start, seed in itertools.product(CORNERS, starts, seeds):
        r = run_one(scene_name, p0, e, start, seed, n_cells, args.steps)
        rows.append(r)
        print(f"{scene_name:6s} p0={p0} e={e} {start:9s} seed={seed}: {r['outcome']:8s} "
              f"{r['wall_s']:6.2f} s  <p>={r.get('mean_p', float('nan')):.4f}  T1s={r.get('n_t1', '-')}  "
              f"repairs={r.get('n_repairs', '-')}  {r['error'][:80]}", flush=True)
    df = pd.DataFrame(rows)
    df.to_csv(OUT / f"long_runs{suffix}.csv", index=False)
    plot(df, OUT / f"long_runs{suffix}.png")
    sweep = pd.DataFrame(dt_sweep(n_cells))
    sweep.to_csv(OUT / f"dt_sweep{suffix}.csv", index=False)
    n_valid = int((df.outcome == "valid").sum())
    print(f"\n{len(df)} long runs ({df.steps.iloc[0]} steps each, N = {n_cells}) in {time.perf_counter() - t0:.0f} s: "
          f"{n_valid} valid, {int((df.outcome == 'SimulationError').sum())} refused with SimulationError, "
          f"{int((df.outcome == 'INVALID').sum())} INVALID")
    if n_valid:
        v = df[df.outcome == "valid"]
        print(f"max relative Σ-area error {v.area_sum_rel_err.max():.1e}, min cell area {v.min_area.min():.3f}, "
              f"T1s per run {int(v.n_t1.min())}..{int(v.n_t1.max())}, crossing repairs {int(v.n_repairs.max())} max")
    for (p0, e), g in sweep.groupby(["p0", "e"]):
        refused = g[g.outcome != "valid"].dt
        print(f"dt sweep p0={p0} e={e}: valid up to dt={g[g.outcome == 'valid'].dt.max()}, "
              f"refused from dt={refused.min() if len(refused) else '-'}; INVALID: {int((g.outcome == 'INVALID').sum())}")
    print(f"tables and plot in {OUT.relative_to(ROOT)}/")
    return 0 if (df.outcome != "INVALID").all() and (sweep.outcome != "INVALID").all() else 1


if __name__ == "__main__":
    sys.exit(main())
