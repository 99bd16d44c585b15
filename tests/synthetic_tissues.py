"""Exactly known test tissues for the front end (private; tests and benchmarks use it).

A centroidal-ish Voronoi tessellation of random seeds is rasterised by nearest-seed
assignment of pixel centres, so the exact polygons are the Voronoi cells of the seeds
(pixel (r, c) centre at x = c, y = r). Independent of :mod:`cvtinfer.front.render`, which is
owned elsewhere; this module only needs numpy/scipy.
"""

from __future__ import annotations

import numpy as np

__all__ = ["voronoi_tissue", "exact_voronoi_polygons", "boundary_mask", "simple_render"]


def voronoi_tissue(n_cells: int, shape: tuple[int, int], *, seed: int = 0, lloyd: int = 5
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Seeds and nearest-seed label image (labels 1..n) of a Lloyd-relaxed Voronoi tissue.

    Parameters
    ----------
    n_cells : int
    shape : (H, W)
    seed : int
        Seed of the ``numpy.random.Generator``.
    lloyd : int
        Lloyd iterations on the pixel grid (more = more regular, closer to a CVT).

    Returns
    -------
    seeds : (n, 2) float (x, y)
    labels : (H, W) int32, label ``i + 1`` = cell of ``seeds[i]``
    """
    from scipy.spatial import cKDTree

    h, w = shape
    rng = np.random.default_rng(seed)
    pts = rng.uniform([0, 0], [w, h], (n_cells, 2))
    yy, xx = np.mgrid[0:h, 0:w]
    q = np.stack([xx.ravel(), yy.ravel()], 1).astype(np.float64)
    for _ in range(lloyd):
        _, lab = cKDTree(pts).query(q)
        cnt = np.bincount(lab, minlength=n_cells)
        ok = cnt > 0
        pts[ok] = np.stack([np.bincount(lab, q[:, 0], n_cells)[ok] / cnt[ok],
                            np.bincount(lab, q[:, 1], n_cells)[ok] / cnt[ok]], 1)
    _, lab = cKDTree(pts).query(q)
    return pts, (lab.reshape(h, w) + 1).astype(np.int32)


def exact_voronoi_polygons(seeds: np.ndarray, shape: tuple[int, int], margin: float = 1.0
                           ) -> dict[int, np.ndarray]:
    """Exact Voronoi polygons (x, y) of the seeds whose cells lie inside the image.

    Parameters
    ----------
    seeds : (n, 2)
    shape : (H, W)
    margin : float
        Cells with a vertex closer than this to the image edge are left out.

    Returns
    -------
    dict
        label (``i + 1``) -> (k, 2) counter-clockwise polygon.
    """
    from scipy.spatial import Voronoi

    h, w = shape
    vor = Voronoi(seeds)
    out = {}
    for i, reg in enumerate(vor.point_region):
        verts = vor.regions[reg]
        if not verts or -1 in verts:
            continue
        poly = vor.vertices[verts]
        if (poly[:, 0].min() < -0.5 + margin or poly[:, 1].min() < -0.5 + margin
                or poly[:, 0].max() > w - 0.5 - margin or poly[:, 1].max() > h - 0.5 - margin):
            continue
        x, y = poly[:, 0], poly[:, 1]
        if 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) < 0:
            poly = poly[::-1]
        out[i + 1] = poly
    return out


def boundary_mask(labels: np.ndarray) -> np.ndarray:
    """True on pixels with a 4-neighbour of another label (a 2-px-wide boundary band)."""
    b = np.zeros(labels.shape, dtype=bool)
    dh = labels[:, 1:] != labels[:, :-1]
    dv = labels[1:, :] != labels[:-1, :]
    b[:, 1:] |= dh
    b[:, :-1] |= dh
    b[1:, :] |= dv
    b[:-1, :] |= dv
    return b


def simple_render(labels: np.ndarray, *, blur: float = 1.0, snr: float = 10.0, seed: int = 0,
                  illumination: float = 0.3) -> np.ndarray:
    """A crude junction micrograph of a label image: boundary band, blur, shading, noise."""
    import cv2

    img = boundary_mask(labels).astype(np.float32)
    if blur > 0:
        img = cv2.GaussianBlur(img, (0, 0), blur)
    img /= max(float(img.max()), 1e-6)
    h, w = labels.shape
    yy, xx = np.mgrid[0:h, 0:w]
    img *= (1.0 - illumination + illumination * np.sin(np.pi * xx / w) * np.cos(0.5 * np.pi * yy / h)).astype(
        np.float32)
    rng = np.random.default_rng(seed)
    img += rng.normal(0.0, 1.0 / snr, img.shape).astype(np.float32)
    return img.astype(np.float32)
