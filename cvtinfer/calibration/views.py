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

    An image view whose rendering cannot be segmented into cells (an extreme draw of the
    microscope: tiny cells at low SNR) gives no row; the others are kept.
    """
    from cvtinfer.errors import CvtinferError
    from cvtinfer.observables.summary import measure

    rows = []
    for i, v in enumerate(views):
        if v.exact:
            obs = measure(net)
            settings = {"cell_diameter_px": 0.0, "snr": math.inf}
        else:
            from cvtinfer.front.measurement import measure_image
            from cvtinfer.front.render import render_network

            settings = v.settings()
            rendered = render_network(net, **settings, seed=(measure_seed + i) % (2**63))
            try:
                obs = measure_image(rendered.image, kind="raw").observables
            except CvtinferError:
                continue
        row = {"view": v.name, **settings}
        row.update({k: _plain(val) for k, val in obs.items()})
        rows.append(row)
    return rows


def _plain(v):
    if isinstance(v, (np.floating, np.integer, np.bool_)):
        return v.item()
    return v
