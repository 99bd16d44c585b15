"""Build a library with shared preparations (sim.prepare) and plateau stops (calibration.plateau).

    # the cyclic library from the real cyclic scene (prepare, zeta = 100 sinusoid, measured at s = 1):
    python benchmarks/build_branched_library.py cyclic --out benchmarks/results/library/cyclic_scene.csv
    # item 3 of issue 12, before/after on the static library (same grid, same views):
    python benchmarks/build_branched_library.py static --no-branch --no-plateau --out /tmp/static_straight.csv
    python benchmarks/build_branched_library.py static --no-plateau --out /tmp/static_branched.csv

A prototype of how calibration jobs can share what protocols share (issue 12, items 1-3), built
from the calibration code itself (scene loading and retargeting, labels, views, seeds, journal,
executors, cards) but with one *job per preparation*: all tissues of one ``(p0, replicate)`` at
the grid's every ``e``.

* ``--branch`` (default): the job runs the preparation once (:func:`sim.prepare`: every phase but
  the last) and continues each ``e`` from that checkpoint (:func:`sim.simulate` ``start=``), which
  gives byte for byte the tissue of a straight run with the same seed. The simulator seed is
  therefore the *preparation's*, independent of e: ``derive_seed(protocol + "/preparation", p0, 0,
  replicate)``; the measurement seed stays per tissue (``derive_seed(protocol + "/measure", p0, e,
  replicate)``, as in ``calibrate``). With ``--no-branch`` every tissue is simulated from scratch
  with calibrate's seed ``derive_seed(protocol, p0, e, replicate)``: the tissues of
  ``cvtinfer calibrate``.
* ``--plateau`` (default for scenes whose final phase is cyclic): the final phase stops when the
  observables have plateaued (:class:`cvtinfer.calibration.plateau.Plateau`, checked every
  ``--every`` steps, not before ``--min-steps``; the cap is the scene's length); the steps used are
  the row's ``steps`` column (``steps_planned`` the scene's).

Resumable (``--resume``: the journal ``<out>.partial.jsonl`` keeps finished jobs). Writes the CSV
and its card, then fits the model, cross-validates it (grouped by seed) and stores the trees.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import asdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def make_group_jobs(template, p0s, es, seeds, views, *, branch: bool, plateau: dict | None, every: int) -> list[dict]:
    """One job per (p0, replicate): the scenes of every e, their seeds and the measurement."""
    from cvtinfer.calibration.grid import derive_seed
    from cvtinfer.calibration.jobs import protocol_hash, scene_at

    proto = protocol_hash(template)
    jobs = []
    for p0 in p0s:
        for rep in range(int(seeds)):
            prep_seed = derive_seed(proto + "/preparation", p0, 0.0, rep)
            scenes, mseeds = [], []
            for e in es:
                seed = prep_seed if branch else derive_seed(proto, p0, e, rep)
                scenes.append(scene_at(template, p0, e, seed).to_dict())
                mseeds.append(derive_seed(proto + "/measure", p0, e, rep))
            jobs.append({"key": [round(float(p0), 10), rep], "p0": float(p0), "replicate": rep,
                         "es": [float(e) for e in es], "scenes": scenes, "measure_seeds": mseeds, "protocol": proto,
                         "views": [asdict(v) for v in views], "branch": branch, "plateau": plateau, "every": every})
    return jobs


def run_group(job: dict) -> dict:
    """Simulate and measure the tissues of one preparation (runs in a worker process)."""
    import sim

    from cvtinfer import __version__
    from cvtinfer.calibration.jobs import labels
    from cvtinfer.calibration.plateau import Plateau
    from cvtinfer.calibration.views import View, measure_views
    from cvtinfer.errors import CvtinferError
    from cvtinfer.geometry.network import Network

    t0 = time.process_time()
    scenes = [sim.Scene.from_dict(d) for d in job["scenes"]]
    views = [View(**{**v, "extra": tuple(map(tuple, v.get("extra", ())))}) for v in job["views"]]
    out = {"key": job["key"], "rows": [], "tissues": [], "prep_cpu_s": 0.0}
    prep = None
    if job["branch"]:
        try:
            prep = sim.prepare(scenes[0])
        except sim.SimulationError as exc:
            out["error"] = f"preparation: {exc}"
            return out
        out["prep_cpu_s"] = time.process_time() - t0
    for scene, e, mseed in zip(scenes, job["es"], job["measure_seeds"]):
        t1 = time.process_time()
        key = [job["p0"], e, job["replicate"]]
        crit = Plateau(**job["plateau"]) if job["plateau"] else None
        try:
            tissue = sim.simulate(scene, start=prep, stop=crit, every=job["every"] if crit else None)
            rows = measure_views(Network.from_tissue(tissue), views, mseed)
        except (sim.SimulationError, CvtinferError) as exc:
            out["tissues"].append({"key": key, "n_rows": 0, "error": f"{type(exc).__name__}: {exc}",
                                   "cpu_s": time.process_time() - t1})
            continue
        base = {"p0": job["p0"], "e": e, "seed": job["replicate"], **labels(scene), "start": scene.start,
                "sim_seed": scene.seed, "n_cells_sim": scene.n_cells, "steps": int(tissue.meta["steps"]),
                "steps_planned": int(tissue.meta["steps_planned"]), "branched": bool(job["branch"])}
        tail = {"version": __version__, "sim_version": sim.__version__, "scene_hash": scene.hash(),
                "protocol_hash": job["protocol"]}
        out["rows"].extend({**base, **r, **tail} for r in rows)
        out["tissues"].append({"key": key, "n_rows": len(rows), "cpu_s": time.process_time() - t1})
    out["cpu_s"] = time.process_time() - t0
    return out


def build(scene: str, out: Path, *, p0: str, e: str, seeds: int, branch: bool, plateau: dict | None, every: int,
          workers: int, resume: bool, method: str = "gbr", k: int = 10) -> dict:
    import pandas as pd

    from cvtinfer.calibration.executors import run_jobs
    from cvtinfer.calibration.grid import parse_grid
    from cvtinfer.calibration.jobs import load_scene, protocol_hash
    from cvtinfer.calibration.journal import Journal, journal_path
    from cvtinfer.calibration.views import DEFAULT_VIEWS
    from cvtinfer.inference.card import card_path, file_sha256, write_card
    from cvtinfer.inference.library import Library
    from cvtinfer.io.atomic import atomic_path

    template = load_scene(scene)
    p0s, es = parse_grid(p0, name="--p0"), parse_grid(e, name="--e")
    jobs = make_group_jobs(template, p0s, es, seeds, DEFAULT_VIEWS, branch=branch, plateau=plateau, every=every)
    header = {"format": 1, "kind": "branched", "scene": template.name, "protocol_hash": protocol_hash(template),
              "p0": p0s.tolist(), "e": es.tolist(), "seeds": int(seeds), "branch": branch, "plateau": plateau,
              "every": every}
    journal = Journal(journal_path(out), header)
    done: dict = {}
    if resume and journal.exists():
        done = journal.resume({tuple(j["key"]): [v.name for v in DEFAULT_VIEWS] for j in jobs})
    else:
        journal.start()
    todo = [j for j in jobs if tuple(j["key"]) not in done]
    t0 = time.perf_counter()
    for n, res in enumerate(run_jobs(todo, workers, None, run_group)):
        journal.append(res)
        done[tuple(res["key"])] = res
        print(f"\r{len(done)}/{len(jobs)} preparations ({time.perf_counter() - t0:.0f} s)", end="", flush=True)
    wall = time.perf_counter() - t0
    print()
    rows, failed, cpu, prep_cpu = [], [], 0.0, 0.0
    for j in jobs:
        res = done[tuple(j["key"])]
        cpu += res.get("cpu_s", 0.0)
        prep_cpu += res.get("prep_cpu_s", 0.0)
        if res.get("error"):
            failed.append(j["key"])
        rows.extend(res["rows"])
        failed.extend(t["key"] for t in res["tissues"] if t.get("error"))
    table = pd.DataFrame(rows)
    with atomic_path(out) as tmp:
        table.to_csv(tmp, index=False)
    meaning = template.meaning()
    tissue_steps = table.drop_duplicates(["p0", "e", "seed"])["steps"]
    card = {
        "name": out.stem, "scene": template.name, "protocol_hash": header["protocol_hash"],
        "area_pins_e": meaning.area_pins_e, "measured_phase": meaning.measured_phase,
        "grid_drivers": list(meaning.drivers), "scene_template": template.to_dict(),
        "grid": {"p0": p0s.tolist(), "e": es.tolist(), "seeds": int(seeds)}, "views": [asdict(v) for v in DEFAULT_VIEWS],
        "overrides": {}, "n_tissues": int(len(tissue_steps)), "n_rows": len(table), "n_failed": len(failed),
        "failed": failed[:50], "cpu_s": float(cpu), "wall_s_last_run": wall, "csv_sha256": file_sha256(out),
        "version": str(table["version"].iloc[0]),
        "build": {"script": "benchmarks/build_branched_library.py", "branch": branch, "plateau": plateau,
                  "every": every, "prep_cpu_s": float(prep_cpu), "steps_mean": float(tissue_steps.mean()),
                  "steps_median": float(tissue_steps.median()), "steps_planned": int(table["steps_planned"].iloc[0]),
                  "stopped_early_fraction": float((tissue_steps < table["steps_planned"].iloc[0]).mean())},
    }
    write_card(card_path(out), card)
    journal.path.unlink(missing_ok=True)
    lib = Library.read(out)
    t1 = time.perf_counter()
    lib.finalize_card(method=method, k=k)
    lib.card["fit_cv_s"] = time.perf_counter() - t1
    lib.save(out)
    return lib.card


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scene", help="built-in scene name or scene TOML")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--p0", default="3.7:5.8:0.1")
    ap.add_argument("--e", default="0:0.5:0.05")
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--branch", action=argparse.BooleanOptionalAction, default=True)
    ap.add_argument("--plateau", action=argparse.BooleanOptionalAction, default=None,
                    help="stop the final phase on a plateau (default: when it is cyclic)")
    ap.add_argument("--every", type=int, default=2500, help="steps between plateau checks (50 cycles)")
    ap.add_argument("--min-steps", type=int, default=25000, help="final-phase steps before any stop (500 cycles)")
    ap.add_argument("--workers", type=int, default=max(1, min(2, os.cpu_count() or 1)))
    ap.add_argument("--resume", action="store_true")
    a = ap.parse_args(argv)
    from cvtinfer.calibration.jobs import load_scene

    template = load_scene(a.scene)
    cyclic = any(getattr(eff, "period_steps", None) for eff in template.phases[-1].effects)
    use_plateau = cyclic if a.plateau is None else a.plateau
    plateau = {"min_steps": a.min_steps} if use_plateau else None
    card = build(a.scene, a.out, p0=a.p0, e=a.e, seeds=a.seeds, branch=a.branch, plateau=plateau, every=a.every,
                 workers=a.workers, resume=a.resume)
    cv = card["inference"]["cv"]
    b = card["build"]
    print(json.dumps({"out": str(a.out), "n_tissues": card["n_tissues"], "n_failed": card["n_failed"],
                      "cpu_min": round(card["cpu_s"] / 60, 2), "wall_s": round(card["wall_s_last_run"], 1),
                      "prep_cpu_s": round(b["prep_cpu_s"], 1), "steps_mean": round(b["steps_mean"]),
                      "stopped_early": round(b["stopped_early_fraction"], 3),
                      "cv": {part: {m: round(v, 4) for m, v in cv[part].items() if m in
                                    ("mae_e", "mae_p0", "mae_p0_eff", "phase_acc", "cover_e", "cover_p0_eff")}
                             for part in ("all", "solid", "fluid") if part in cv}}, indent=1))


if __name__ == "__main__":
    main()
