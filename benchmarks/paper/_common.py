"""Shared plumbing for the paper figures: cached sweeps of simulated tissues, and plotting.

A *sweep* is a list of points ``(scene, p0, e, seed)`` simulated with :mod:`sim` and measured
with :func:`cvtinfer.observables.summary.measure` on the exact periodic network (as the paper does;
no rendering). Every finished tissue becomes one row of a CSV under
``benchmarks/results/paper/``; re-running a script skips the rows already there, so figures
re-plot without re-simulating (delete the CSV, or pass ``--fresh``, to recompute).

A few tissues are also kept as network files (``benchmarks/results/paper/networks/*.npz``)
for the network insets.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Iterable

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
RESULTS = ROOT / "benchmarks" / "results" / "paper"
NETWORKS = RESULTS / "networks"

#: rigidity transition and honeycomb shape index used throughout the paper
P_C = 3.81
P_HONEYCOMB = math.sqrt(8.0 * math.sqrt(3.0))

#: key columns of a sweep row
KEYS = ("scene", "p0", "e", "seed")


def parser(description: str) -> argparse.ArgumentParser:
    """Command-line options every figure script takes."""
    p = argparse.ArgumentParser(description=description)
    p.add_argument("--quick", action="store_true",
                   help="small sweep (fewer p0/e values, seeds, cycles) into *_quick.csv")
    p.add_argument("--workers", type=int, default=1, help="processes for the simulations")
    p.add_argument("--fresh", action="store_true", help="ignore cached rows and recompute")
    p.add_argument("--plot-only", action="store_true",
                   help="do not simulate; plot what the cached CSV holds")
    return p


def grid(start: float, stop: float, step: float) -> list[float]:
    """``start:stop:step`` with both ends included, rounded to 1e-9."""
    n = int(round((stop - start) / step))
    return [round(start + i * step, 9) for i in range(n + 1)]


def _key(row: dict) -> tuple:
    # ``variant`` tells apart points of one (scene, p0, e, seed) run with other settings (e.g. a ramp)
    return (row["scene"], round(float(row["p0"]), 9), round(float(row["e"]), 9), int(row["seed"]),
            str(row.get("variant") or ""))


def read_rows(path: Path) -> list[dict]:
    """Rows of a sweep CSV as dicts with floats where the text parses as a number."""
    if not path.exists():
        return []
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    out = []
    for r in rows:
        d = {}
        for k, v in r.items():
            try:
                d[k] = float(v) if k not in ("scene", "variant", "rigidity_error", "status") else v
            except (TypeError, ValueError):
                d[k] = v
        d["seed"] = int(d["seed"])
        out.append(d)
    return out


def write_rows(path: Path, rows: list[dict]) -> None:
    """Write ``rows`` atomically (temporary file, then rename); columns = union, keys first."""
    cols: list[str] = list(KEYS)
    for r in rows:
        cols += [k for k in r if k not in cols]
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + f".tmp{os.getpid()}")
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols, restval="")
        w.writeheader()
        for r in sorted(rows, key=_key):
            w.writerow(r)
    os.replace(tmp, path)


def network_path(scene: str, p0: float, e: float, seed: int, quick: bool = False, variant: str = "") -> Path:
    """Where the kept network file of one tissue lives (``networks_quick/`` for ``--quick``)."""
    folder = NETWORKS.with_name("networks_quick") if quick else NETWORKS
    return folder / f"{scene}_p0{p0:.3f}_e{e:.3f}_s{seed}{'_' + variant if variant else ''}.npz"


def tissue_path(scene: str, p0: float, e: float, seed: int, quick: bool = False, variant: str = "") -> Path:
    """Where the kept simulator tissue (``sim.Tissue`` file) of one sweep point lives."""
    folder = RESULTS / ("tissues_quick" if quick else "tissues")
    return folder / f"{scene}_p0{p0:.3f}_e{e:.3f}_s{seed}{'_' + variant if variant else ''}.npz"


def _code_version() -> str:
    """``git describe``-like id of the working tree (commit, plus ``-dirty`` if sim/ or
    cvtinfer/ have uncommitted changes), for the provenance of cached rows."""
    import subprocess

    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                              text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "sim", "cvtinfer"], cwd=ROOT,
                               capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return head + ("-dirty" if dirty else "")


def simulate_and_measure(point: dict) -> dict:
    """Simulate one sweep point and measure it; returns one CSV row.

    ``point`` holds ``scene, p0, e, seed`` plus ``overrides`` (dict of scene overrides),
    ``keep`` (bool: also save the network file for insets), ``variant`` (label of non-default
    settings, part of the row's key), ``rigidity`` (bool: add :func:`sim.rigidity.library_columns`,
    the shear modulus and the T1 rate) and ``keep_tissue`` (bool: save the ``sim.Tissue`` for
    later mechanical analysis).
    """
    import sim
    from cvtinfer.geometry.network import Network
    from cvtinfer.observables.summary import measure

    t0, c0 = time.perf_counter(), time.process_time()
    scene = sim.scenes.get(point["scene"], p0=point["p0"], e=point["e"], seed=point["seed"],
                           **point.get("overrides", {}))
    row = {k: point[k] for k in KEYS}
    if point.get("variant"):
        row["variant"] = point["variant"]
    try:
        tissue = sim.simulate(scene)
    except sim.SimulationError as exc:
        row.update(status=f"SimulationError: {exc}".replace("\n", " "),
                   sim_s=time.perf_counter() - t0)
        return row
    t1 = time.perf_counter()
    net = Network.from_tissue(tissue)
    try:
        obs = measure(net)
    except Exception as exc:  # noqa: BLE001 - recorded in the row; the sweep goes on
        row.update(status=f"measure failed: {type(exc).__name__}: {exc}".replace("\n", " "),
                   sim_s=t1 - t0)
        return row
    row.update({k: v for k, v in obs.items() if isinstance(v, (int, float, np.floating, np.integer))})
    row["status"] = "ok"
    row["steps"] = scene.total_steps
    for k in ("n_t1", "n_t1_refused", "n_crossing_repairs", "energy"):
        if k in tissue.meta:
            row[f"sim_{k}"] = tissue.meta[k]
    row["sim_version"] = tissue.meta.get("sim_version", "")
    row["code"] = point.get("code", "")
    row["sim_s"] = t1 - t0
    row["measure_s"] = time.perf_counter() - t1
    row["cpu_s"] = time.process_time() - c0
    if point.get("rigidity"):
        from sim.rigidity import library_columns

        c1 = time.process_time()
        row.update(library_columns(tissue, scene))
        row["rigidity_cpu_s"] = time.process_time() - c1
    where = (point["scene"], point["p0"], point["e"], point["seed"], point.get("quick", False),
             point.get("variant", ""))
    if point.get("keep"):
        path = network_path(*where)
        path.parent.mkdir(parents=True, exist_ok=True)
        net.save(path)
    if point.get("keep_tissue"):
        path = tissue_path(*where)
        path.parent.mkdir(parents=True, exist_ok=True)
        tissue.save(path)
    return row


def run_sweep(path: Path, points: Iterable[dict], *, workers: int = 1, fresh: bool = False,
              plot_only: bool = False) -> list[dict]:
    """Simulate the points not yet in the CSV at ``path``; return all rows of the points.

    Rows are written after every finished tissue, so an interrupted sweep resumes.
    """
    points = list(points)
    rows = [] if fresh else read_rows(path)
    done = {_key(r) for r in rows}
    # (a cached row whose network file is absent is not re-simulated: only insets and Fig. S2
    # need network files, and they skip what is missing or use their own cached tables)
    todo = [p for p in points if _key(p) not in done]
    if plot_only:
        todo = []
    if todo:
        code = _code_version()      # the code the workers import now
        todo = [dict(p, code=code) for p in todo]
        print(f"{path.name}: simulating {len(todo)} of {len(points)} tissues "
              f"({workers} worker{'s' * (workers > 1)})", flush=True)
        t0 = time.perf_counter()
        by_key = {_key(r): r for r in rows}

        def record(i, row):
            by_key[_key(row)] = row
            write_rows(path, list(by_key.values()))
            print(f"  [{i + 1}/{len(todo)}] {row['scene']} p0={row['p0']:.3f} e={row['e']:.3f} "
                  f"seed={row['seed']}{' ' + row['variant'] if row.get('variant') else ''}: {row.get('status')} "
                  f"<p>={row.get('mean_p', float('nan')):.4f} "
                  f"({row.get('sim_s', 0.0):.1f} s)", flush=True)

        if workers > 1:
            with ProcessPoolExecutor(workers) as pool:
                for i, row in enumerate(pool.map(simulate_and_measure, todo)):
                    record(i, row)
        else:
            for i, p in enumerate(todo):
                record(i, simulate_and_measure(p))
        rows = list(by_key.values())
        print(f"  done in {time.perf_counter() - t0:.1f} s wall", flush=True)
    wanted = {_key(p) for p in points}
    return [r for r in rows if _key(r) in wanted]


def ok(rows: list[dict]) -> list[dict]:
    """Rows whose simulation finished (``status == 'ok'``)."""
    return [r for r in rows if r.get("status") == "ok"]


def column(rows: list[dict], name: str) -> np.ndarray:
    """One column as a float array."""
    return np.array([float(r[name]) for r in rows])


def grouped(rows: list[dict], by: tuple[str, ...], value: str) -> dict:
    """Mean and standard error of ``value`` over seeds, keyed by the ``by`` columns."""
    groups: dict = {}
    for r in rows:
        groups.setdefault(tuple(r[k] for k in by), []).append(float(r[value]))
    out = {}
    for k, v in sorted(groups.items()):
        v = np.asarray(v)
        out[k] = (float(v.mean()), float(v.std(ddof=1) / math.sqrt(len(v))) if len(v) > 1 else 0.0, len(v))
    return out


def pyplot():
    """matplotlib.pyplot with the Agg backend and a compact style."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    plt.rcParams.update({"figure.dpi": 110, "savefig.dpi": 130, "font.size": 9,
                         "axes.grid": True, "grid.alpha": 0.3})
    return plt


def savefig(fig, name: str) -> Path:
    """Save ``fig`` as ``benchmarks/results/paper/<name>.png``."""
    RESULTS.mkdir(parents=True, exist_ok=True)
    path = RESULTS / f"{name}.png"
    fig.savefig(path, bbox_inches="tight")
    print(f"wrote {path}")
    return path


def draw_network(ax, net, *, color="k", lw=0.6, values=None, cmap="viridis", vmin=None, vmax=None):
    """Draw a network's cells (unwrapped, cells whose centroid lies in the box) on ``ax``.

    With ``values`` (C,), cells are filled with a colour map; returns the collection.
    """
    from matplotlib.collections import PolyCollection

    cent = net.cell_centroid()
    polys = []
    for c in range(net.n_cells):
        xy = net.cell_coordinates(c)
        # move the unwrapped polygon so that its centroid is the wrapped one
        polys.append(xy + (cent[c] - _poly_centroid(xy)))
    if values is not None:
        coll = PolyCollection(polys, array=np.asarray(values), cmap=cmap, edgecolors=color,
                              linewidths=lw)
        if vmin is not None or vmax is not None:
            coll.set_clim(vmin, vmax)
    else:
        coll = PolyCollection(polys, facecolors="none", edgecolors=color, linewidths=lw)
    ax.add_collection(coll)
    if net.box is not None:
        ax.set_xlim(0, net.box[0])
        ax.set_ylim(0, net.box[1])
    else:
        ax.autoscale_view()
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    ax.grid(False)
    return coll


def _poly_centroid(xy: np.ndarray) -> np.ndarray:
    x, y = xy[:, 0], xy[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cr = x * yn - xn * y
    a = cr.sum() / 2
    return np.array([((x + xn) * cr).sum(), ((y + yn) * cr).sum()]) / (6 * a)


def main_guard(main) -> None:
    """Run ``main()`` and exit with its status."""
    sys.exit(main())
