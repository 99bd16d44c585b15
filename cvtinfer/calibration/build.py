"""Building calibration libraries: a grid of (p0, e) x seeds for one scene, measured like images.

Every grid point ``(p0, e, seed)`` becomes one *job*: simulate the scene with a seed derived
deterministically from ``(protocol hash, p0, e, seed)``, then measure the final tissue in every
*view* of :data:`DEFAULT_VIEWS` -- rendered as a raw junction image at a typical resolution and
noise level, segmented and measured by the very code that measures a user's image (border cells
dropped, finite window, pixel noise) -- plus the exact periodic network (view ``"exact"``, kept
for diagnostics; inference does not use it by default).

Jobs run on a local process pool (default) or on a Dask cluster (``scheduler=ADDRESS``). Each
finished job is appended to a journal ``<out>.partial.jsonl`` in a single ``write`` of one line,
so a killed run loses only the jobs in flight; ``resume=True`` reads the journal, skips what is
done and finishes. The final table is sorted by grid order and written atomically, so a rerun or
a resumed run reproduces the uninterrupted table exactly.

Examples
--------
>>> parse_grid("3.8:4.2:0.2")
array([3.8, 4. , 4.2])
>>> parse_grid("0.1")
array([0.1])
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np

from cvtinfer.io.atomic import atomic_path
from cvtinfer.errors import InputError, LibraryError

__all__ = [
    "View",
    "DEFAULT_VIEWS",
    "parse_grid",
    "derive_seed",
    "load_scene",
    "protocol_hash",
    "effective_stretch",
    "make_jobs",
    "run_job",
    "calibrate",
    "read_journal",
    "JOURNAL_SUFFIX",
]

JOURNAL_SUFFIX = ".partial.jsonl"
_JOURNAL_FORMAT = 1


@dataclass(frozen=True)
class View:
    """One way of measuring a simulated tissue.

    Parameters
    ----------
    name : str
        Row label in the library (``"exact"`` measures the periodic network itself).
    cell_diameter_px : float
        Rendered cell diameter in pixels (ignored for ``"exact"``).
    snr : float
        Junction-to-noise ratio of the rendered image.
    blur_px : float
        Gaussian blur (optical point spread) in pixels.
    junction_width_px : float
        Junction line width in pixels.
    """

    name: str
    cell_diameter_px: float = 24.0
    snr: float = 10.0
    blur_px: float = 1.0
    junction_width_px: float = 1.5

    @property
    def exact(self) -> bool:
        return self.name == "exact"


#: The views measured by default: the exact network and three typical microscope settings.
DEFAULT_VIEWS = (
    View("exact"),
    View("img16", cell_diameter_px=16.0, snr=6.0, blur_px=1.0, junction_width_px=1.5),
    View("img24", cell_diameter_px=24.0, snr=10.0, blur_px=1.0, junction_width_px=1.5),
    View("img36", cell_diameter_px=36.0, snr=15.0, blur_px=1.5, junction_width_px=2.0),
)


# -- grids and seeds ----------------------------------------------------------------------------
def parse_grid(text: str | float | Sequence[float], *, name: str = "grid") -> np.ndarray:
    """Parse ``START:STOP:STEP`` (both ends included) or a single number.

    Parameters
    ----------
    text : str, float or sequence of float
        ``"3.7:4.5:0.05"``, ``"0.2"``, ``0.2`` or an explicit list of values.
    name : str
        Name used in error messages (``"--p0"``).

    Returns
    -------
    (K,) ndarray of float
        Grid values rounded to 10 decimals (so that ``0.1 + 0.2`` prints as 0.3).

    Raises
    ------
    InputError
        If the text is malformed, the step is not positive, or STOP - START is not a whole
        number of steps.
    """
    if isinstance(text, (int, float)) and not isinstance(text, bool):
        return np.array([round(float(text), 10)])
    if not isinstance(text, str):
        return np.array([round(float(v), 10) for v in text])
    parts = text.strip().split(":")
    try:
        nums = [float(p) for p in parts]
    except ValueError:
        raise InputError(f"{name}: expected START:STOP:STEP or a number, got {text!r}") from None
    if not all(math.isfinite(v) for v in nums):
        raise InputError(f"{name}: values must be finite, got {text!r}")
    if len(nums) == 1:
        return np.array([round(nums[0], 10)])
    if len(nums) != 3:
        raise InputError(f"{name}: expected START:STOP:STEP (three numbers), got {text!r}")
    start, stop, step = nums
    if step <= 0:
        raise InputError(f"{name}: STEP must be positive, got {step:g} in {text!r}")
    if stop < start:
        raise InputError(f"{name}: STOP ({stop:g}) is below START ({start:g}) in {text!r}")
    n = (stop - start) / step
    if abs(n - round(n)) > 1e-6 * max(1.0, n):
        raise InputError(
            f"{name}: STOP - START = {stop - start:g} is not a whole number of steps of {step:g} in {text!r}; "
            f"both ends are included, so choose STOP = START + k*STEP"
        )
    return np.round(start + step * np.arange(int(round(n)) + 1), 10)


def derive_seed(protocol: str, p0: float, e: float, seed: int) -> int:
    """Deterministic simulator seed for one grid point (a 62-bit integer).

    Parameters
    ----------
    protocol : str
        The scene's protocol hash (:func:`protocol_hash`).
    p0, e : float
        Grid point (rounded to 10 decimals before hashing).
    seed : int
        Replicate index at that point.

    Examples
    --------
    >>> derive_seed("abc", 4.0, 0.1, 0) == derive_seed("abc", 4.0, 0.1 + 1e-14, 0)
    True
    >>> derive_seed("abc", 4.0, 0.1, 0) != derive_seed("abc", 4.0, 0.1, 1)
    True
    """
    blob = f"{protocol}|{round(float(p0), 10):.10f}|{round(float(e), 10):.10f}|{int(seed)}"
    return int.from_bytes(hashlib.sha256(blob.encode()).digest()[:8], "little") >> 2


# -- scenes -------------------------------------------------------------------------------------
def load_scene(scene: Any, **overrides):
    """A template :class:`sim.Scene` from a built-in name, a TOML path or a Scene.

    Parameters
    ----------
    scene : str, os.PathLike or sim.Scene
        ``"static"`` (any name of ``sim.scenes.NAMES``), a path to a scene TOML, or a Scene.
    **overrides
        Built-in scenes only: keyword overrides of ``sim.scenes.get`` (``n_cells``, steps ...).

    Raises
    ------
    LibraryError
        Unknown scene name (listing the valid ones), or overrides given with a TOML scene.
    """
    import sim

    if isinstance(scene, sim.Scene):
        if overrides:
            raise LibraryError("overrides apply to built-in scene names only, not to a Scene object")
        return scene
    text = os.fspath(scene)
    if text in sim.scenes.NAMES:
        try:
            return sim.scenes.get(text, p0=4.0, e=0.0, seed=0, **overrides)
        except sim.SceneError as exc:
            raise LibraryError(str(exc)) from None
    if text.endswith(".toml") or os.path.exists(text):
        if overrides:
            raise LibraryError(f"{text}: overrides apply to built-in scene names only; edit the TOML instead")
        try:
            return sim.Scene.from_toml(text)
        except sim.SceneError as exc:
            raise LibraryError(str(exc)) from None
    raise LibraryError(f"unknown scene {text!r}; valid scenes: {', '.join(sim.scenes.NAMES)}, or a scene TOML file")


def scene_at(template, p0: float, e: float, seed: int):
    """The template scene at grid point ``(p0, e)`` with simulator seed ``seed``.

    Uses :func:`sim.scenes.retarget`: every stretch effect takes the grid ``e`` (``sqrt(1 + e) - 1``
    in a scene named ``static_surrogate``) and a quench's ``p0_final`` becomes ``p0 / (1 + e)``.
    """
    import sim

    return sim.scenes.retarget(template, p0=float(p0), e=float(e), seed=int(seed))


def protocol_hash(template) -> str:
    """Hash of a scene's protocol, independent of its p0, e and seed (the library's cache key)."""
    d = template.to_dict()
    for k in ("p0", "e", "seed"):
        d.pop(k, None)
    for ph in d.get("phases", ()):
        for eff in ph.get("effects", ()):
            eff.pop("e", None)
            eff.pop("p0_final", None)
    blob = json.dumps(d, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def effective_stretch(scene_name: str, e: float) -> float:
    """The stretch that sets ``p0_eff = p0 / (1 + e_eff)`` under a scene's protocol.

    ``static``: ``e``. ``cyclic`` and ``static_surrogate``: the fast-cycle average
    ``sqrt(1 + e) - 1`` (the paper's time average ``e/2`` differs by < 1.5 % in ``1 + e_eff`` for
    ``e <= 0.5``). ``quench``: ``e`` (p0 is lowered to ``p0 / (1 + e)``). ``none``: 0.
    """
    if scene_name == "none":
        return 0.0
    if scene_name in ("cyclic", "static_surrogate"):
        return math.sqrt(1.0 + e) - 1.0
    return float(e)


# -- jobs ---------------------------------------------------------------------------------------
def make_jobs(template, p0s: Iterable[float], es: Iterable[float], seeds: int | Sequence[int],
              *, views: Sequence[View] = DEFAULT_VIEWS) -> list[dict]:
    """The job specs (plain dicts, picklable) of a grid, in canonical order (p0, e, seed)."""
    proto = protocol_hash(template)
    seed_list = list(range(int(seeds))) if isinstance(seeds, (int, np.integer)) else [int(s) for s in seeds]
    jobs = []
    for p0 in p0s:
        for e in es:
            for s in seed_list:
                sim_seed = derive_seed(proto, p0, e, s)
                jobs.append({
                    "key": [round(float(p0), 10), round(float(e), 10), int(s)],
                    "scene": scene_at(template, p0, e, sim_seed).to_dict(),
                    "scene_name": template.name,
                    "protocol": proto,
                    "views": [asdict(v) for v in views],
                    "measure_seed": derive_seed(proto + "/measure", p0, e, s),
                })
    return jobs


def _measure_views(net, views: Sequence[View], measure_seed: int) -> list[dict]:
    """Observables of one tissue in every view; image views go through ``analyze`` like a user's image."""
    from cvtinfer.observables.summary import measure

    rows = []
    for i, v in enumerate(views):
        if v.exact:
            obs = measure(net)
        else:
            from cvtinfer.pipeline import analyze
            from cvtinfer.front.render import render_network

            rendered = render_network(net, cell_diameter_px=v.cell_diameter_px, junction_width_px=v.junction_width_px,
                                      blur_px=v.blur_px, snr=v.snr, seed=(measure_seed + i) % (2**63))
            obs = analyze(rendered.image, kind="raw", infer=False).observables
        row = {"view": v.name, "cell_diameter_px": 0.0 if v.exact else v.cell_diameter_px,
               "snr": math.inf if v.exact else v.snr}
        row.update({k: _plain(val) for k, val in obs.items()})
        rows.append(row)
    return rows


def _plain(v):
    if isinstance(v, (np.floating, np.integer, np.bool_)):
        return v.item()
    return v


def run_job(job: Mapping[str, Any]) -> dict:
    """Simulate and measure one grid point (runs in a worker process).

    Returns
    -------
    dict
        ``{"key": [p0, e, seed], "rows": [...], "cpu_s": float}`` or, when the simulation or
        a measurement fails, ``{"key": ..., "rows": [], "error": "..."}``.
    """
    import sim

    from cvtinfer import __version__
    from cvtinfer.errors import CvtinferError
    from cvtinfer.geometry.network import Network

    t0 = time.process_time()
    p0, e, s = job["key"]
    scene = sim.Scene.from_dict(job["scene"])
    try:
        tissue = sim.simulate(scene)
        net = Network.from_tissue(tissue)
        rows = _measure_views(net, [View(**v) for v in job["views"]], job["measure_seed"])
    except (sim.SimulationError, CvtinferError) as exc:
        return {"key": job["key"], "rows": [], "error": f"{type(exc).__name__}: {exc}",
                "cpu_s": time.process_time() - t0}
    e_eff = effective_stretch(job["scene_name"], e)
    base = {"scene": job["scene_name"], "p0": p0, "e": e, "seed": s, "e_eff": e_eff,
            "p0_eff": p0 / (1.0 + e_eff), "sim_seed": scene.seed, "n_cells_sim": scene.n_cells}
    tail = {"version": __version__, "sim_version": sim.__version__, "scene_hash": scene.hash(),
            "protocol_hash": job["protocol"]}
    out = [{**base, **r, **tail} for r in rows]
    return {"key": job["key"], "rows": out, "cpu_s": time.process_time() - t0}


# -- journal ------------------------------------------------------------------------------------
def journal_path(out: str | os.PathLike) -> Path:
    """The journal that collects finished jobs of a library being built at ``out``."""
    out = Path(out)
    return out.with_name(out.name + JOURNAL_SUFFIX)


def _line_check(record: Mapping[str, Any]) -> str:
    """Checksum of a journal record, over the exact JSON text it is written as."""
    return hashlib.sha256(json.dumps(record, allow_nan=True).encode()).hexdigest()[:16]


def _append_line(path: Path, record: Mapping[str, Any]) -> None:
    record = {**record, "check": _line_check(record)}  # a bit flip that still parses is caught
    line = (json.dumps(record, allow_nan=True) + "\n").encode()  # key order = column order
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        os.write(fd, line)  # one write of one line: a kill leaves it whole or absent
        os.fsync(fd)
    finally:
        os.close(fd)


def read_journal(path: str | os.PathLike) -> tuple[dict | None, dict[tuple, dict]]:
    """Header and finished jobs (by key) of a journal.

    A torn last line is ignored, and so is a line whose checksum does not match its content
    (its job is simply run again on resume). Lines without a checksum are accepted.
    """
    path = Path(path)
    header, done = None, {}
    if not path.exists():
        return header, done
    with open(path, "rb") as fh:
        for raw in fh:
            if not raw.endswith(b"\n"):
                break  # torn by a kill
            try:
                rec = json.loads(raw)
            except json.JSONDecodeError:
                continue
            if not isinstance(rec, dict):
                continue
            check = rec.pop("check", None)
            if check is not None and check != _line_check(rec):
                continue  # corrupted on disk: redo that job rather than trust it
            if "header" in rec:
                header = rec["header"]
            elif "key" in rec:
                done[tuple(rec["key"])] = rec
    return header, done


def _drop_torn_tail(path: Path) -> None:
    """Cut a journal back to its last complete line (a kill may have torn the last write)."""
    if not path.exists():
        return
    data = path.read_bytes()
    end = data.rfind(b"\n") + 1
    if end < len(data):
        with open(path, "r+b") as fh:
            fh.truncate(end)


# -- the driver ---------------------------------------------------------------------------------
def _executor_iter(jobs: list[dict], workers: int, scheduler: str | None,
                   fn: Callable[[Mapping[str, Any]], dict]):
    """Yield job results as they finish, from a process pool, a Dask cluster or in-process."""
    if scheduler is not None:
        try:
            from distributed import Client, as_completed
        except ImportError:  # pragma: no cover - dask is a declared extra
            raise LibraryError("--scheduler needs dask[distributed]; install cvtinfer[dask]") from None
        if hasattr(scheduler, "submit"):
            client = scheduler
        else:
            try:
                client = Client(scheduler, timeout="20s")
            except (OSError, ValueError, TimeoutError) as exc:
                raise LibraryError(f"--scheduler {scheduler}: cannot connect to a Dask scheduler ({exc})") from None
        try:
            futures = [client.submit(fn, j, pure=False, key=f"cvtinfer-job-{i}-{j['protocol']}-{j['measure_seed']}")
                       for i, j in enumerate(jobs)]
            for fut in as_completed(futures):
                yield fut.result()
        finally:
            if client is not scheduler:
                client.close()
        return
    if workers <= 1:
        for j in jobs:
            yield fn(j)
        return
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed as cf_completed

    ctx = mp.get_context("forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        futures = [pool.submit(fn, j) for j in jobs]
        try:
            for fut in cf_completed(futures):
                yield fut.result()
        except BaseException:
            for f in futures:
                f.cancel()
            raise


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
    _job_fn: Callable[[Mapping[str, Any]], dict] = run_job,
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
        Local worker processes (default: the CPUs available, at most 2 here). 1 runs in-process.
    scheduler : str or distributed.Client, optional
        Dask scheduler address (``tcp://host:port``) or a client; overrides ``workers``.
    resume : bool
        Continue an interrupted run of the same grid from its journal.
    progress : bool
        Show a progress bar with ETA on stderr.
    overrides : mapping, optional
        Keyword overrides of a built-in scene (``n_cells``, ``prep_motility_steps`` ...).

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
        raise LibraryError(f"{out}: a library is written as CSV; give a path ending in .csv")
    template = load_scene(scene, **dict(overrides or {}))
    p0s = parse_grid(p0, name="--p0")
    es = parse_grid(e, name="--e")
    if int(seeds) < 1:
        raise LibraryError(f"--seeds must be at least 1, got {seeds}")
    jobs = make_jobs(template, p0s, es, int(seeds), views=views)
    header = {
        "format": _JOURNAL_FORMAT, "scene": template.name, "protocol_hash": protocol_hash(template),
        "p0": p0s.tolist(), "e": es.tolist(), "seeds": int(seeds), "views": [asdict(v) for v in views],
    }
    jpath = journal_path(out)
    done: dict[tuple, dict] = {}
    if resume:
        _drop_torn_tail(jpath)
        old, done = read_journal(jpath)
        if old is None and out.exists() and card_path(out).exists():
            card = json.loads(card_path(out).read_text())
            if card.get("protocol_hash") == header["protocol_hash"] and card.get("grid") == {
                    "p0": header["p0"], "e": header["e"], "seeds": header["seeds"]}:
                return out  # finished earlier: nothing left to do
            raise LibraryError(f"{out}: exists and was built from a different grid or scene; "
                               f"rerun without --resume to rebuild it")
        if old is not None and old != header:
            raise LibraryError(
                f"{jpath}: journal is from a different grid or scene; rerun without --resume to start over"
            )
    else:
        jpath.unlink(missing_ok=True)
    if not jpath.exists():
        jpath.parent.mkdir(parents=True, exist_ok=True)
        _append_line(jpath, {"header": header})
    todo = [j for j in jobs if tuple(j["key"]) not in done]
    if workers is None:
        workers = max(1, min(2, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1))
    t_wall = time.perf_counter()
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    bar = Progress(TextColumn("calibrate {task.description}"), BarColumn(), MofNCompleteColumn(),
                   TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn(), disable=not progress,
                   transient=False)
    with bar:
        task = bar.add_task(template.name, total=len(jobs), completed=len(jobs) - len(todo))
        for n, res in enumerate(_executor_iter(todo, workers, scheduler, _job_fn)):
            _append_line(jpath, res)
            done[tuple(res["key"])] = res
            bar.advance(task)
            if _stop_after is not None and n + 1 >= _stop_after:
                raise KeyboardInterrupt("stopped after %d jobs (testing hook)" % _stop_after)
    wall = time.perf_counter() - t_wall
    rows = []
    for j in jobs:
        rows.extend(done[tuple(j["key"])]["rows"])
    failed = [list(k) for k, r in done.items() if r.get("error")]
    if not rows:
        errs = "; ".join(sorted({r.get("error", "") for r in done.values()})[:3])
        raise LibraryError(f"no tissue of the grid could be simulated and measured ({errs})")
    table = pd.DataFrame(rows)
    with atomic_path(out) as tmp:
        table.to_csv(tmp, index=False)
    card = {
        "name": out.stem, "scene": template.name, "protocol_hash": header["protocol_hash"],
        "scene_template": template.to_dict(), "grid": {"p0": p0s.tolist(), "e": es.tolist(), "seeds": int(seeds)},
        "views": header["views"], "overrides": dict(overrides or {}), "n_tissues": len(jobs) - len(failed),
        "n_rows": len(table), "n_failed": len(failed), "failed": failed[:50],
        "failures": sorted({r["error"] for r in done.values() if r.get("error")})[:10],
        "cpu_s": float(sum(r.get("cpu_s", 0.0) for r in done.values())), "wall_s_last_run": wall,
        "csv_sha256": file_sha256(out), "version": str(table["version"].iloc[0]),
    }
    write_card(card_path(out), card)
    jpath.unlink(missing_ok=True)
    return out


def file_sha256(path: str | os.PathLike) -> str:
    """SHA-256 of a file's bytes (hex)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def card_path(library_csv: str | os.PathLike) -> Path:
    """The model card (JSON) that belongs to a library CSV."""
    p = Path(library_csv)
    return p.with_suffix(".json")


def write_card(path: str | os.PathLike, card: Mapping[str, Any]) -> Path:
    """Write a model card atomically (JSON, sorted keys, NaN/inf refused)."""
    with atomic_path(path) as tmp:
        Path(tmp).write_text(json.dumps(card, indent=1, sort_keys=True, allow_nan=False, default=_plain) + "\n")
    return Path(path)
