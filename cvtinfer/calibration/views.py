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


def measure_views(net, views: Sequence[View], measure_seed: int) -> list[dict]:
    """Observables of one tissue in every view; image views go through the front end like a user's image."""
    from cvtinfer.observables.summary import measure

    rows = []
    for i, v in enumerate(views):
        if v.exact:
            obs = measure(net)
        else:
            from cvtinfer.front.measurement import measure_image
            from cvtinfer.front.render import render_network

            rendered = render_network(net, cell_diameter_px=v.cell_diameter_px, junction_width_px=v.junction_width_px,
                                      blur_px=v.blur_px, snr=v.snr, seed=(measure_seed + i) % (2**63))
            obs = measure_image(rendered.image, kind="raw").observables
        row = {"view": v.name, "cell_diameter_px": 0.0 if v.exact else v.cell_diameter_px,
               "snr": math.inf if v.exact else v.snr}
        row.update({k: _plain(val) for k, val in obs.items()})
        rows.append(row)
    return rows


def _plain(v):
    if isinstance(v, (np.floating, np.integer, np.bool_)):
        return v.item()
    return v
