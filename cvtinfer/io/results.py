"""Writing an analysis to disk: JSON, per-cell / vertex / edge CSVs, network, labels, overlay.

The files of one analysis are one *set*: they are written into a staging folder and installed
together (:mod:`cvtinfer.io.outputset`), so the set of an image never mixes two runs — not
after an error, a kill or a second run writing the same folder — and the JSON lists the other
files with their SHA-256 so that a complete set can be recognised (``--resume``).

Files, for an input with stem ``<stem>``:

======================  ==========================================================================
``<stem>.json``         ``input, kind, kind_reason, observables, inference, …, outputs, params``
``<stem>_cells.csv``    ``cell, label, n_sides, area, perimeter, shape_index, centroid_x,
                        centroid_y, delta_cvt, border`` (and whatever else the observables add)
``<stem>_vertices.csv`` ``vertex, x, y, n_cells_meeting``
``<stem>_edges.csv``    ``edge, vertex_a, vertex_b, cell_a, cell_b, length`` (``-1``: no cell)
``<stem>_network.npz``  the network file format of ``DESIGN.md``
``<stem>_labels.tif``   ImageJ-compatible label image; pixel values = the ``label`` column
``<stem>_rois.zip``     optional (``rois=True``, needs ``roifile``): ImageJ ROI set of the polygons
``<stem>_overlay.png``  the overlay figure (:mod:`cvtinfer.plots.overlay`)
``<stem>_map.png``      with a library: the tissue on the library's map (``library_map_figure``)
======================  ==========================================================================
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from cvtinfer.io.cell_labels import cell_labels, cells_with_labels, label_image

__all__ = ["OUTPUT_SUFFIXES", "OPTIONAL_SUFFIXES", "to_jsonable", "save_analysis", "output_paths", "cell_labels", "label_image",
           "cells_with_labels", "set_is_complete"]

#: Suffix of every file :func:`save_analysis` writes, appended to the stem.
OUTPUT_SUFFIXES = {
    "json": ".json",
    "cells": "_cells.csv",
    "vertices": "_vertices.csv",
    "edges": "_edges.csv",
    "network": "_network.npz",
    "labels": "_labels.tif",
    "overlay": "_overlay.png",
}
#: Files written only when asked for (``rois=True``).
OPTIONAL_SUFFIXES = {"rois": "_rois.zip", "map": "_map.png"}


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


def output_paths(out_dir: str | os.PathLike, stem: str, *, plot: bool = True, labels: bool = True,
                 rois: bool = False, map_: bool = False) -> dict[str, Path]:
    """The files :func:`save_analysis` writes for ``stem`` in ``out_dir``, by key."""
    out_dir = Path(out_dir)
    skip = {k for k, on in (("overlay", plot), ("labels", labels), ("rois", rois), ("map", map_ and plot)) if not on}
    every = {**OUTPUT_SUFFIXES, **OPTIONAL_SUFFIXES}
    return {k: out_dir / f"{stem}{s}" for k, s in every.items() if k not in skip}


def _write_label_tif(path: Path, image: np.ndarray, pixel_size: float | None) -> None:
    """An ImageJ-readable label TIFF: 16-bit when the IDs fit, else 32-bit float (exact to 2**24),
    else (larger IDs) a plain uint32 TIFF that Fiji reads through Bio-Formats."""
    import tifffile

    top = int(image.max()) if image.size else 0
    kw: dict[str, Any] = {}
    if pixel_size:
        kw["resolution"] = (1.0 / pixel_size, 1.0 / pixel_size)
    if top <= np.iinfo(np.uint16).max:
        tifffile.imwrite(path, image.astype(np.uint16), imagej=True, metadata={"unit": "um"} if pixel_size else {},
                         compression="zlib", **kw)
    elif top < 2**24:
        tifffile.imwrite(path, image.astype(np.float32), imagej=True,
                         metadata={"unit": "um"} if pixel_size else {}, compression="zlib", **kw)
    elif top <= np.iinfo(np.uint32).max:
        tifffile.imwrite(path, image.astype(np.uint32), compression="zlib", **kw)
    else:
        tifffile.imwrite(path, image.astype(np.uint64), compression="zlib", **kw)


def _write_rois(path: Path, net: Any, labels: np.ndarray) -> None:
    """An ImageJ ROI set (zip) with one polygon ROI per cell, named by its label."""
    try:
        import roifile
    except ImportError:
        from cvtinfer.errors import InputError

        raise InputError("writing an ImageJ ROI set needs the roifile package: pip install 'cvtinfer[fiji]'") from None
    rois = []
    for c in range(net.n_cells):
        xy = net.cell_coordinates(c) + 0.5  # ImageJ: pixel (0, 0) spans [0, 1]; ours is centred on 0
        roi = roifile.ImagejRoi.frompoints(xy)
        roi.roitype = roifile.ROI_TYPE.POLYGON
        roi.name = f"cell{c:05d}_label{int(labels[c])}"
        rois.append(roi)
    if path.exists():
        path.unlink()
    roifile.roiwrite(path, rois)


def set_is_complete(out_dir: str | os.PathLike, stem: str, params: Mapping[str, Any] | None = None) -> tuple[bool, str]:
    """Whether ``out_dir`` holds a complete, unmixed output set for ``stem`` (made with ``params``).

    Returns
    -------
    ok : bool
    reason : str
        Why not, when not ok.
    """
    from cvtinfer.io.outputset import verify_set

    path = Path(out_dir) / f"{stem}{OUTPUT_SUFFIXES['json']}"
    ok, why = verify_set(path)
    if ok and params is not None:
        doc = json.loads(path.read_text())
        if doc.get("params") != to_jsonable(dict(params)):
            return False, "made with other options"
    return ok, why


def save_analysis(result: Any, out_dir: str | os.PathLike, *, stem: str | None = None, plot: bool = True,
                  dpi: int = 150, rois: bool = False, params: Mapping[str, Any] | None = None,
                  library: Any = None, show_ids: bool | None = None) -> dict[str, Path]:
    """Write every output file of an analysis as one set, all or nothing.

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
    rois : bool, default False
        Also write an ImageJ ROI set of the cell polygons (``<stem>_rois.zip``; needs ``roifile``).
    params : mapping, optional
        The options the analysis ran with, stored in the JSON (``params``) so that ``--resume``
        redoes an image analysed with other options.
    library : Library, optional
        The library of the inference: with ``plot``, also write ``<stem>_map.png``, the tissue on
        its map (:func:`cvtinfer.plots.overlay.library_map_figure`).
    show_ids : bool, optional
        Write the cells' labels on the overlay (default: up to 300 cells).

    Returns
    -------
    dict of str to pathlib.Path
        The files written, keyed as in :data:`OUTPUT_SUFFIXES`.
    """
    from cvtinfer.io.outputset import commit_set, file_sha256, staging_folder
    from cvtinfer.observables.summary import edge_table, vertex_table

    stem = result.stem if stem is None else stem
    out_dir = Path(out_dir)
    net = result.network
    labels = cell_labels(result)
    lab_img = label_image(result, labels)
    table = getattr(library, "table", None) if result.inference else None
    paths = output_paths(out_dir, stem, plot=plot, labels=lab_img is not None, rois=rois,
                         map_=table is not None and hasattr(table, "columns"))
    all_names = [f"{stem}{s}" for s in {**OUTPUT_SUFFIXES, **OPTIONAL_SUFFIXES}.values()]
    if out_dir.exists() and not out_dir.is_dir():
        raise NotADirectoryError(20, "is not a folder", os.fspath(out_dir))
    for p in paths.values():
        if p.is_dir():  # say so about the target, not about the staging folder
            raise IsADirectoryError(21, "is a directory, not a file", os.fspath(p))
    with staging_folder(out_dir, stem) as stage:
        tmp = {k: stage / p.name for k, p in paths.items()}
        cells = cells_with_labels(result)
        cells.to_csv(tmp["cells"], index=False)
        vertex_table(net).to_csv(tmp["vertices"], index=False)
        edge_table(net).to_csv(tmp["edges"], index=False)
        net.save(tmp["network"])
        if "labels" in tmp:
            _write_label_tif(tmp["labels"], lab_img, _pixel_size(result))
        if "rois" in tmp:
            _write_rois(tmp["rois"], net, labels)
        if plot:
            from cvtinfer.plots.overlay import library_map_figure, overlay_for_result

            fig = overlay_for_result(result, show_ids=show_ids)
            fig.savefig(tmp["overlay"], dpi=dpi, format="png", bbox_inches="tight", pad_inches=0.08)
            if "map" in tmp:
                library_map_figure(result.observables, result.inference, table,
                                   title=f"{Path(result.input).name} on library {result.inference.get('library', '')}"
                                   ).savefig(tmp["map"], dpi=dpi, format="png", bbox_inches="tight")
        doc = result.to_dict()
        quality = getattr(result, "quality", None)  # the segmentation's plausibility, when checked
        if quality is not None and "quality" not in doc:
            doc["quality"] = quality
        doc["outputs"] = {k: {"file": p.name, "sha256": file_sha256(p)} for k, p in tmp.items() if k != "json"}
        if params is not None:
            doc["params"] = dict(params)
        tmp["json"].write_text(json.dumps(to_jsonable(doc), indent=2, allow_nan=False) + "\n")
        commit_set(stage, out_dir, [p.name for p in paths.values()],
                   stale=[n for n in all_names if n not in {p.name for p in paths.values()}],
                   last=paths["json"].name)
    return paths


def _pixel_size(result: Any) -> float | None:
    info = result.info if isinstance(result.info, dict) else {}
    v = info.get("pixel_size_um")
    if v is None and isinstance(info.get("pixel_size"), dict):
        v = info["pixel_size"].get("um")
    try:
        return float(v) if v is not None and float(v) > 0 else None
    except (TypeError, ValueError):
        return None
