"""Is a segmentation a plausible epithelium? A few measured checks, so that noise is not "tissue".

The front end finds cells in anything: a watershed on Gaussian noise returns a tidy network
of ~6-sided "cells" with ⟨p⟩ ≈ 4.2, and the inference then reports a stretch and a phase with
``in_distribution: true``. :func:`assess` looks at what separates a junction network from such
artefacts and says whether the result can be trusted, and why not:

``junction_contrast`` (raw stains only)
    Median intensity on the segmented boundaries minus the median inside the cells, in units
    of the cells' own intensity spread (1.4826 x MAD). A junction stain puts the boundaries on
    bright lines; on noise the watershed follows random ridges only slightly brighter than
    their surroundings.
``frac_3_sided``, ``frac_4fold``, ``mean_sides``
    Topology of the cells used in the statistics: many triangles, many junctions where four or
    more cells meet, or a mean side count far below 6 mean the "cells" are fragments of
    something else (a binary speckle read as a skeleton, a square grid).
``area_cv``
    Spread of cell areas (std / mean).
``border_fraction``
    Fraction of all segmented cells that touch the image edge or background.

The thresholds come from ``benchmarks/plausibility.py`` (results in
``benchmarks/results/plausibility/``), which measures every real image of
``shared/data/real``, rendered library-like tissues and hostile inputs (white, Poisson,
log-normal and blurred noise; float noise of amplitude 10³⁰ and 10³⁰⁰; speckle; grids ...):

=====================  =========  ==========================  ===================================
metric                 flagged    real images / rendered      hostile inputs
=====================  =========  ==========================  ===================================
junction_contrast      < 2.2      5.3 – 24 / 2.4 – 17         0.13 – 1.98 (every noise image)
frac_3_sided           > 0.12     ≤ 0.041 / ≤ 0.011           up to 0.33 (speckle)
frac_4fold             > 0.2      ≤ 0.034 / ≤ 0.092           up to 1 (speckle, grids)
mean_sides             < 5.3      ≥ 5.65 / ≥ 5.62             4.0 – 6.2
area_cv                > 3.0      ≤ 2.19 / ≤ 0.46             ≤ 1.19
border_fraction        > 0.75     ≤ 0.52 / ≤ 0.33             ≤ 0.57
=====================  =========  ==========================  ===================================

Measured there: all 13 real images and all 72 rendered images are plausible; of 112 hostile
inputs, 108 are flagged and the front end refuses the other 4. Rendered images at SNR 3 give a
contrast of 2.4 – 2.7 (the library's views, SNR 6 – 15, give 4.6 – 17); the noise images reach
1.98 at most (blurred Gaussian noise, σ ≈ 1 px), so the margin on that side is small.

Examples
--------
>>> import numpy as np
>>> from cvtinfer.front.measurement import measure_image
>>> from cvtinfer.front.render import render_network, voronoi_network
>>> r = render_network(voronoi_network(64, seed=1, lloyd=20), cell_diameter_px=20, seed=0)
>>> m = measure_image(r.image)
>>> assess(m.network, m.observables, image=m.image, labels=m.labels)["plausible"]
True
>>> noise = np.random.default_rng(0).normal(size=(128, 128))
>>> m = measure_image(noise)
>>> q = assess(m.network, m.observables, image=m.image, labels=m.labels)
>>> q["plausible"], q["reasons"][0].split(" (")[0]
(False, 'junction contrast 0.76 is below 2.2')
"""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

__all__ = ["assess", "THRESHOLDS", "junction_contrast", "MAX_CONTRAST"]

#: Largest junction contrast reported (a noise-free synthetic image has an infinite one).
MAX_CONTRAST = 1000.0

#: metric -> (comparison, threshold): a value on the wrong side of the threshold is implausible.
THRESHOLDS: dict[str, tuple[str, float]] = {
    "junction_contrast": (">=", 2.2),
    "frac_3_sided": ("<=", 0.12),
    "frac_4fold": ("<=", 0.2),
    "mean_sides": (">=", 5.3),
    "area_cv": ("<=", 3.0),
    "border_fraction": ("<=", 0.75),
}

_REASONS = {
    "junction_contrast": "junction contrast {v:.2f} is below {t:g} (the boundaries are not on bright junction "
                         "lines: noise gives < 2, a junction stain at SNR >= 3 more than 2.4)",
    "frac_3_sided": "{v:.0%} of the cells are triangles (more than {t:.0%}; an epithelium has almost none)",
    "frac_4fold": "{v:.0%} of the junctions join four or more cells (more than {t:.0%})",
    "mean_sides": "cells have {v:.2f} sides on average (fewer than {t:g}; an epithelium has close to 6)",
    "area_cv": "cell areas vary by {v:.2f} x their mean (more than {t:g})",
    "border_fraction": "{v:.0%} of the cells touch the image edge or background (more than {t:.0%})",
}


def _boundary_mask(labels: np.ndarray) -> np.ndarray:
    """Pixels with a 4-neighbour of another label."""
    b = np.zeros(labels.shape, dtype=bool)
    d = labels[:, 1:] != labels[:, :-1]
    b[:, 1:] |= d
    b[:, :-1] |= d
    d = labels[1:, :] != labels[:-1, :]
    b[1:, :] |= d
    b[:-1, :] |= d
    return b


def junction_contrast(image: np.ndarray, labels: np.ndarray) -> float:
    """Median boundary intensity minus median cell-interior intensity, in units of the interior spread.

    Parameters
    ----------
    image : (H, W) ndarray of real
        The raw plane that was segmented (bright junctions).
    labels : (H, W) ndarray of int
        Its segmentation (0 = background, left out).

    Returns
    -------
    float
        The contrast, at most :data:`MAX_CONTRAST` (noise-free interiors with brighter
        boundaries reach it); ``nan`` when there are no boundary or no interior pixels.
    """
    from scipy import ndimage as ndi

    img = np.asarray(image, dtype=np.float64)
    labels = np.asarray(labels)
    if img.shape != labels.shape or img.ndim != 2:
        raise ValueError(f"image {img.shape} and labels {labels.shape} must be the same 2-D shape")
    boundary = _boundary_mask(labels)
    fg = labels > 0
    sizes = np.bincount(labels[fg].ravel().astype(np.int64)) if fg.any() else np.zeros(1)
    sizes = sizes[sizes > 0]
    diameter = math.sqrt(float(np.median(sizes))) if sizes.size else 0.0
    depth = max(2.0, diameter / 6.0)  # well inside a cell, away from the blurred junction
    interior = fg & (ndi.distance_transform_cdt(~boundary, metric="chessboard") >= depth)
    finite = np.isfinite(img)
    on, inside = img[boundary & fg & finite], img[interior & finite]
    if on.size == 0 or inside.size == 0:
        return math.nan
    scale = float(np.nanmax(np.abs(img[finite]))) or 1.0  # 1e300-amplitude images stay finite
    on, inside = on / scale, inside / scale
    mid = float(np.median(inside))
    spread = 1.4826 * float(np.median(np.abs(inside - mid)))
    if not spread > 0:
        spread = float(np.std(inside))
    gap = float(np.median(on)) - mid
    if not spread > 0:
        return MAX_CONTRAST if gap > 0 else 0.0
    return float(np.clip(gap / spread, -MAX_CONTRAST, MAX_CONTRAST))


def _plain(v: Any) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


def assess(network: Any, observables: Mapping[str, Any], *, image: np.ndarray | None = None,
           labels: np.ndarray | None = None) -> dict:
    """Whether a segmented network is a plausible epithelium, with the reasons when it is not.

    Parameters
    ----------
    network : Network
        The measured network (border cells flagged).
    observables : mapping
        Its observables (:func:`cvtinfer.observables.summary.measure`).
    image : (H, W) ndarray, optional
        The raw stain that was segmented -- pass it only for raw input (kind ``"raw"``); a
        label image or a skeleton has no junction contrast to measure.
    labels : (H, W) ndarray of int, optional
        The label image of the segmentation (needed with ``image``).

    Returns
    -------
    dict
        ``{"plausible": bool, "reasons": [str, ...], "metrics": {name: float or None}}``;
        ``reasons`` is empty when plausible. Metrics that cannot be computed are ``None``
        and never make a result implausible.
    """
    obs = dict(observables)
    border = np.asarray(network.border, dtype=bool)
    metrics: dict[str, Any] = {
        "n_cells": int(obs.get("n_cells", 0) or 0),
        "frac_3_sided": obs.get("pn_3"),
        "frac_4fold": obs.get("frac_4fold"),
        "mean_sides": obs.get("mean_n"),
        "area_cv": obs.get("area_cv"),
        "border_fraction": float(border.mean()) if border.size else None,
        "junction_contrast": None,
    }
    if image is not None and labels is not None:
        metrics["junction_contrast"] = junction_contrast(image, labels)
    metrics = {k: (None if v is None else (int(v) if k == "n_cells" else _plain(v))) for k, v in metrics.items()}
    reasons = []
    for name, (op, threshold) in THRESHOLDS.items():
        v = metrics.get(name)
        if v is None:
            continue
        ok = v >= threshold if op == ">=" else v <= threshold
        if not ok:
            reasons.append(_REASONS[name].format(v=v, t=threshold))
    return {"plausible": not reasons, "reasons": reasons, "metrics": metrics}
