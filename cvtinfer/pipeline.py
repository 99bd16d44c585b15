"""From a junction image (or a network file) to observables and an inference, in one call.

:func:`analyze` is what ``cvtinfer analyze`` runs for each file::

    file ──read_image──► raw stain | label image | skeleton   (cvtinfer.io.images)
         ──segment────► label image, 0 = junction/background     (cvtinfer.front.segmentation)
         ──network_from_labels──► open Network in pixels, border cells flagged
         ──measure / cell_table──► observables, per-cell table
         ──Library.infer──► e, p0, p0_eff, phase (optional)

A network ``.npz`` (the format of ``DESIGN.md``) skips the image steps; its kind is
``"network"``.
"""

from __future__ import annotations

import functools
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cvtinfer.errors import CvtinferError, InputError, NetworkError
from cvtinfer.geometry.network import Network

__all__ = ["AnalysisResult", "analyze", "KINDS"]

#: Values of ``kind`` that :func:`analyze` accepts.
KINDS = ("auto", "raw", "labels", "skeleton", "network")


@dataclass(frozen=True, eq=False)
class AnalysisResult:
    """Everything :func:`analyze` found for one input.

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
    inference : dict or None
        :meth:`cvtinfer.inference.library.Library.infer`'s answer, ``None`` with ``infer=False``.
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
    inference: dict | None
    cells: Any
    network: Network
    labels: np.ndarray | None = None
    image: np.ndarray | None = None
    info: dict = field(default_factory=dict)

    @property
    def stem(self) -> str:
        """Base name of the output files (the input's file name without its suffix)."""
        p = Path(self.input)
        if self.input.startswith("<"):
            return "array"
        return p.name if p.is_dir() else p.stem

    def to_dict(self) -> dict:
        """The analysis as the JSON document of ``DESIGN.md`` (a plain ``dict``)."""
        from cvtinfer import __version__

        return {
            "input": self.input,
            "kind": self.kind,
            "kind_reason": self.kind_reason,
            "observables": dict(self.observables),
            "inference": None if self.inference is None else dict(self.inference),
            "n_cells_segmented": int(self.network.n_cells),
            "n_cells_border": int(np.count_nonzero(self.network.border)),
            "image_info": dict(self.info),
            "version": __version__,
        }

    def to_json(self, indent: int | None = 2) -> str:
        """The analysis as strict JSON text (non-finite numbers become ``null``)."""
        import json

        from cvtinfer.io.results import to_jsonable

        return json.dumps(to_jsonable(self.to_dict()), indent=indent, allow_nan=False)

    def plot(self, *, width_in: float = 8.0):
        """The overlay figure (see :mod:`cvtinfer.plots.overlay`).

        Returns
        -------
        matplotlib.figure.Figure
        """
        from cvtinfer.plots.overlay import overlay_figure

        shape_index = None
        if "shape_index" in getattr(self.cells, "columns", ()):
            shape_index = np.asarray(self.cells["shape_index"], dtype=np.float64)
            if shape_index.shape != (self.network.n_cells,):
                shape_index = None
        image = self.image if self.kind == "raw" else None
        backdrop_labels = self.labels if self.kind != "skeleton" else None
        if self.kind == "skeleton" and self.image is not None:
            image = (~np.asarray(self.image, bool)).astype(np.float32)
        return overlay_figure(
            self.network,
            image=image,
            labels=backdrop_labels,
            shape_index=shape_index,
            observables=self.observables,
            inference=self.inference,
            title=f"{Path(self.input).name}   ({self.kind})",
            width_in=width_in,
        )

    def save(self, out_dir: str | os.PathLike, *, stem: str | None = None, plot: bool = True) -> dict[str, Path]:
        """Write ``<stem>.json``, ``_cells.csv``, ``_vertices.csv``, ``_edges.csv``,
        ``_network.npz`` and ``_overlay.png`` into ``out_dir``, all or nothing.

        Returns
        -------
        dict of str to pathlib.Path
            See :func:`cvtinfer.io.results.save_analysis`.
        """
        from cvtinfer.io.results import save_analysis

        return save_analysis(self, out_dir, stem=stem, plot=plot)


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


def analyze(
    path: str | os.PathLike | np.ndarray | Network,
    *,
    kind: str = "auto",
    scene: str | os.PathLike = "static",
    library: Any = None,
    channel: int | None = None,
    project: str = "max",
    pixel_size: float | None = None,
    cell_diameter: float | None = None,
    reference_area: float | None = None,
    infer: bool = True,
) -> AnalysisResult:
    """Segment a junction image, measure its network and infer stretch and phase.

    Parameters
    ----------
    path : str, os.PathLike, ndarray or Network
        An image file (TIFF, PNG, ``.npy``; label image, skeleton or raw stain), a Tissue
        Analyzer folder, a network ``.npz``, a 2-D array or a :class:`Network`.
    kind : {"auto", "raw", "labels", "skeleton", "network"}, default "auto"
        What the image shows; ``"auto"`` detects it and says why in ``kind_reason``.
    scene : str or os.PathLike, default "static"
        Shipped calibration library by scene name, or a scene file (see ``cvtinfer calibrate``).
    library : str, os.PathLike or Library, optional
        A calibration library file, or an already loaded :class:`~cvtinfer.inference.library.Library`
        (anything with its ``infer`` method); overrides ``scene``.
    channel : int, optional
        Junction channel of a multi-channel image (default: detected).
    project : {"max", "mean", "none"}, default "max"
        How to reduce a z-stack to one plane.
    pixel_size : float, optional
        µm per pixel; adds µm columns to the cell table and, with ``reference_area``,
        lets the inference pin the stretch.
    cell_diameter : float, optional
        Typical cell diameter in pixels, the one segmentation knob most users need.
    reference_area : float, optional
        Mean unstretched cell area in µm² (from a control), passed to the inference.
    infer : bool, default True
        Run the inference (needs a calibration library).

    Returns
    -------
    AnalysisResult

    Raises
    ------
    InputError
        Unreadable or degenerate input (the message starts with the file name).
    LibraryError
        Unknown scene or unreadable library.

    Examples
    --------
    >>> from cvtinfer.front.render import render_network, voronoi_network
    >>> r = render_network(voronoi_network(64, seed=1, lloyd=20), cell_diameter_px=20, seed=0)
    >>> res = analyze(r.network, infer=False)
    >>> res.kind, res.observables["n_cells"] == int((~r.network.border).sum())
    ('network', True)
    """
    if kind not in KINDS:
        raise InputError(f"unknown kind {kind!r}; expected one of {', '.join(KINDS)}")
    for name, value in (("pixel_size", pixel_size), ("cell_diameter", cell_diameter), ("reference_area", reference_area)):
        if value is not None and not (np.isfinite(float(value)) and float(value) > 0):
            raise InputError(f"{name} must be a positive number, got {value!r}")

    info: dict[str, Any] = {}
    image = labels = None
    if isinstance(path, Network):
        where, net, kind_out, reason = "<network>", path, "network", "given a Network"
    elif isinstance(path, np.ndarray):
        where = "<array>"
        from cvtinfer.io.images import ImageInput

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

    if pixel_size is not None:
        info["pixel_size_um"] = float(pixel_size)
        if not isinstance(path, Network):  # never edit a caller's network
            net.meta.setdefault("pixel_size_um", float(pixel_size))
    if cell_diameter is not None:
        info["cell_diameter_px"] = float(cell_diameter)

    from cvtinfer.observables.summary import cell_table, measure

    try:
        observables = dict(measure(net))
        cells = cell_table(net)
    except CvtinferError as exc:
        raise _with_path(exc, where) from None
    if int(observables.get("n_cells", 0) or 0) == 0:
        raise InputError(
            f"no complete cell to measure ({net.n_cells} segmented, all cut by the image edge or touching "
            "background); check --kind and --cell-diameter",
            path=where,
        )
    if pixel_size is not None and "area" in cells:
        cells["area_um2"] = cells["area"] * float(pixel_size) ** 2
        cells["perimeter_um"] = cells["perimeter"] * float(pixel_size)

    if "mean_area" not in observables and "area" in cells:
        # The mean area (px², or network units) of the cells in the statistics: what
        # --reference-area compares with, so `lib.infer(result.observables, ...)` can use it too.
        used = cells["used"].to_numpy(bool) if "used" in cells else ~cells["border"].to_numpy(bool)
        areas = cells["area"].to_numpy(float)[used]
        if np.isfinite(areas).any():
            observables = dict(observables, mean_area=float(np.nanmean(areas)))

    inference = None
    if infer:
        if library is not None and hasattr(library, "infer"):
            lib = library
        else:
            lib = _load_library(library if library is not None else scene)
        inference = dict(lib.infer(observables, reference_area=reference_area, pixel_size=pixel_size))

    return AnalysisResult(
        input=where,
        kind=kind_out,
        kind_reason=reason,
        observables=observables,
        inference=inference,
        cells=cells,
        network=net,
        labels=labels,
        image=image,
        info=info,
    )


def _load_library(source: Any) -> Any:
    """A library by name or path; shipped ones are loaded (and their model fitted) once per
    process, since they cannot change while it runs and a refit costs about a second per call."""
    from cvtinfer.inference.library import Library

    if isinstance(source, str) and source in Library.available():
        return _shipped_library(source)
    return Library.load(source)


@functools.lru_cache(maxsize=None)
def _shipped_library(name: str) -> Any:
    from cvtinfer.inference.library import Library

    return Library.load(name)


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
    except NetworkError as exc:
        # The regions did not form a tiling of polygons: most often the wrong --kind was forced.
        raise InputError(f"its {img.kind} do not form a network of cells ({exc.message}); "
                         f"check --kind (the image was read as {img.kind})", path=where) from None
    except CvtinferError as exc:
        raise _with_path(exc, where) from None
    return net, labels
