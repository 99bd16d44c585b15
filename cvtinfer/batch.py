"""Analysing many images: one task per image, run in-process, on a local pool or on Dask.

:func:`analyze_task` is what ``cvtinfer analyze`` runs for one input (a single image or a
time-lapse file): it reads the pixel size from the file's metadata when none is given, runs
:func:`cvtinfer.pipeline.analyze` (or :func:`cvtinfer.timelapse.analyze_movie`), writes the
image's output set (:func:`cvtinfer.io.results.save_analysis`, all files or none, never a mix
of two runs) and returns a small, picklable summary. :func:`run_tasks` runs tasks where the
user asks: in this process, on a local process pool (``workers``) or on a Dask cluster
(``scheduler``), yielding summaries as they finish. With ``resume`` a task whose complete output
set already exists, made with the same options, is skipped.

Examples
--------
>>> import numpy as np, tempfile, os, tifffile
>>> from cvtinfer.front.render import render_network, voronoi_network
>>> d = tempfile.mkdtemp()
>>> r = render_network(voronoi_network(40, seed=1, lloyd=10), cell_diameter_px=20, seed=0)
>>> tifffile.imwrite(os.path.join(d, "a.tif"), r.labels.astype(np.uint16))
>>> opts = AnalyzeOptions(infer=False, plot=False)
>>> s = analyze_task({"path": os.path.join(d, "a.tif"), "stem": "a", "out": os.path.join(d, "out")}, opts)
>>> s["status"], s["kind"], sorted(os.listdir(os.path.join(d, "out")))[:2]
('ok', 'labels', ['a.json', 'a_cells.csv'])
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any, Iterator, Mapping, Sequence

from cvtinfer.options import AnalyzeOptions, library_for

__all__ = ["AnalyzeOptions", "analyze_task", "run_tasks", "summarize"]


def _one_line(path: str, exc: BaseException) -> str:
    from cvtinfer.errors import CvtinferError

    if isinstance(exc, CvtinferError):
        msg = str(exc)
    elif isinstance(exc, OSError):
        msg = f"{exc.filename or path}: {exc.strerror or exc}"
    else:
        msg = f"{path}: unexpected {type(exc).__name__}: {exc} (please report this)"
    msg = " ".join(msg.split())  # one line, whatever the file name holds
    return msg if msg.startswith(" ".join(os.fspath(path).split())) else f"{' '.join(str(path).split())}: {msg}"


def _pixel_size(path: str, opts: AnalyzeOptions) -> tuple[float | None, str]:
    """The pixel size to use and where it came from (the option wins over the metadata)."""
    if opts.pixel_size is not None:
        return float(opts.pixel_size), "--pixel-size"
    from cvtinfer.io.images import read_pixel_size

    p = Path(path)
    if p.suffix.lower() not in (".tif", ".tiff"):
        return None, "no pixel size (the file format has no metadata for it)"
    found = read_pixel_size(p)
    if found["um"] is not None:
        return float(found["um"]), f"{found['um']:g} µm per pixel from the file's {found['source']}"
    return None, found["note"]


def analyze_task(task: Mapping[str, Any], opts: AnalyzeOptions, *, library: Any = None,
                 keep_result: bool = False) -> dict:
    """Analyse one input and write its output set; never raises for a bad input.

    Parameters
    ----------
    task : mapping
        ``path`` (the input), ``stem`` (of its outputs), ``out`` (folder, or None: nothing
        written) and ``resume`` (skip when a complete set made with ``opts`` exists).
    opts : AnalyzeOptions
    library : Library, optional
        An already loaded library (in-process runs); workers load theirs once.
    keep_result : bool, default False
        Put the :class:`~cvtinfer.pipeline.AnalysisResult` under ``"result"`` (not picklable
        across processes cheaply; for in-process runs).

    Returns
    -------
    dict
        :func:`summarize`'s summary with ``status`` ``"ok"``, ``"skipped"`` or ``"failed"``
        (then ``error``: one line naming the file) and ``written`` (the files).
    """
    import cvtinfer.pipeline as pipeline
    from cvtinfer.errors import InputError
    from cvtinfer.io.images import probe_axes

    source = task["path"]
    frame_files = [os.fspath(p) for p in source] if isinstance(source, (list, tuple)) else None
    path = frame_files[0] if frame_files else os.fspath(source)
    stem, out = str(task["stem"]), task.get("out")
    base = {"path": path, "stem": stem, "status": "failed", "written": {}}
    try:
        if out is not None and task.get("resume"):
            from cvtinfer.io.results import set_is_complete

            from cvtinfer.timelapse.output import movie_set_is_complete

            done, _ = set_is_complete(out, stem, opts.params())
            if not done:
                done, _ = movie_set_is_complete(out, stem, opts.params())
            if done:
                return {**base, "status": "skipped", "note": "complete output set already there (--resume)"}
        pixel_size, px_note = _pixel_size(path, opts)
        if opts.reference_area is not None and pixel_size is None:
            raise InputError(f"--reference-area is in µm² and needs a pixel size, but {px_note}; pass --pixel-size",
                             path=path)
        lib = None
        if opts.infer:
            lib = library if library is not None else library_for(opts)
        probe = probe_axes(path, axes=opts.axes) if frame_files is None else {"n_frames": len(frame_files)}
        if opts.timelapse or probe["n_frames"] > 1:
            from cvtinfer.timelapse import analyze_movie
            from cvtinfer.timelapse.output import save_movie

            movie = analyze_movie(frame_files or path, opts=opts, library=lib, pixel_size=pixel_size)
            written = save_movie(movie, out, stem=stem, params=opts.params(), plot=opts.plot) if out else {}
            summary = {**base, **movie.summary(), "status": "ok", "written": {k: os.fspath(v) for k, v in written.items()},
                       "pixel_size_note": px_note}
            if keep_result:
                summary["result"] = movie
            return summary
        kw = dict(kind=opts.kind, channel=opts.channel, project=opts.project, pixel_size=pixel_size,
                  cell_diameter=opts.cell_diameter, reference_area=opts.reference_area, library=lib,
                  infer=lib is not None)
        if opts.axes is not None:
            res = _analyze_with_axes(path, opts, kw)
        else:
            res = pipeline.analyze(path, **kw)
        written = {}
        if out is not None:
            from cvtinfer.io.results import save_analysis

            written = save_analysis(res, out, stem=stem, plot=opts.plot, rois=opts.rois, params=opts.params(),
                                    library=lib)
        summary = {**base, **summarize(res), "status": "ok", "pixel_size_note": px_note,
                   "written": {k: os.fspath(v) for k, v in written.items()}}
        if keep_result:
            summary["result"] = res
        return summary
    except KeyboardInterrupt:
        raise
    except Exception as exc:  # noqa: BLE001 - a batch goes on past any bad file
        if os.environ.get("CVTINFER_DEBUG"):
            raise
        return {**base, "error": _one_line(path, exc)}


def _analyze_with_axes(path: str, opts: AnalyzeOptions, kw: dict) -> Any:
    """``analyze`` of a file whose axes the user named (read here, then analysed as an array)."""
    import cvtinfer.pipeline as pipeline
    from cvtinfer.io.images import read_image

    img = read_image(path, kind=opts.kind, channel=opts.channel, project=opts.project, axes=opts.axes)
    res = pipeline.analyze(img.data, **dict(kw, kind=img.kind, channel=None, project="max"))
    info = {**img.info, **{k: v for k, v in res.info.items() if k not in img.info}, "file": path}
    return dataclasses.replace(res, input=path, kind_reason=img.reason, info=info)


def summarize(res: Any) -> dict:
    """The numbers of one analysis that a batch table shows (plain, picklable)."""
    import numpy as np

    obs = res.observables or {}
    inf = res.inference or {}
    cells = res.cells
    used = int(np.count_nonzero(cells["used"])) if "used" in getattr(cells, "columns", ()) else None
    quality = getattr(res, "quality", None)
    if quality is None and isinstance(res.info, dict):
        quality = res.info.get("quality")
    return {
        "kind": res.kind,
        "kind_reason": res.kind_reason,
        "n_cells": obs.get("n_cells"),
        "n_segmented": int(res.network.n_cells),
        "n_left_out": None if used is None else int(res.network.n_cells) - used,
        "mean_p": obs.get("mean_p"),
        "p6": obs.get("p6"),
        "delta_cvt": obs.get("delta_cvt"),
        "inference": _trim_inference(inf) if inf else None,
        "quality": quality if isinstance(quality, dict) else None,
    }


def _trim_inference(inf: Mapping[str, Any]) -> dict:
    from cvtinfer.inference.model import OPTIONAL_TARGETS

    keep = ("scene", "library", "e", "p0", "p0_eff", *OPTIONAL_TARGETS, "phase", "p_solid", "phase_definition",
            "in_distribution", "why_out_of_distribution", "identifiable", "adequacy", "confident", "e_source")
    return {k: inf[k] for k in keep if k in inf}


def run_tasks(tasks: Sequence[Mapping[str, Any]], opts: AnalyzeOptions, *, workers: int = 1,
              scheduler: Any = None, library: Any = None) -> Iterator[dict]:
    """Yield :func:`analyze_task` summaries as the tasks finish.

    Parameters
    ----------
    tasks : sequence of mapping
        As for :func:`analyze_task`.
    opts : AnalyzeOptions
    workers : int, default 1
        Local worker processes (1: in this process, with ``library`` if given).
    scheduler : str or distributed.Client, optional
        A Dask scheduler address (``tcp://host:port``) or client; overrides ``workers``.
    library : Library, optional
        Used by in-process runs only (workers load their own).

    Raises
    ------
    InputError
        The scheduler cannot be reached, or dask is not installed.
    """
    from functools import partial

    from cvtinfer.calibration.executors import run_jobs
    from cvtinfer.errors import InputError

    if scheduler is None and (workers <= 1 or len(tasks) <= 1):
        for t in tasks:
            yield analyze_task(t, opts, library=library, keep_result=len(tasks) == 1)
        return
    yield from run_jobs([dict(t) for t in tasks], workers, scheduler, partial(analyze_task, opts=opts),
                        error=InputError, key=lambda i, t: f"cvtinfer-analyze-{i}-{t['stem']}")
