"""From a junction image (or a network file) to observables and an inference, in one call.

:func:`analyze` is what ``cvtinfer analyze`` runs for each file: the front end
(:func:`cvtinfer.front.measurement.measure_image`: image → labels → network → observables), then
the inference of a calibration library (:meth:`cvtinfer.inference.library.Library.infer`).
"""

from __future__ import annotations

import functools
import os
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from cvtinfer.errors import InputError
from cvtinfer.front.measurement import KINDS, Measurement, measure_image
from cvtinfer.geometry.network import Network

__all__ = ["AnalysisResult", "analyze", "KINDS"]


@dataclass(frozen=True, eq=False)
class AnalysisResult(Measurement):
    """Everything :func:`analyze` found for one input: the front end's
    :class:`~cvtinfer.front.measurement.Measurement` (``input, kind, kind_reason, observables,
    cells, network, labels, image, info``) and:

    Attributes
    ----------
    inference : dict or None
        :meth:`cvtinfer.inference.library.Library.infer`'s answer, ``None`` with ``infer=False``.
    quality : dict or None
        Whether the segmentation is a plausible epithelium
        (:func:`cvtinfer.front.plausibility.assess`: ``plausible``, ``reasons``, ``metrics``).
    """

    inference: dict | None = None
    quality: dict | None = None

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
            "quality": None if self.quality is None else dict(self.quality),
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

    def plot(self, *, width_in: float = 8.0, style: str = "outline", show_ids: bool | None = None):
        """The overlay figure, as written by :meth:`save` (see :mod:`cvtinfer.plots.overlay`).

        Parameters
        ----------
        width_in : float, default 8
        style : {"outline", "fill"}, default "outline"
            Cell outlines over the stain, or cells filled by shape index.
        show_ids : bool, optional
            Write each cell's ``label`` (default: when there are at most 300 cells).

        Returns
        -------
        matplotlib.figure.Figure
        """
        from cvtinfer.plots.overlay import overlay_for_result

        return overlay_for_result(self, width_in=width_in, style=style, show_ids=show_ids)

    def save(self, out_dir: str | os.PathLike, *, stem: str | None = None, plot: bool = True, **options) -> dict[str, Path]:
        """Write ``<stem>.json``, ``_cells.csv``, ``_vertices.csv``, ``_edges.csv``,
        ``_network.npz``, ``_labels.tif`` and ``_overlay.png`` into ``out_dir``, as one set.

        Parameters
        ----------
        out_dir : str or os.PathLike
        stem : str, optional
            Base name of the files (default :attr:`stem`).
        plot : bool, default True
            Also the overlay (and, with ``library=``, the library map).
        **options
            Passed to :func:`cvtinfer.io.results.save_analysis` (``rois``, ``library``, ``show_ids``,
            ``dpi``, ``params``).

        Returns
        -------
        dict of str to pathlib.Path
            See :func:`cvtinfer.io.results.save_analysis`.
        """
        from cvtinfer.io.results import save_analysis

        return save_analysis(self, out_dir, stem=stem, plot=plot, **options)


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
    if reference_area is not None and not (np.isfinite(float(reference_area)) and float(reference_area) > 0):
        raise InputError(f"reference_area must be a positive number, got {reference_area!r}")
    m = measure_image(path, kind=kind, channel=channel, project=project, pixel_size=pixel_size,
                      cell_diameter=cell_diameter)
    from cvtinfer.front.plausibility import assess

    quality = assess(m.network, m.observables, image=m.image if m.kind == "raw" else None, labels=m.labels)
    inference = None
    if infer:
        lib = library if library is not None and hasattr(library, "infer") else load_library(
            library if library is not None else scene)
        px = pixel_size if pixel_size is not None else m.info.get("pixel_size_um")
        inference = dict(lib.infer(m.observables, reference_area=reference_area, pixel_size=px))
        if not quality["plausible"]:
            # not an epithelium the front end can trust: no answer may look backed
            why = "not a plausible epithelium: " + "; ".join(quality["reasons"])
            inference = _not_backed(inference, why, lib)
    return AnalysisResult(**{f.name: getattr(m, f.name) for f in fields(Measurement)}, inference=inference,
                          quality=quality)


def _not_backed(inference: dict, why: str, lib) -> dict:
    """The answer marked out of distribution and not confident, intervals the library's range."""
    out = dict(inference)
    out["in_distribution"] = False
    out["why_out_of_distribution"] = "; ".join(filter(None, [why, out.get("why_out_of_distribution")]))
    if out.get("confident", True):
        out["confident"] = False
        ranges = lib.model().ranges if hasattr(lib, "model") else {}
        for t, (lo, hi) in ranges.items():
            if isinstance(out.get(t), dict) and not (t == "e" and out.get("e_source") == "reference_area"):
                q = dict(out[t])
                q["model_interval"] = [q["low"], q["high"]]
                q["low"], q["high"] = min(lo, q["value"]), max(hi, q["value"])
                out[t] = q
        ident = dict(out.get("identifiable", {}))
        for k in list(ident):
            if k != "note" and not (k == "e" and out.get("e_source") == "reference_area"):
                ident[k] = False
        ident["note"] = f"not backed by the model ({why}): intervals are the library's whole range"
        out["identifiable"] = ident
    return out


def load_library(source: Any, *, build: bool = False, progress: bool = True) -> Any:
    """The library a scene name, scene file or library file stands for.

    Shipped libraries are loaded once per process (they cannot change while it runs); a scene
    TOML is looked up (or, with ``build=True``, built) by :func:`cvtinfer.calibration.on_demand.library_for_scene`.
    """
    from cvtinfer.inference.library import Library

    if isinstance(source, str) and source in Library.available():
        return _shipped_library(source)
    if os.fspath(source).endswith(".toml"):
        found = Library.find_for_scene(source)
        if found is not None:
            return _shipped_library(found.name) if found.name in Library.available() else found
        from cvtinfer.calibration.on_demand import library_for_scene

        return library_for_scene(os.fspath(source), build=build, progress=progress)
    return Library.load(source)


@functools.lru_cache(maxsize=None)
def _shipped_library(name: str) -> Any:
    from cvtinfer.inference.library import Library

    return Library.load(name)
