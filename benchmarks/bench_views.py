"""Cost of measuring a library tissue's views, before and after, side by side, and whether the rows changed.

A tissue of the shipped ``static`` library (``benchmarks/build_libraries.py``: a Sobol design
over p0, e and the nuisance prior) is simulated, its shear modulus measured, then rendered twice
with a random microscope, each render segmented as a raw image and measured from its exact
labels (:func:`cvtinfer.calibration.views.measure_views`).
This script takes ``--tissues`` tissues spread over that design and, in one run:

* **views**: the CPU time of ``measure_views`` per tissue (the networks simulated once, here),
  for the package at ``--baseline`` (a git commit, extracted with ``git archive``) and for the
  working tree, in ``--rounds`` alternating rounds, each side in a fresh process (the first
  tissue measured twice, numba's compilation and cache loading left out);
* **job**: the CPU time of the whole library job (:func:`cvtinfer.calibration.jobs.run_job`:
  simulation, rigidity, views) for both, the same way; ``sim`` is the working tree's for both,
  so that the difference is the measurement's;
* **rows**: every observable of every row of both, compared: the largest absolute difference
  per observable, beside the spread between two render seeds of the same tissue (the same
  microscope drawn, ``measure_seed`` + 1: the seed noise a change could hide in).

``--regen`` instead regenerates cvtinfer 0.1's paper-world static library (its card:
``cvtinfer calibrate --scene static --p0 3.7:5.8:0.1 --e 0:0.5:0.05 --seeds 2``; 484 tissues,
no nuisance, the exact network and three fixed microscopes) with ``--workers`` processes and
records the wall time, the CPU time its card adds up, and the load average; with
``--baseline`` the baseline package regenerates it too, one after the other.

``--profile`` times every stage of a library job (:data:`STAGES`: simulation, rigidity, rendering
and its parts, segmentation, network extraction, vertex fit, observables and their Voronoi parts)
per input kind, for the working tree (and the baseline with ``--baseline``).

Writes ``benchmarks/results/speed/views.json`` (``regen.json``, ``profile.json``) and ``views.md``
(all parts that have been run).

Run::

    python benchmarks/bench_views.py --baseline d2f6f58 --tissues 24 --rounds 2
    python benchmarks/bench_views.py --regen --workers 2 [--baseline d2f6f58]
    python benchmarks/bench_views.py --profile --tissues 16 [--baseline d2f6f58] [--grid]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import pickle
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # this checkout's cvtinfer and sim, not an installed copy
    sys.path.insert(0, str(ROOT))
OUT = ROOT / "benchmarks" / "results" / "speed"
#: The grid of cvtinfer 0.1's shipped static library (its card's cli_equivalent).
GRID_0_1 = ["--scene", "static", "--p0", "3.7:5.8:0.1", "--e", "0:0.5:0.05", "--seeds", "2"]
#: Shift of measure_seed for the second render of a tissue (the seed-noise reference).
OTHER_SEED = 1_000_003
#: Columns of a row that are settings or bookkeeping, not observables.
_NOT_OBSERVED = {"view", "input"}


# ---------------------------------------------------------------------------- the tissues
def library_jobs(n: int) -> list[dict]:
    """``n`` jobs spread evenly over the shipped static library's design (rigidity on, as shipped)."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from build_libraries import SPECS

    from cvtinfer.calibration.design import sobol_design
    from cvtinfer.calibration.jobs import load_scene, make_jobs
    from cvtinfer.calibration.nuisance import DEFAULT_PRIOR
    from cvtinfer.calibration.views import View

    spec = SPECS["static"]
    pts = sobol_design(spec["n"], p0=spec["p0"], e=spec["e"], prior=DEFAULT_PRIOR, seed=spec["seed"])
    pick = np.unique(np.linspace(0, len(pts) - 1, n).round().astype(int))
    return make_jobs(load_scene(spec["scene"]), [pts[i] for i in pick], views=[View("exact")], rigidity=True)


def simulate_networks(jobs: list[dict]) -> list[dict]:
    """The simulated network of every job, as plain arrays (any cvtinfer version rebuilds it)."""
    import sim

    out = []
    for j in jobs:
        t = sim.simulate(sim.Scene.from_dict(j["scene"]))
        out.append({"vertices": np.asarray(t.vertices), "cell_vertices": np.asarray(t.cell_vertices),
                    "cell_offsets": np.asarray(t.cell_offsets), "box": np.asarray(t.box)})
    return out


# ---------------------------------------------------------------------------- one side, in a child
def child(what: str, data_path: str, out_path: str) -> None:
    """Time ``what`` ("views" or "job") on every tissue of ``data_path`` with the cvtinfer on sys.path."""
    try:
        from cvtinfer.calibration.executors import limit_threads

        limit_threads()
    except ImportError:  # pragma: no cover - an old baseline
        pass
    from cvtinfer.calibration.jobs import run_job
    from cvtinfer.calibration.views import View, measure_views
    from cvtinfer.geometry.network import Network

    data = pickle.loads(Path(data_path).read_bytes())
    jobs, nets = data["jobs"], data["nets"]

    def views_of(j):
        return [View(**{**v, "extra": tuple(map(tuple, v.get("extra", ())))}) for v in j["views"]]

    res = {"cpu_s": [], "rows": [], "rows_other_seed": []}
    if what == "views":
        def one(k, seed_shift=0):
            net = Network(nets[k]["vertices"], nets[k]["cell_vertices"], nets[k]["cell_offsets"], box=nets[k]["box"])
            t0 = time.process_time()
            rows = measure_views(net, views_of(jobs[k]), jobs[k]["measure_seed"] + seed_shift)
            return time.process_time() - t0, rows

        one(0)  # compile / load numba's cache
        for k in range(len(jobs)):
            dt, rows = one(k)
            res["cpu_s"].append(dt)
            res["rows"].append(rows)
        if data.get("other_seed"):
            res["rows_other_seed"] = [one(k, OTHER_SEED)[1] for k in range(len(jobs))]
    else:
        run_job(jobs[0])
        for j in jobs:
            r = run_job(j)
            res["cpu_s"].append(r["cpu_s"])
    Path(out_path).write_bytes(pickle.dumps(res))


#: Stages timed by ``--profile``: (label, module, attribute); times are inclusive (nested ones included).
STAGES = (
    ("simulation", "sim", "simulate"),
    ("rigidity", "sim.rigidity", "library_columns"),
    ("render", "cvtinfer.front.render", "render_network"),
    ("  render: junction field", "cvtinfer.front._render_kernels", "junction_field"),
    ("  render: cell fill", "cvtinfer.front._render_kernels", "fill_polygons"),
    ("  render: nuisance signal", "cvtinfer.front.render", "_nuisance_signal"),
    ("  render: illumination + noise", "cvtinfer.front.render", "_image"),
    ("segmentation", "cvtinfer.front.segmentation", "segment"),
    ("network from labels", "cvtinfer.front.labels", "network_from_labels"),
    ("vertices fitted in the image", "cvtinfer.front.vertices", "refine_vertices"),
    ("observables", "cvtinfer.observables.summary", "measure_network"),
    ("  observables: delta_cvt + Voronoi", "cvtinfer.observables.summary", "delta_cvt"),
    ("  observables: eq_steepness", "cvtinfer.observables.summary", "eq_steepness"),
)


def profile_child(data_path: str, out_path: str) -> None:
    """CPU time of every stage of :data:`STAGES` per input kind over the jobs of ``data_path``."""
    import importlib

    try:
        from cvtinfer.calibration.executors import limit_threads

        limit_threads()
    except ImportError:  # pragma: no cover
        pass
    import cvtinfer.front.measurement as M
    from cvtinfer.calibration.jobs import run_job

    data = pickle.loads(Path(data_path).read_bytes())
    totals: dict[tuple[str, str], float] = {}
    state = {"kind": "network"}

    def timed(label, fn):
        def wrapper(*a, **k):
            t0 = time.process_time()
            try:
                return fn(*a, **k)
            finally:
                key = (label, state["kind"] if label not in ("simulation", "rigidity") and not label.startswith("  render")
                       and label != "render" else "-")
                totals[key] = totals.get(key, 0.0) + time.process_time() - t0
        return wrapper

    for label, mod, attr in STAGES:
        m = importlib.import_module(mod)
        if hasattr(m, attr):
            setattr(m, attr, timed(label, getattr(m, attr)))
    inner = M._network_from_image

    def network_from_image(img, *a, **k):
        state["kind"] = img.kind
        return inner(img, *a, **k)

    M._network_from_image = network_from_image
    import cvtinfer.calibration.views as Vw

    measure_views = Vw.measure_views

    def views(net, views, seed):
        state["kind"] = "network"
        return measure_views(net, views, seed)

    Vw.measure_views = views
    import cvtinfer.calibration.jobs as J

    J.measure_views = views
    run_job(data["jobs"][0])  # compile / load caches
    totals.clear()
    cpu = []
    for j in data["jobs"]:
        state["kind"] = "network"
        cpu.append(run_job(j)["cpu_s"])
    out = {"n": len(data["jobs"]), "job_cpu_s": float(np.mean(cpu)),
           "stages": [[lab, kind, t / len(data["jobs"])] for (lab, kind), t in totals.items()]}
    Path(out_path).write_bytes(pickle.dumps(out))


def grid_jobs(n: int) -> list[dict]:
    """``n`` jobs spread over cvtinfer 0.1's grid (:data:`GRID_0_1`: no nuisance, the default views)."""
    from cvtinfer.calibration.design import grid_design
    from cvtinfer.calibration.jobs import load_scene, make_jobs

    pts = grid_design(np.round(np.arange(3.7, 5.8 + 1e-9, 0.1), 10), np.round(np.arange(0, 0.5 + 1e-9, 0.05), 10), 2)
    pick = np.unique(np.linspace(0, len(pts) - 1, n).round().astype(int))
    return make_jobs(load_scene("static"), [pts[i] for i in pick])


def profile(ref: str | None, n_tissues: int, grid: bool = False) -> dict:
    """Where a library job's CPU time goes, stage by stage, for ours (and the baseline)."""
    jobs = grid_jobs(n_tissues) if grid else library_jobs(n_tissues)
    sides = [("ours", ROOT)]
    sha = None
    if ref:
        pkg, sha = baseline_tree(ref)
        sides.insert(0, ("baseline", pkg))
    res = {"n_tissues": len(jobs), "baseline_commit": sha, "load_before": load_average(),
           "design": "0.1 grid" if grid else "static library"}
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "data.pkl"
        data.write_bytes(pickle.dumps({"jobs": jobs}))
        for side, pkg in sides:
            out = Path(tmp) / f"{side}.pkl"
            env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(pkg), str(ROOT)]))
            code = ("import sys; sys.path.insert(0, sys.argv[1]); sys.path.insert(1, sys.argv[2]); "
                    "import bench_views as b; b.profile_child(sys.argv[3], sys.argv[4])")
            subprocess.run([sys.executable, "-c", code, str(pkg), str(ROOT / "benchmarks"), str(data), str(out)],
                           env=env, check=True)
            res[side] = pickle.loads(out.read_bytes())
            print(f"{side}: {res[side]['job_cpu_s']:.3f} s CPU per job", flush=True)
    res["load_after"] = load_average()
    return res


def baseline_tree(ref: str) -> tuple[Path, str]:
    """``cvtinfer`` at git commit ``ref``, extracted once into a folder kept between runs
    (so that numba's cache of the copy is reused); ``sim`` stays the working tree's."""
    sha = subprocess.run(["git", "rev-parse", "--short", ref], cwd=ROOT, capture_output=True, text=True,
                         check=True).stdout.strip()
    dest = Path(tempfile.gettempdir()) / f"cvtinfer_bench_views_{sha}"
    if not (dest / "cvtinfer").is_dir():
        dest.mkdir(parents=True, exist_ok=True)
        archive = subprocess.run(["git", "archive", sha, "cvtinfer"], cwd=ROOT, capture_output=True,
                                 check=True)
        subprocess.run(["tar", "-x", "-C", str(dest)], input=archive.stdout, check=True)
    return dest, sha


def run_side(package: Path, what: str, data_path: Path, other_seed: bool = False) -> dict:
    """One side in a fresh process, its package first on the path (the working tree's sim after it)."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out.pkl"
        env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(package), str(ROOT)]))
        code = ("import sys; sys.path.insert(0, sys.argv[1]); sys.path.insert(1, sys.argv[2]); "
                "import bench_views as b; b.child(sys.argv[3], sys.argv[4], sys.argv[5])")
        subprocess.run([sys.executable, "-c", code, str(package), str(ROOT / "benchmarks"), what, str(data_path),
                        str(out)], env=env, check=True)
        return pickle.loads(out.read_bytes())


# ---------------------------------------------------------------------------- comparing rows
def compare_rows(ours: list[list[dict]], base: list[list[dict]], other: list[list[dict]]) -> dict:
    """Per observable: largest |ours - baseline| over all rows, and the median |seed - seed+1| spread."""
    def keyed(rows_per_tissue):
        out = {}
        for t, rows in enumerate(rows_per_tissue):
            for r in rows:
                out[(t, r["view"], r["input"])] = r
        return out

    a, b, c = keyed(ours), keyed(base), keyed(other)
    common = sorted(set(a) & set(b))
    keys = [k for k in a[common[0]] if k not in _NOT_OBSERVED and isinstance(a[common[0]][k], (int, float))
            and not isinstance(a[common[0]][k], bool)]
    table = {}
    for k in keys:
        diff = [abs(a[r][k] - b[r][k]) for r in common if k in b[r]]
        spread = [abs(a[r][k] - c[r][k]) for r in sorted(set(a) & set(c)) if k in c[r]]
        table[k] = {"max_abs_diff": float(max(diff)) if diff else math.nan,
                    "seed_spread_median": float(np.median(spread)) if spread else math.nan}
    return {"n_rows_ours": len(a), "n_rows_baseline": len(b), "n_rows_common": len(common),
            "rows_only_in_one": sorted(map(list, set(a) ^ set(b))), "observables": table,
            "n_identical": sum(v["max_abs_diff"] == 0 for v in table.values()), "n_observables": len(table)}


def load_average() -> float:
    try:
        return float(os.getloadavg()[0])
    except OSError:  # pragma: no cover
        return math.nan


# ---------------------------------------------------------------------------- the two parts
def bench(ref: str, n_tissues: int, rounds: int) -> dict:
    base_pkg, sha = baseline_tree(ref)
    jobs = library_jobs(n_tissues)
    print(f"{len(jobs)} tissues of the static library's design; simulating them once", flush=True)
    nets = simulate_networks(jobs)
    loads = [load_average()]
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "data.pkl"
        data.write_bytes(pickle.dumps({"jobs": jobs, "nets": nets, "other_seed": False}))
        seeded = Path(tmp) / "seeded.pkl"
        seeded.write_bytes(pickle.dumps({"jobs": jobs, "nets": nets, "other_seed": True}))
        times = {("views", "ours"): [], ("views", "baseline"): [], ("job", "ours"): [], ("job", "baseline"): []}
        rows = {}
        for rnd in range(rounds):
            order = (("baseline", base_pkg), ("ours", ROOT)) if rnd % 2 == 0 else (("ours", ROOT), ("baseline", base_pkg))
            for what in ("views", "job"):
                for side, pkg in order:
                    t0 = time.perf_counter()
                    res = run_side(pkg, what, seeded if (what == "views" and side == "ours" and rnd == 0) else data)
                    times[(what, side)].append(res["cpu_s"])
                    if what == "views" and rnd == 0:
                        rows[side] = res["rows"]
                        if side == "ours":
                            rows["other"] = res["rows_other_seed"]
                    loads.append(load_average())
                    print(f"round {rnd + 1} {what:5s} {side:8s}: {np.median(res['cpu_s']):.3f} s CPU per tissue "
                          f"(median; {time.perf_counter() - t0:.0f} s wall, load {loads[-1]:.1f})", flush=True)
    summary = {}
    for what in ("views", "job"):
        o = np.asarray(times[(what, "ours")])  # (rounds, tissues)
        b = np.asarray(times[(what, "baseline")])
        summary[what] = {"ours_mean_s": float(o.mean()), "baseline_mean_s": float(b.mean()),
                         "ratio_of_means": float(o.mean() / b.mean()),
                         "ratio_median_per_tissue": float(np.median(o.mean(0) / b.mean(0))),
                         "ratio_per_round": [float(x) for x in o.mean(1) / b.mean(1)]}
    return {"baseline": sha, "baseline_ref": ref, "n_tissues": len(jobs), "rounds": rounds,
            "load_average": {"min": min(loads), "max": max(loads), "samples": loads},
            "cpu_s": summary, "rows": compare_rows(rows["ours"], rows["baseline"], rows["other"]),
            "timing": "CPU (process_time) per tissue; the baseline's cvtinfer from git archive, sim from the working tree"}


def regen(workers: int, ref: str | None, repeat: int = 1) -> dict:
    """Regenerate cvtinfer 0.1's static grid library with each package; wall time, CPU time, load.

    Sides, run one after the other: ``ours`` (the default: a grid shares its preparations),
    ``ours_straight`` (``--no-branch``: one preparation per tissue, as before), the baseline, and
    ``repeat - 1`` more runs of ``ours`` (in ``extra_runs``: the spread between runs on a shared
    machine).
    """
    sides = [("ours", ROOT, []), ("ours_straight", ROOT, ["--no-branch"])]
    sha = None
    if ref:
        pkg, sha = baseline_tree(ref)
        sides.append(("baseline", pkg, []))
    sides += [(f"ours_repeat{k}", ROOT, []) for k in range(1, repeat)]
    out = {"grid": " ".join(GRID_0_1), "workers": workers, "baseline_commit": sha}
    for side, pkg, extra in sides:
        with tempfile.TemporaryDirectory() as tmp:
            lib = Path(tmp) / "static_grid.csv"
            env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(pkg), str(ROOT)]))
            # compile / load numba's cache first, as a build that follows another would find it
            subprocess.run([sys.executable, "-m", "cvtinfer", "calibrate", *GRID_0_1[:2], "--p0", "4.0", "--e", "0.1",
                            "--seeds", "1", "--workers", "1", "--no-fit", "--no-progress", "--out", str(Path(tmp) / "warm.csv")],
                           env=env, check=True, cwd=tmp)
            l0 = load_average()
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "cvtinfer", "calibrate", *GRID_0_1, "--workers", str(workers),
                            "--no-fit", "--no-progress", "--out", str(lib), *extra], env=env, check=True, cwd=tmp)
            wall = time.perf_counter() - t0
            card = json.loads(lib.with_suffix(".json").read_text())
            run = {"wall_s": wall, "cpu_s": float(card["cpu_s"]), "n_tissues": int(card["n_tissues"]),
                   "n_rows": int(card["n_rows"]), "load_before": l0, "load_after": load_average(),
                   "options": " ".join(extra)}
            if side.startswith("ours_repeat"):
                out.setdefault("extra_runs", []).append({"what": "now, run again", **run})
            else:
                out[side] = run
            print(f"{side}: {card['n_tissues']} tissues, {card['n_rows']} rows in {wall:.0f} s wall, "
                  f"{card['cpu_s']:.0f} s CPU (load {l0:.1f} -> {run['load_after']:.1f})", flush=True)
    return out


# ---------------------------------------------------------------------------- the report
def write_markdown(views: dict | None, rg: dict | None, profs: tuple = ()) -> str:
    lines = ["# Measuring a library tissue's views: cost before and after", "",
             "`python benchmarks/bench_views.py` (side by side in one run; the machine is the shared 2-core "
             "development machine, its 1-min load average is given: quote the ratios, not the seconds).", ""]
    lines += [
        "## What was made cheaper, and what was left", "",
        "Every change keeps every result bit for bit but the E_q steepness, which moves to round-off (the rows "
        "below; `tests/test_fast_kernels.py` runs the sample images and library views both ways):", "",
        "* **junction blur** (`_render_kernels.junction_field`): a pixel is within reach of ~9 pieces of a "
        "curved junction and only the brightest value counts; the nearest piece's value starts the maximum and "
        "another piece is evaluated (two `erf`) only where a rigorous tail bound of its value exceeds it: 1 in 4 "
        "pairs; the kernel costs ~0.65x;",
        "* **cell fill** (`fill_polygons`): the even-odd rule by scanline (each row's crossings once, sorted) "
        "instead of a crossing test of every outline edge at every pixel: ~10x;",
        "* **E_q steepness** (`voronoi.perturbed_polar`, 8–32 perturbed Voronoi diagrams per measurement): "
        "orientation, circumcentres and polar moments in a compiled kernel; since commit 96b184f no Qhull per "
        "sample either: the generators' Delaunay triangulation, inside a fixed ring of ghost points, is moved "
        "with them and made Delaunay again by Lawson edge flips (in 2 or 4 steps where a triangle would turn "
        "over), certified (periodic: every circumcircle inside the tiled margin; open: only strict hull vertices "
        "next to a ghost) and rebuilt by Qhull where the certificate fails. The regions are summed over the "
        "triangles in another order, so the values move in the last bits (relative 1e-15), and the steepness "
        "costs ~0.4x what it did (0.07 → 0.03 CPU s per grid tissue, table below; that run's report is kept "
        "as `views_flips.md`);",
        "* **tail percentiles of raw images** (`front._order`, since commit 7342ac9): the order statistics from "
        "the pixels between two thresholds read off a strided sample, interpolated as numpy does, bit for bit "
        "`np.percentile` at 0.21–0.56x its time (`benchmarks/bench_percentile.py`); `junction_sigma` takes the "
        "Hessian eigenvalue of its other scales only on the pixels it scores;",
        "* **library rows** (`front.measurement.image_observables`): `measure_image`'s observables without the "
        "per-cell table, label IDs and provenance a row does not keep; nuclei drawn without full-image index grids.",
        "",
        "Since this table: the raw segmentation's cell-diameter estimate (an FFT autocorrelation of awkward "
        "sizes) pads on to a fast FFT size (commit b744c50): no lag of the autocorrelation changes, its profile "
        "may in the last bits, and so, rarely, the integer diameter; it was the same on 160 of 160 varied renders "
        "and on every sample image, at 0.46x the CPU (`benchmarks/bench_diameter_fft.py`). Left as they are, because they would change results: "
        "rendering once at the finest resolution and deriving coarser views (a shipped-library tissue's two "
        "renders draw independent microscopes, and a downsampled image is not the image rendered at that "
        "scale); float32 fields (not identical).", ""]
    if views:
        v, j = views["cpu_s"]["views"], views["cpu_s"]["job"]
        la = views["load_average"]
        lines += [
            f"## Per tissue of the shipped `static` library ({views['n_tissues']} tissues across its design)", "",
            f"Baseline: commit `{views['baseline']}` (`{views['baseline_ref']}`); {views['rounds']} alternating rounds, "
            f"each side in a fresh process; CPU time per tissue; load average {la['min']:.1f}–{la['max']:.1f} "
            "on 2 cores during the run.", "",
            "| what | baseline s | now s | ratio (means) | ratio (median per tissue) | per round |",
            "|---|---|---|---|---|---|",
            f"| views (`measure_views`: 2 renders, each segmented raw and measured from its labels) | {v['baseline_mean_s']:.3f} | "
            f"{v['ours_mean_s']:.3f} | {v['ratio_of_means']:.2f} | {v['ratio_median_per_tissue']:.2f} | "
            f"{', '.join(f'{x:.2f}' for x in v['ratio_per_round'])} |",
            f"| whole job (`run_job`: simulation, rigidity, views) | {j['baseline_mean_s']:.3f} | {j['ours_mean_s']:.3f} | "
            f"{j['ratio_of_means']:.2f} | {j['ratio_median_per_tissue']:.2f} | "
            f"{', '.join(f'{x:.2f}' for x in j['ratio_per_round'])} |", ""]
        r = views["rows"]
        obs = r["observables"]
        worst = sorted(obs.items(), key=lambda kv: -(kv[1]["max_abs_diff"] if np.isfinite(kv[1]["max_abs_diff"]) else 0))
        lines += [
            "### The rows", "",
            f"{r['n_rows_common']} rows in both ({r['n_rows_ours']} now, {r['n_rows_baseline']} baseline; "
            f"rows in one only: {r['rows_only_in_one'] or 'none'}); of {r['n_observables']} numeric columns, "
            f"**{r['n_identical']} identical in every row** (max |now − baseline| = 0).", "",
            "| column | max abs diff now vs baseline | median abs diff between two render seeds |", "|---|---|---|"]
        shown = [kv for kv in worst if kv[1]["max_abs_diff"] != 0] or []
        for name in ("mean_p", "var_p", "p6", "delta_cvt", "eq", "eq_steepness", "eq_curvature", "area_cv", "n_cells"):
            if name in obs and all(name != s[0] for s in shown):
                shown.append((name, obs[name]))
        for name, s in shown:
            lines.append(f"| {name} | {s['max_abs_diff']:.3g} | {s['seed_spread_median']:.3g} |")
        lines.append("")
    for prof in profs:
        order = [lab for lab, _, _ in STAGES]
        kinds = [k for k in ("-", "network", "raw", "labels")
                 if any(k2 == k for s in ("baseline", "ours") if s in prof for _, k2, _ in prof[s]["stages"])]
        if prof.get("design") == "0.1 grid":
            lines += [f"## Where a job of 0.1's grid library goes ({prof['n_tissues']} tissues across the grid)", "",
                      "`python benchmarks/bench_views.py --profile --grid` (CPU s per tissue, inclusive; no nuisance, "
                      "no rigidity; the exact network and three renders of the whole box at 16, 24 and 36 px, each "
                      f"segmented raw and measured from its labels; load {prof['load_before']:.1f} → "
                      f"{prof['load_after']:.1f}; baseline `{prof.get('baseline_commit')}`).", ""]
        else:
            lines += [f"## Where a library job's time goes ({prof['n_tissues']} tissues of the static design)", "",
                      "`python benchmarks/bench_views.py --profile` (CPU s per tissue, inclusive: indented lines are "
                      "part of the line above; a tissue's views are two renders, each segmented raw and measured from "
                      f"its labels; load {prof['load_before']:.1f} → {prof['load_after']:.1f}; baseline "
                      f"`{prof.get('baseline_commit')}`).", ""]
        sides = [s for s in ("baseline", "ours") if s in prof]
        head = "| stage | " + " | ".join(f"{k if k != '-' else 'per tissue'} {'(' + s + ')' if len(sides) > 1 else ''}"
                                         for k in kinds for s in sides) + " |"
        lines += [head, "|---|" + "---|" * (len(kinds) * len(sides))]
        for lab in order:
            cells = []
            for k in kinds:
                for s in sides:
                    v = sum(t for l2, k2, t in prof[s]["stages"] if l2 == lab and k2 == k)
                    cells.append(f"{v:.4f}" if v else "")
            if any(cells):
                lines.append(f"| {lab.strip() if not lab.startswith('  ') else '↳ ' + lab.strip()} | " + " | ".join(cells) + " |")
        lines.append("| whole job (run_job) | " + " | ".join(
            f"{prof[s]['job_cpu_s']:.3f}" if k == "-" else "" for k in kinds for s in sides) + " |")
        lines.append("")
    if rg:
        lines += ["## Regenerating cvtinfer 0.1's paper-world static library", "",
                  f"`cvtinfer calibrate {rg['grid']} --workers {rg['workers']} --no-fit` (484 tissues, no nuisance; the "
                  "exact network and three fixed microscopes, each render measured raw and from its labels: 7 rows a "
                  "tissue, 0.1 had 4). Issue 12's target: ≤ 90 s wall on this machine (0.1: 169 s).", "",
                  "| package | tissues | rows | wall s | CPU s (card) | CPU s per tissue | wall if alone (CPU / 2) | load before → after |",
                  "|---|---|---|---|---|---|---|---|"]
        names = {"baseline": f"baseline `{rg.get('baseline_commit')}`", "ours_straight": "now, `--no-branch`",
                 "ours": "now (the default: preparations shared)"}
        for side in ("baseline", "ours_straight", "ours"):
            if side in rg:
                s = rg[side]
                lines.append(f"| {names[side]} | {s['n_tissues']} | {s['n_rows']} | {s['wall_s']:.0f} | {s['cpu_s']:.0f} | "
                             f"{s['cpu_s'] / s['n_tissues']:.3f} | {s['cpu_s'] / 2:.0f} | {s['load_before']:.1f} → {s['load_after']:.1f} |")
        for s in rg.get("extra_runs", []):
            lines.append(f"| {s['what']} | {s['n_tissues']} | {s['n_rows']} | {s['wall_s']:.0f} | {s['cpu_s']:.0f} | "
                         f"{s['cpu_s'] / s['n_tissues']:.3f} | {s['cpu_s'] / 2:.0f} | {s['load_before']:.1f} → {s['load_after']:.1f} |")
        lines.append("")
        if "baseline" in rg and "ours" in rg:
            ratios = ", ".join(f"{names[k]} {rg[k]['cpu_s'] / rg['baseline']['cpu_s']:.2f}" for k in ("ours_straight", "ours")
                               if k in rg)
            lines += [f"CPU / baseline: {ratios}. The builds ran one after the other on the shared machine (the load "
                      "column), so their wall times say more about the load than about the code; the wall time on a "
                      "free machine is about CPU / 2.", ""]
        if "ours" in rg:
            walls = [rg["ours"]["wall_s"]] + [r["wall_s"] for r in rg.get("extra_runs", [])]
            met = max(walls) <= 90
            lines += [f"Target ≤ 90 s wall: **{'met' if met else 'not met'}** "
                      f"({' and '.join(f'{w:.0f}' for w in walls)} s wall, about "
                      f"{rg['ours']['cpu_s'] / 2:.0f} s if the cores were free). With shared preparations a tissue's "
                      "simulation is its stretch alone (5 000 of the scene's 11 000 steps) plus a share of one "
                      "preparation, and its seven measurements (three renders) are the larger part of the cost.", ""]
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--baseline", default=None, help="git commit to compare with (e.g. d2f6f58)")
    ap.add_argument("--tissues", type=int, default=24)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--regen", action="store_true", help="regenerate 0.1's grid library instead")
    ap.add_argument("--profile", action="store_true", help="time every stage of a library job instead")
    ap.add_argument("--report", action="store_true", help="only rewrite views.md from the JSON files")
    ap.add_argument("--grid", action="store_true", help="with --profile: jobs of 0.1's grid library")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=1, help="with --regen: build ours this many times")
    args = ap.parse_args(argv)
    OUT.mkdir(parents=True, exist_ok=True)
    if args.report:
        pass
    elif args.regen:
        res = regen(args.workers, args.baseline, args.repeat)
        (OUT / "regen.json").write_text(json.dumps(res, indent=1))
    elif args.profile:
        res = profile(args.baseline, args.tissues, grid=args.grid)
        (OUT / ("profile_grid.json" if args.grid else "profile.json")).write_text(json.dumps(res, indent=1))
    else:
        if not args.baseline:
            ap.error("--baseline is needed to compare (the commit before the change)")
        res = bench(args.baseline, args.tissues, args.rounds)
        (OUT / "views.json").write_text(json.dumps(res, indent=1))
    views = json.loads((OUT / "views.json").read_text()) if (OUT / "views.json").exists() else None
    rg = json.loads((OUT / "regen.json").read_text()) if (OUT / "regen.json").exists() else None
    profs = tuple(json.loads((OUT / f).read_text()) for f in ("profile.json", "profile_grid.json") if (OUT / f).exists())
    md = write_markdown(views, rg, profs)
    (OUT / "views.md").write_text(md + "\n")
    print(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
