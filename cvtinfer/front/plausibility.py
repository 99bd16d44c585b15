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
``dark_boundaries``, ``crossed_cells`` (raw stains only; :func:`segmentation_support`)
    Whether the stain supports the segmentation: boundaries drawn on dark pixels (cells split
    where no junction is) and junctions running through cells (cells merged). A tissue of two
    very different cell sizes, segmented with one cell diameter, looks like an ordinary
    epithelium after either mistake.

The thresholds come from ``benchmarks/plausibility.py`` (results in
``benchmarks/results/plausibility/``), which measures every real image of
``shared/data/real``, rendered library-like tissues and hostile inputs (white, Poisson,
log-normal and blurred noise; float noise of amplitude 10³⁰ and 10³⁰⁰; speckle; grids ...):

=====================  =========  ==========================  ===================================
metric                 flagged    real images / rendered      hostile inputs
=====================  =========  ==========================  ===================================
junction_contrast      < 2.2      5.3 – 24 / 2.4 – 17         0.13 – 1.98 (every noise image)
frac_3_sided           > 0.12     ≤ 0.041 / ≤ 0.011           up to 0.24 (speckle)
frac_4fold             > 0.2      ≤ 0.037 / ≤ 0.092           up to 1 (speckle, grids)
mean_sides             < 5.3      ≥ 5.65 / ≥ 5.62             4.0 – 6.2
area_cv                > 3.0      ≤ 2.19 / ≤ 0.46             ≤ 1.51
border_fraction        > 0.75     ≤ 0.52 / ≤ 0.33             ≤ 0.56
dark_boundaries        > 0.08     ≤ 0.045 / ≤ 0.049 (*)       0 – 0.61
crossed_cells          > 0.08     ≤ 0.029 / ≤ 0.076 (*)       0.18 – 1 (4 images; mostly None)
=====================  =========  ==========================  ===================================

(*) except the two raw frames of the Drosophila pupal abdomen (Skeletor), histoblasts among
larval cells, which one cell diameter segments wrongly: dark boundaries 0.25 and junctions
through 16 % of the cells (Frame_1), 9 % (Frame_4); they are flagged. The margins of
``crossed_cells`` are thin on both sides (rendered up to 0.076, Frame_4 0.085): it is a check
that catches gross merging, not a measurement.

Measured there: of the 13 real images, all but those two Skeletor frames are plausible, and all
72 rendered images; of 112 hostile inputs, 106 are flagged and the front end refuses the other 6. Rendered images at SNR 3 give a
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

__all__ = ["assess", "THRESHOLDS", "junction_contrast", "segmentation_support", "MAX_CONTRAST"]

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
    "dark_boundaries": ("<=", 0.08),
    "crossed_cells": ("<=", 0.08),
}

_REASONS = {
    "junction_contrast": "junction contrast {v:.2f} is below {t:g} (the boundaries are not on bright junction "
                         "lines: noise gives < 2, a junction stain at SNR >= 3 more than 2.4)",
    "frac_3_sided": "{v:.0%} of the cells are triangles (more than {t:.0%}; an epithelium has almost none)",
    "frac_4fold": "{v:.0%} of the junctions join four or more cells (more than {t:.0%})",
    "mean_sides": "cells have {v:.2f} sides on average (fewer than {t:g}; an epithelium has close to 6)",
    "area_cv": "cell areas vary by {v:.2f} x their mean (more than {t:g})",
    "border_fraction": "{v:.0%} of the cells touch the image edge or background (more than {t:.0%})",
    "dark_boundaries": "{v:.0%} of the boundaries between cells run where the stain is dark (more than {t:.0%}: "
                       "cells split where no junction is, e.g. cells of very different sizes segmented with one "
                       "cell diameter; give --cell-diameter or a label image)",
    "crossed_cells": "a junction runs through {v:.0%} of the cells (more than {t:.0%}: cells merged across a "
                     "junction, e.g. small cells among large ones; give --cell-diameter or a label image)",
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


def segmentation_support(image: np.ndarray, labels: np.ndarray) -> dict[str, float | None]:
    """Does the stain support the segmentation? Boundaries on dark pixels, junctions inside cells.

    A watershed run with one cell diameter on a tissue of two very different cell sizes splits
    the large cells where no junction is, or merges the small ones across a junction; either
    way the result can look like an ordinary epithelium. Both are measured against the image
    smoothed at the junctions' own width (:func:`cvtinfer.front.segmentation.junction_sigma`),
    on the contrast scale ``c = median(boundary) − median(interior)``:

    ``dark_boundaries``
        Fraction of the pixels on boundaries between two cells (not next to the background) whose
        smoothed intensity is darker than
        ``median(interior) + 0.2 c``. A junction stain puts almost every boundary on a bright
        line (faint junctions included: 0–4 % of boundary pixels on rendered tissues with
        junction brightness varying by up to 65 %), a split cell's boundary on dark cytoplasm.
    ``crossed_cells``
        Fraction of cells (with an interior) of which more than 5 % of the interior pixels,
        deeper than ``max(2, 3 σ_junction, d/6)`` px from the boundary, are, smoothed, brighter than
        ``median(interior) + 0.5 c``: a junction crossing the cell. ``None`` where the junctions
        are too wide for the cells to have such an interior (depth above a quarter of the cell
        diameter ``d``).

    Parameters
    ----------
    image : (H, W) ndarray of real
        The raw junction plane the labels segment; non-finite pixels give ``None`` for both.
    labels : (H, W) ndarray of int
        Cell ids of any size or spacing; 0 and negative ids are background.

    Returns
    -------
    dict
        ``{"dark_boundaries": float or None, "crossed_cells": float or None}``.
    """
    from scipy import ndimage as ndi

    from cvtinfer.front.segmentation import junction_sigma

    none = {"dark_boundaries": None, "crossed_cells": None}
    img = np.asarray(image, dtype=np.float64)
    labels = np.asarray(labels)
    if img.shape != labels.shape or img.ndim != 2 or not np.all(np.isfinite(img)):
        return none
    fg = labels > 0  # 0 and negative labels are background, as in junction_contrast
    if not fg.any():
        return none
    # dense cell ids 1..n (label ids may be sparse or huge)
    ids = np.zeros(labels.shape, dtype=np.int64)
    ids[fg] = np.unique(labels[fg], return_inverse=True)[1].ravel() + 1
    edges = _boundary_mask(ids)
    boundary = edges & fg
    if not fg.all():  # boundaries with the background are not junctions the watershed drew
        boundary &= ~ndi.binary_dilation(~fg)
    sizes = np.bincount(ids[fg])[1:]
    diameter = math.sqrt(float(np.median(sizes)))
    img = img / (float(np.max(np.abs(img))) or 1.0)
    sigma = junction_sigma(img)
    depth = max(2.0, 3.0 * sigma, diameter / 6.0)
    interior = fg & (ndi.distance_transform_edt(~edges) >= depth)
    if not boundary.any() or interior.sum() < 10:
        return none
    # the contrast scale from the raw pixels, the comparisons on the image smoothed at the
    # junctions' width (a junction's centre line, not single noisy pixels)
    smooth = ndi.gaussian_filter(img, sigma)
    mid = float(np.median(img[interior]))
    c = float(np.median(img[boundary])) - mid
    if not c > 0:
        return none
    out: dict[str, float | None] = {"dark_boundaries": float(np.mean(smooth[boundary] < mid + 0.2 * c))}
    if depth > diameter / 4.0:
        out["crossed_cells"] = None
        return out
    n = int(sizes.size) + 1
    n_in = np.bincount(ids.ravel(), weights=interior.ravel(), minlength=n)[1:]
    n_bright = np.bincount(ids.ravel(), weights=(interior & (smooth > mid + 0.5 * c)).ravel(), minlength=n)[1:]
    has = n_in >= 10
    out["crossed_cells"] = float(np.mean(n_bright[has] > 0.05 * n_in[has])) if has.any() else None
    return out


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
        "dark_boundaries": None,
        "crossed_cells": None,
    }
    if image is not None and labels is not None:
        metrics["junction_contrast"] = junction_contrast(image, labels)
        metrics.update(segmentation_support(image, labels))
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
