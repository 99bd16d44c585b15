"""Writing an analysis to disk: JSON, per-cell / vertex / edge CSVs, network npz, overlay PNG.

Every file of one analysis is first written under a temporary name next to its destination
and renamed only once *all* of them have been written (:func:`cvtinfer.io.atomic.atomic_path`
nested in one :class:`contextlib.ExitStack`), so a failure part-way leaves neither partial
files nor a half-written set behind, and earlier results under the same names stay intact.

Files, for an input with stem ``<stem>``:

======================  ==========================================================================
``<stem>.json``         ``input, kind, kind_reason, observables, inference`` (see ``DESIGN.md``)
``<stem>_cells.csv``    ``cell, n_sides, area, perimeter, shape_index, centroid_x, centroid_y,
                        delta_cvt, border`` (and whatever else the observables add)
``<stem>_vertices.csv`` ``vertex, x, y, n_cells_meeting``
``<stem>_edges.csv``    ``edge, vertex_a, vertex_b, cell_a, cell_b, length`` (``-1``: no cell)
``<stem>_network.npz``  the network file format of ``DESIGN.md``
``<stem>_overlay.png``  the overlay figure (:mod:`cvtinfer.plots.overlay`)
======================  ==========================================================================
"""

from __future__ import annotations

import contextlib
import json
import math
import os
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from cvtinfer.io.atomic import atomic_path

__all__ = ["OUTPUT_SUFFIXES", "to_jsonable", "save_analysis", "output_paths"]

#: Suffix of every file :func:`save_analysis` writes, appended to the stem.
OUTPUT_SUFFIXES = {
    "json": ".json",
    "cells": "_cells.csv",
    "vertices": "_vertices.csv",
    "edges": "_edges.csv",
    "network": "_network.npz",
    "overlay": "_overlay.png",
}


def to_jsonable(obj: Any) -> Any:
    """Plain-Python copy of ``obj`` for strict JSON: numpy scalars and arrays unwrapped,
    non-finite floats as ``None``, paths as strings.

    Examples
    --------
    >>> import numpy as np
    >>> to_jsonable({"a": np.float64(1.5), "b": [np.nan, np.int32(2)], "c": np.array([1, 2])})
    {'a': 1.5, 'b': [None, 2], 'c': [1, 2]}
    """
    if isinstance(obj, Mapping):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer, int)):
        return int(obj)
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    if obj is None or isinstance(obj, str):
        return obj
    return str(obj)


def output_paths(out_dir: str | os.PathLike, stem: str, *, plot: bool = True) -> dict[str, Path]:
    """The files :func:`save_analysis` writes for ``stem`` in ``out_dir``, by key."""
    out_dir = Path(out_dir)
    return {k: out_dir / f"{stem}{s}" for k, s in OUTPUT_SUFFIXES.items() if plot or k != "overlay"}


def save_analysis(result: Any, out_dir: str | os.PathLike, *, stem: str | None = None, plot: bool = True, dpi: int = 150) -> dict[str, Path]:
    """Write every output file of an analysis, all or nothing.

    Parameters
    ----------
    result : AnalysisResult
        What :func:`cvtinfer.analyze` returned.
    out_dir : str or os.PathLike
        Folder (created if missing).
    stem : str, optional
        File stem; defaults to ``result.stem``.
    plot : bool, default True
        Also render and write the overlay PNG (the slowest part).
    dpi : int, default 150
        Resolution of the overlay.

    Returns
    -------
    dict of str to pathlib.Path
        The files written, keyed as in :data:`OUTPUT_SUFFIXES`.
    """
    from cvtinfer.observables.summary import edge_table, vertex_table

    stem = result.stem if stem is None else stem
    paths = output_paths(out_dir, stem, plot=plot)
    net = result.network
    cells = result.cells
    with contextlib.ExitStack() as stack:
        tmp = {k: stack.enter_context(atomic_path(p)) for k, p in paths.items()}
        tmp["json"].write_text(json.dumps(to_jsonable(result.to_dict()), indent=2, allow_nan=False) + "\n")
        cells.to_csv(tmp["cells"], index=False)
        vertex_table(net).to_csv(tmp["vertices"], index=False)
        edge_table(net).to_csv(tmp["edges"], index=False)
        net.save(tmp["network"])
        if plot:
            fig = result.plot()
            fig.savefig(tmp["overlay"], dpi=dpi, format="png", bbox_inches="tight", pad_inches=0.08)
    return paths
