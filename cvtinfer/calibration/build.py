"""Building calibration libraries: a grid of (p0, e) x seeds for one scene, measured like images.

Every grid point ``(p0, e, seed)`` becomes one tissue: simulate the scene with a seed derived
deterministically from the protocol hash and the point, then measure the final tissue in every
*view* of :data:`DEFAULT_VIEWS` -- rendered as a raw junction image at a typical resolution and
noise level, segmented and measured by the very code that measures a user's image (border cells
dropped, finite window, pixel noise) -- plus the exact periodic network (view ``"exact"``, kept
for diagnostics; inference does not use it by default).

On a grid the tissues of one ``(p0, seed)`` share their preparation (``branch=True``, the
default where the scene's preparation does not depend on ``e``): one *job* prepares once and
branches into every ``e`` (:func:`cvtinfer.calibration.jobs.run_branch_job`), with the
preparation's seed ``(protocol hash, p0, seed)``. The e direction of the library then carries no
preparation noise (what the paper's comparisons at one preparation assume), and a tissue costs
its stretch alone plus a share of one preparation. ``branch=False`` (and every design with
nuisance) runs one job per tissue with the seed ``(protocol hash, p0, e, seed)``.

Jobs run on a local process pool (default) or on a Dask cluster (``scheduler=ADDRESS``). Each
finished job is appended to a journal ``<out>.partial.jsonl`` in a single ``write`` of one line,
so a killed run loses only the jobs in flight; ``resume=True`` reads the journal, skips what is
done and finishes. The journal is tied to its run (protocol hash, grid or design, views,
versions: :mod:`cvtinfer.calibration.journal`) and refused whole when it cannot prove it belongs
to this one. The final table is sorted by grid order and written atomically, so a rerun or a
resumed run reproduces the uninterrupted table exactly. A scene, grid or design too large to
simulate is refused before any job is made (:mod:`cvtinfer.calibration.workload`).

Examples
--------
>>> parse_grid("3.8:4.2:0.2")
array([3.8, 4. , 4.2])
>>> parse_grid("0.1")
array([0.1])
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from cvtinfer.calibration.design import design_hash, grid_design
from cvtinfer.calibration.executors import run_jobs
from cvtinfer.calibration.grid import derive_seed, parse_grid
from cvtinfer.calibration.jobs import (labels, load_scene, make_branch_jobs, make_jobs, protocol_hash, run_branch_job,
                                      run_job, scene_at)
from cvtinfer.calibration.journal import (JOURNAL_FORMAT, JOURNAL_SUFFIX, Journal, journal_header, journal_path,
                                         read_journal)
from cvtinfer.calibration.views import DEFAULT_VIEWS, View
from cvtinfer.errors import LibraryError
from cvtinfer.inference.card import card_path, file_sha256, read_card, write_card
from cvtinfer.io.atomic import atomic_path
from cvtinfer.io.untrusted import read_scene
from cvtinfer.calibration.workload import check_grid_work

__all__ = ["calibrate", "View", "DEFAULT_VIEWS", "parse_grid", "derive_seed", "load_scene", "protocol_hash",
           "labels", "make_jobs", "run_job", "read_journal", "journal_path", "JOURNAL_SUFFIX",
           "scene_at", "card_path", "file_sha256", "write_card"]


def calibrate(
    scene: Any,
    out: str | os.PathLike,
    *,
    p0: Any = "3.7:4.5:0.05",
    e: Any = "0:0.5:0.05",
    seeds: int = 2,
    views: Sequence[View] = DEFAULT_VIEWS,
    workers: int | None = None,
    scheduler: Any = None,
    resume: bool = False,
    progress: bool = True,
    overrides: Mapping[str, Any] | None = None,
    design: Sequence[Any] | None = None,
    design_info: Mapping[str, Any] | None = None,
    job_fn: Callable[[Mapping[str, Any]], dict] = run_job,
    rigidity: bool = False,
    branch: bool | None = None,
    _stop_after: int | None = None,
) -> Path:
    """Build a calibration library and write it as CSV with its model card.

    Parameters
    ----------
    scene : str, os.PathLike or sim.Scene
        Built-in scene name, scene TOML or Scene (see :func:`load_scene`).
    out : str or os.PathLike
        Library CSV to write; the card goes to ``<out without .csv>.json``.
    p0, e : str, float or sequence
        Grids (``START:STOP:STEP`` inclusive, see :func:`parse_grid`).
    seeds : int
        Replicates per grid point.
    views : sequence of View
        How each tissue is measured.
    workers : int, optional
        Local worker processes (default: every CPU this process may use). 1 runs in-process.
    scheduler : str or distributed.Client, optional
        Dask scheduler address (``tcp://host:port``) or a client; overrides ``workers``.
    resume : bool
        Continue an interrupted run of the same grid from its journal.
    progress : bool
        Show a progress bar with ETA on stderr.
    overrides : mapping, optional
        Keyword overrides of a built-in scene (``n_cells``, ``prep_motility_steps`` ...).
    design : sequence of DesignPoint, optional
        The tissues to build, instead of the grid ``p0 x e x seeds`` (e.g. a Sobol design with
        nuisance, :func:`cvtinfer.calibration.design.sobol_design`).
    design_info : mapping, optional
        How the design was made (prior, ranges), recorded in the card.
    job_fn : callable, optional
        Runs one job (a mapping from :func:`make_jobs`) and returns its result record
        (default :func:`run_job`: simulate, render the views, measure). A library whose tissues
        need more than the scene at the design point (e.g. the stretch tensor's turned views,
        :func:`cvtinfer.calibration.aniso.build_aniso_library`) passes its own; it must be
        picklable for worker processes.
    rigidity : bool
        Add every tissue's shear modulus and T1 rate to its rows (columns ``shear_modulus``,
        ``shear_modulus_unstretched``, ``shear_modulus_rel``, ``t1_rate``, ``rigidity_error``;
        ``docs/rigidity.md``); the fitted model then also infers ``shear_modulus``.
    branch : bool, optional
        Grids only: prepare each ``(p0, seed)`` once and branch into every ``e`` (see the module
        docstring). Default: wherever the scene has a preparation that does not depend on ``e``
        and no other ``job_fn`` is given (with ``branch=True``, a ``job_fn`` runs preparation
        jobs, as :func:`~cvtinfer.calibration.jobs.run_branch_job` does). True where it is
        impossible is a LibraryError.

    Returns
    -------
    pathlib.Path
        The library CSV.

    Raises
    ------
    LibraryError
        Bad scene, a journal from a different grid when resuming, or no tissue succeeded.
    """
    import pandas as pd

    out = Path(out)
    if out.suffix.lower() != ".csv":
        raise LibraryError("a library is written as CSV; give a path ending in .csv", path=out)
    template = _template(scene, dict(overrides or {}))
    if design is None:
        p0s = parse_grid(p0, name="--p0")
        es = parse_grid(e, name="--e")
        if int(seeds) < 1:
            raise LibraryError(f"--seeds must be at least 1, got {seeds}")
        check_grid_work(template, len(p0s) * len(es) * int(seeds), error=LibraryError)  # before any job exists
        design = grid_design(p0s, es, int(seeds))
        grid = {"p0": p0s.tolist(), "e": es.tolist(), "seeds": int(seeds)}
    else:
        design = list(design)
        check_grid_work(template, len(design), error=LibraryError)
        grid = {"design": design_hash(design), "n_tissues": len(design), **dict(design_info or {})}
    if rigidity:
        grid["rigidity"] = True  # part of the run's identity: a journal without G does not resume it
    jobs = None
    if branch is None and resume:
        branch = _resumed_branch(out)  # an interrupted or finished run goes on the way it began
    if branch or (branch is None and job_fn is run_job and "design" not in grid):
        if "design" in grid:
            raise LibraryError("shared preparations (--branch) apply to a p0 x e grid, not to a design of "
                               "tissues (--tissues), whose tissues are each prepared differently")
        jobs = make_branch_jobs(template, design, views=views, rigidity=rigidity)
        if jobs is None and branch:
            raise LibraryError(f"scene {template.name!r} has no preparation that is the same at every e, so there "
                               "is nothing to share; build it without branching")
    if jobs is not None:
        grid["branch"] = True  # part of the run's identity: the tissues differ from unbranched ones
        job_fn = run_branch_job if job_fn is run_job else job_fn
    else:
        jobs = make_jobs(template, design, views=views, rigidity=rigidity)
    grid = json.loads(json.dumps(grid))  # as it reads back from a journal or card (tuples become lists)
    header = run_header(template, grid, views)
    journal = Journal(journal_path(out), header)
    done: dict[tuple, dict] = {}
    if resume and journal.exists():
        # refuses a journal of another run; each job's rows must be of that job's views
        done = journal.resume({tuple(j["key"]): _view_names(j) for j in jobs})
    elif resume and out.exists() and card_path(out).exists():
        if _finished_build(out, header, grid):
            return out  # finished earlier: nothing left to do
        raise LibraryError("exists and was built from a different grid, scene or views; rerun without "
                           "--resume to rebuild it", path=out)
    # a fresh journal is begun when the first job finishes, so a run that fails to start (a bad
    # --scheduler, a pool that cannot spawn) leaves no journal behind
    started = resume and journal.exists()
    todo = [j for j in jobs if tuple(j["key"]) not in done]
    if workers is None:
        from cvtinfer.calibration.executors import default_workers

        workers = default_workers()  # every core we may use; each worker runs single-threaded
    t_wall = time.perf_counter()
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    bar = Progress(TextColumn("calibrate {task.description}"), BarColumn(), MofNCompleteColumn(),
                   TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn(), disable=not progress,
                   transient=False)
    with bar:
        task = bar.add_task(template.name, total=len(design),
                            completed=len(design) - sum(_n_tissues(j) for j in todo))
        size = {tuple(j["key"]): _n_tissues(j) for j in todo}
        for n, res in enumerate(run_jobs(todo, workers, scheduler, job_fn)):
            if not started:
                journal.start()
                started = True
            journal.append(res)
            done[tuple(res["key"])] = res
            bar.advance(task, size.get(tuple(res["key"]), 1))
            if _stop_after is not None and n + 1 >= _stop_after:
                raise KeyboardInterrupt("stopped after %d jobs (testing hook)" % _stop_after)
    wall = time.perf_counter() - t_wall
    rows = []
    for j in jobs:
        rows.extend(done[tuple(j["key"])]["rows"])
    if "branch" in grid:  # rows in the order of the design, as an unbranched build has them
        order = {tuple(pt.key): i for i, pt in enumerate(design)}
        rows.sort(key=lambda r: order[(r["p0"], r["e"], r["seed"])])
        measured = {(r["p0"], r["e"], r["seed"]) for r in rows}
        failed = [list(pt.key) for pt in design if tuple(pt.key) not in measured]
        errors = {t["error"] for r in done.values() for t in r.get("tissues", ()) if t.get("error")}
        errors |= {r["error"] for r in done.values() if r.get("error") and not r.get("tissues")}
    else:
        failed = [list(k) for k, r in done.items() if r.get("error")]
        errors = {r["error"] for r in done.values() if r.get("error")}
    if not rows:
        errs = "; ".join(sorted({r.get("error", "") for r in done.values()})[:3])
        raise LibraryError(f"no tissue of the grid could be simulated and measured ({errs})")
    table = pd.DataFrame(rows)
    with atomic_path(out) as tmp:
        table.to_csv(tmp, index=False)
    meaning = template.meaning()
    card = {
        "name": out.stem, "scene": template.name, "protocol_hash": header["protocol_hash"],
        "area_pins_e": meaning.area_pins_e, "measured_phase": meaning.measured_phase,
        "grid_drivers": list(meaning.drivers),
        "scene_template": template.to_dict(), "grid": grid,
        "views": header["views"], "overrides": dict(overrides or {}), "n_tissues": len(design) - len(failed),
        "n_rows": len(table), "n_failed": len(failed), "failed": failed[:50],
        "failures": sorted(errors)[:10],
        "cpu_s": float(sum(r.get("cpu_s", 0.0) for r in done.values())), "wall_s_last_run": wall,
        "csv_sha256": file_sha256(out), "version": str(table["version"].iloc[0]),
    }
    write_card(card_path(out), card)
    journal.path.unlink(missing_ok=True)
    return out


def _resumed_branch(out: Path) -> bool | None:
    """Whether the run to resume at ``out`` (its journal, else its finished card) shares
    preparations; None when there is nothing to resume or it cannot be read."""
    try:
        jp = journal_path(out)
        if jp.exists():
            header = journal_header(jp)
            return None if header is None else bool(header.get("branch", False))
        if out.exists() and card_path(out).exists():
            grid = read_card(card_path(out)).get("grid", {})
            return None if "design" in grid else bool(grid.get("branch", False))
    except (LibraryError, OSError, ValueError):
        return None
    return None


def _n_tissues(job: Mapping[str, Any]) -> int:
    """Tissues in a job: those of a preparation job, else one."""
    return len(job.get("tissues", ())) or 1


def _view_names(job: Mapping[str, Any]) -> set:
    """The names of the views a job's rows may come from."""
    return {v["name"] for t in job.get("tissues", [job]) for v in t["views"]}


def _template(scene: Any, overrides: dict):
    """The scene template; a scene file is read through the bounded reader first."""
    import sim

    if isinstance(scene, (str, os.PathLike)) and os.fspath(scene) not in sim.scenes.NAMES \
            and os.path.isfile(scene) and not overrides:
        try:
            scene = read_scene(scene, error=LibraryError)
        except sim.SceneError as exc:
            raise LibraryError(str(exc)) from None
    return load_scene(scene, **overrides)


def run_header(template, grid: Mapping[str, Any], views: Sequence[View]) -> dict:
    """What identifies a run in its journal: protocol, scene, grid or design, views and versions."""
    import sim

    from cvtinfer import __version__

    return {"format": JOURNAL_FORMAT, "scene": template.name, "protocol_hash": template.protocol_hash(),
            **grid, "views": [asdict(v) for v in views], "version": __version__, "sim_version": sim.__version__}


def _finished_build(out: Path, header: Mapping[str, Any], grid: Mapping[str, Any]) -> bool:
    """True when ``out`` and its card are a finished build of exactly this run."""
    card = read_card(card_path(out))
    return (card.get("protocol_hash") == header["protocol_hash"] and card.get("scene") == header["scene"]
            and card.get("grid") == grid and card.get("views") == json.loads(json.dumps(header["views"]))
            and card.get("csv_sha256") == file_sha256(out))
