"""How a simulated tissue is measured: as the exact network or as rendered, segmented micrographs."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

__all__ = ["View", "DEFAULT_VIEWS", "measure_views"]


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
    extra : tuple of (str, float or str)
        Further keyword arguments of :func:`cvtinfer.front.render.render_network`
        (``illumination``, ``background``, ``intensity_cv``, ``junction_curvature``, ``noise`` ...),
        as sorted pairs.
    """

    name: str
    cell_diameter_px: float = 24.0
    snr: float = 10.0
    blur_px: float = 1.0
    junction_width_px: float = 1.5
    extra: tuple = ()

    def __post_init__(self):
        object.__setattr__(self, "extra", tuple(sorted((str(k), v if isinstance(v, str) else float(v))
                                                       for k, v in self.extra)))

    def settings(self) -> dict:
        """The render settings of an image view (the row's microscope columns)."""
        return {"cell_diameter_px": self.cell_diameter_px, "snr": self.snr, "blur_px": self.blur_px,
                "junction_width_px": self.junction_width_px, **dict(self.extra)}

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


def measure_views(net, views: Sequence[View], measure_seed: int) -> list[dict]:
    """Observables of one tissue in every view; image views go through the front end like a user's image.

    Every image view gives two rows from one rendering: the raw micrograph segmented
    (``input = "raw"``) and its exact label image (``input = "labels"``, what a user's label
    image or hand segmentation is); the exact network gives ``input = "network"``. A view's
    ``field`` (in ``extra``) images that fraction of the periodic box's area, a window at a
    random place, so that libraries see fields of view with fewer cells. An image view whose
    rendering cannot be segmented into cells (an extreme draw of the microscope: tiny cells at
    low SNR) gives no raw row; the labels row is kept. Images are measured by
    :func:`cvtinfer.front.measurement.image_observables` (what ``measure_image`` reports, without
    the per-cell table a library row does not keep).
    """
    from cvtinfer.errors import CvtinferError
    from cvtinfer.observables.summary import measure

    rows = []
    for i, v in enumerate(views):
        if v.exact:
            settings = {"cell_diameter_px": 0.0, "snr": math.inf}
            rows.append(_row(v.name, "network", settings, measure(net)))
            continue
        from cvtinfer.front.measurement import image_observables
        from cvtinfer.front.render import render_network

        settings = v.settings()
        seed = (measure_seed + i) % (2**63)
        render = {k: x for k, x in settings.items() if k != "field"}
        window = field_window(net, float(settings["field"]), seed) if "field" in settings else None
        rendered = render_network(net, **render, seed=seed, window=window)
        for kind, image in (("raw", rendered.image), ("labels", rendered.labels)):
            try:
                obs = image_observables(image, kind=kind)
            except CvtinferError:
                continue
            rows.append(_row(v.name, kind, settings, obs))
    return rows


def field_window(net, field: float, seed: int) -> tuple[float, float, float, float]:
    """A window holding ``field`` of a periodic network's box area, at a place drawn from ``seed``.

    The window has the box's aspect ratio; periodic networks are drawn as a seamless crop of
    their tiling, so any place is as good as any other.
    """
    if not 0.0 < field <= 1.0:
        raise ValueError(f"field must be in (0, 1], got {field!r}")
    box = np.asarray(net.box, dtype=float)
    lx, ly = float(box[0]), float(box[1])
    w, h = lx * math.sqrt(field), ly * math.sqrt(field)
    x0, y0 = np.random.default_rng([int(seed), 7]).random(2) * (lx, ly)
    return (float(x0), float(y0), float(x0 + w), float(y0 + h))


def _row(name: str, kind: str, settings: dict, obs: dict) -> dict:
    row = {"view": name, "input": kind, **settings}
    row.update({k: _plain(val) for k, val in obs.items()})
    return row


def _plain(v):
    if isinstance(v, (np.floating, np.integer, np.bool_)):
        return v.item()
    return v
