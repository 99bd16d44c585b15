"""The front end as one step: an image (or network file) to its polygon network and observables.

::

    file ──read_image──► raw stain | label image | skeleton   (cvtinfer.io.images)
         ──segment────► label image, 0 = junction/background     (cvtinfer.front.segmentation)
         ──network_from_labels──► open Network in pixels, border cells flagged
         ──measure / cell_table──► observables, per-cell table

A network ``.npz`` (the format of ``DESIGN.md``) skips the image steps; its kind is
``"network"``. No calibration library is involved: :func:`cvtinfer.pipeline.analyze` adds the
inference, and library building (:mod:`cvtinfer.calibration`) measures its rendered tissues here.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cvtinfer.errors import CvtinferError, InputError, NetworkError
from cvtinfer.geometry.network import Network

__all__ = ["Measurement", "measure_image", "image_observables", "KINDS"]

#: Values of ``kind`` that :func:`measure_image` accepts.
KINDS = ("auto", "raw", "labels", "skeleton", "network")


@dataclass(frozen=True, eq=False)
class Measurement:
    """What the front end found for one input.

    Attributes
    ----------
    input : str
        The file analysed (``"<array>"`` for in-memory input).
    kind : {"raw", "labels", "skeleton", "network"}
        What the input was taken to be.
    kind_reason : str
        Why (auto-detection's reason, or "given").
    observables : dict
        Tissue-level observables of :func:`cvtinfer.observables.summary.measure` (border cells left out).
    cells : pandas.DataFrame
        Per-cell table (:func:`cvtinfer.observables.summary.cell_table`), in pixels (and µm with a
        pixel size: ``area_um2``, ``perimeter_um``).
    network : Network
        The polygon network (pixel coordinates for images).
    labels : (H, W) ndarray of int or None
        The label image the network came from (``None`` for network input).
    image : (H, W) ndarray or None
        The plane that was analysed (raw intensities, label image or skeleton mask).
    info : dict
        Reading provenance (dtype, axes, channel, projection, notes) and parameters.
    """

    input: str
    kind: str
    kind_reason: str
    observables: dict
    cells: Any
    network: Network
    labels: np.ndarray | None = None
    image: np.ndarray | None = None
    info: dict = field(default_factory=dict)


def _is_network_file(path: Path) -> bool:
    if path.suffix.lower() != ".npz" or not path.is_file():
        return False
    import zipfile

    try:
        with zipfile.ZipFile(path) as z:
            return "vertices.npy" in z.namelist()
    except (zipfile.BadZipFile, OSError):
        return False


def _with_path(exc: CvtinferError, where: str) -> CvtinferError:
    """The same error, naming the file if it does not yet."""
    if exc.path is not None:
        return exc
    new = type(exc)(exc.message, path=where)
    return new


def measure_image(
    path: str | os.PathLike | np.ndarray | Network,
    *,
    kind: str = "auto",
    channel: int | None = None,
    project: str = "max",
    pixel_size: float | None = None,
    cell_diameter: float | None = None,
) -> Measurement:
    """Segment a junction image and measure its network (the front end, no library).

    Parameters
    ----------
    path : str, os.PathLike, ndarray, ImageInput or Network
        An image file (TIFF, PNG, ``.npy``; label image, skeleton or raw stain), a Tissue
        Analyzer folder, a network ``.npz``, a 2-D array, an image already read
        (:func:`cvtinfer.io.images.read_image`, e.g. one frame of a time-lapse) or a :class:`Network`.
    kind : {"auto", "raw", "labels", "skeleton", "network"}, default "auto"
        What the image shows; ``"auto"`` detects it and says why in ``kind_reason``.
    channel : int, optional
        Junction channel of a multi-channel image (default: detected).
    project : {"max", "mean", "none"}, default "max"
        How to reduce a z-stack to one plane.
    pixel_size : float, optional
        µm per pixel; adds µm columns to the cell table. Default: the file's metadata
        (OME-XML or ImageJ, placeholders refused); ``info["pixel_size_source"]`` says which.
    cell_diameter : float, optional
        Typical cell diameter in pixels, the one segmentation knob most users need.

    Returns
    -------
    Measurement

    Raises
    ------
    InputError
        Unreadable or degenerate input (the message starts with the file name).

    Examples
    --------
    >>> from cvtinfer.front.render import render_network, voronoi_network
    >>> r = render_network(voronoi_network(64, seed=1, lloyd=20), cell_diameter_px=20, seed=0)
    >>> res = measure_image(r.network)
    >>> res.kind, res.observables["n_cells"] == int((~r.network.border).sum())
    ('network', True)
    """
    if kind not in KINDS:
        raise InputError(f"unknown kind {kind!r}; expected one of {', '.join(KINDS)}")
    for name, value in (("pixel_size", pixel_size), ("cell_diameter", cell_diameter)):
        if value is not None and not (np.isfinite(float(value)) and float(value) > 0):
            raise InputError(f"{name} must be a positive number, got {value!r}")

    from cvtinfer.io.images import ImageInput

    info: dict[str, Any] = {}
    image = labels = None
    if isinstance(path, ImageInput):
        img = path
        where = os.fspath(img.path) if img.path is not None else "<array>"
        kind_out, reason, image, info = img.kind, img.reason, img.data, dict(img.info)
        net, labels = _network_from_image(img, where, cell_diameter, info)
    elif isinstance(path, Network):
        where, net, kind_out, reason = "<network>", path, "network", "given a Network"
    elif isinstance(path, np.ndarray):
        where = "<array>"
        img = ImageInput.from_array(path, kind="auto" if kind in ("auto", "network") else kind)
        kind_out, reason, image, info = img.kind, img.reason, img.data, dict(img.info)
        net, labels = _network_from_image(img, where, cell_diameter, info)
    else:
        p = Path(path)
        where = os.fspath(p)
        if kind == "network" or (kind == "auto" and _is_network_file(p)):
            from cvtinfer.geometry.network import load_network

            net = load_network(p)
            kind_out, reason = "network", "a network .npz file (vertices, cell_vertices, cell_offsets)"
        else:
            from cvtinfer.io.images import read_image

            img = read_image(p, kind=kind, channel=channel, project=project)
            if img.path is not None:
                info["file"] = os.fspath(img.path)
            kind_out, reason, image = img.kind, img.reason or ("given" if kind != "auto" else ""), img.data
            info.update(img.info)
            net, labels = _network_from_image(img, where, cell_diameter, info)

    pixel_size = _pixel_size(pixel_size, info)
    if pixel_size is not None:
        info["pixel_size_um"] = float(pixel_size)
        if not isinstance(path, Network):  # never edit a caller's network
            net.meta.setdefault("pixel_size_um", float(pixel_size))
    if cell_diameter is not None:
        info["cell_diameter_px"] = float(cell_diameter)

    observables, cells = _observables(net, where, table=True)
    if pixel_size is not None and "area" in cells:
        cells["area_um2"] = cells["area"] * float(pixel_size) ** 2
        cells["perimeter_um"] = cells["perimeter"] * float(pixel_size)

    m = Measurement(input=where, kind=kind_out, kind_reason=reason, observables=observables, cells=cells,
                    network=net, labels=labels, image=image, info=info)
    from cvtinfer.io.cell_labels import cell_labels

    cells.insert(1, "label", cell_labels(m))  # the user's own label IDs for a label image
    return m


def image_observables(image: np.ndarray, *, kind: str) -> dict:
    """The observables :func:`measure_image` reports for an in-memory image, without the per-cell table.

    What library building measures every rendered view with (:mod:`cvtinfer.calibration.views`):
    the same segmentation, network and observables (``mean_area`` included), minus the cell
    table, the label IDs and the reading provenance that only a user's result needs.

    Parameters
    ----------
    image : (H, W) ndarray
        A raw stain, label image or skeleton.
    kind : {"raw", "labels", "skeleton"}
        What it is (no auto-detection).

    Returns
    -------
    dict

    Raises
    ------
    InputError
        As :func:`measure_image`: the image does not segment into a network with a complete cell.
    """
    from cvtinfer.io.images import ImageInput

    if kind not in ("raw", "labels", "skeleton"):
        raise InputError(f"image_observables needs kind raw, labels or skeleton, got {kind!r}")
    img = ImageInput.from_array(image, kind=kind)
    net, _ = _network_from_image(img, "<array>", None, dict(img.info))
    return _observables(net, "<array>", table=False)[0]


def _observables(net: Network, where: str, *, table: bool):
    """The network's observables (with ``mean_area``: the mean area, px² or network units, of the
    cells in the statistics, what ``--reference-area`` compares with) and, with ``table``, its
    cell table; a network without a complete cell is refused."""
    from cvtinfer.observables.summary import measure_network

    try:
        observables, cells = measure_network(net, table=table, mean_area=True)
    except CvtinferError as exc:
        raise _with_path(exc, where) from None
    if int(observables.get("n_cells", 0) or 0) == 0:
        raise InputError(f"no complete cell to measure ({net.n_cells} segmented, all cut by the image edge or "
                         "touching background); check --kind and --cell-diameter", path=where)
    return dict(observables), cells


def _pixel_size(given: float | None, info: dict) -> float | None:
    """The pixel size to use: the caller's, else the file's metadata (recorded in ``info``)."""
    if given is not None:
        info["pixel_size_source"] = "given"
        return float(given)
    found = info.get("pixel_size")
    if isinstance(found, dict) and found.get("um") is not None:
        info["pixel_size_source"] = found.get("source")
        return float(found["um"])
    if isinstance(found, dict) and found.get("note"):
        info["pixel_size_source"] = f"none ({found['note']})"
    return None


def _network_from_image(img: Any, where: str, cell_diameter: float | None, info: dict):
    """Labels and network of one image (an :class:`~cvtinfer.io.images.ImageInput`)."""
    from cvtinfer.front.labels import network_from_labels
    from cvtinfer.front.segmentation import segment

    try:
        labels, seg_info = segment(img, cell_diameter=cell_diameter, return_info=True)
        info["segmentation"] = dict(seg_info)
        # The segmenter says how far from a vertex its boundaries are unreliable (ridge blur).
        excl = seg_info.get("vertex_exclusion")
        net = network_from_labels(labels, path=where, **({} if excl is None else {"vertex_exclusion": excl}))
        net.edge_cells  # builds (and so checks) the edge topology here, where the cause is known
        if img.kind == "raw" and seg_info.get("ridge_sigma"):
            # vertices fitted in the stain itself: half the vertex error of the labels' corners
            # at 20 px cells, and most of the Δ_CVT floor of small cells (docs/inputs.md)
            from cvtinfer.front.vertices import refine_vertices

            net = refine_vertices(net, img.data, line_sigma=float(seg_info["ridge_sigma"]))
    except NetworkError as exc:
        # The regions did not form a tiling of polygons: most often the wrong --kind was forced.
        raise InputError(f"its {img.kind} do not form a network of cells ({exc.message}); "
                         f"check --kind (the image was read as {img.kind})", path=where) from None
    except CvtinferError as exc:
        raise _with_path(exc, where) from None
    return net, labels
