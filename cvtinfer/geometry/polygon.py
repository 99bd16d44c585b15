"""Exact geometry of ragged polygon arrays: unwrapping, second moments, simplicity.

Polygons are stored the way :class:`cvtinfer.geometry.network.Network` stores cells: one array of
vertex coordinates, concatenated cell after cell, and ``offsets`` (C+1,) marking where each
cell starts. Every function here takes coordinates that are already *unwrapped* (each cell
in one periodic image, see :func:`ring_coordinates`), so periodicity never appears below.

All formulas are exact for simple polygons (Green's theorem); nothing is sampled.

Examples
--------
>>> import numpy as np
>>> from cvtinfer.geometry.polygon import polygon_moments, polygon_is_simple
>>> square = np.array([[0., 0.], [1., 0.], [1., 1.], [0., 1.]])
>>> area, centroid, polar = polygon_moments(square, np.array([0, 4]))
>>> float(area[0]), centroid[0].tolist(), round(float(polar[0]), 12)   # J = (1 + 1) / 12
(1.0, [0.5, 0.5], 0.166666666667)
>>> bowtie = np.array([[0., 0.], [1., 1.], [1., 0.], [0., 1.]])
>>> polygon_is_simple(np.concatenate([square, bowtie]), np.array([0, 4, 8])).tolist()
[True, False]
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["ring_coordinates", "polygon_moments", "polygon_inertia", "polygon_perimeter", "polygon_is_simple",
           "next_in_ring", "segment_sum"]


def next_in_ring(offsets: np.ndarray) -> np.ndarray:
    """Index of the next vertex of the same polygon (cyclic) for every concatenated vertex.

    Parameters
    ----------
    offsets : (C+1,) ndarray of int
        Polygon ``c`` is entries ``offsets[c]:offsets[c+1]``.

    Returns
    -------
    (M,) ndarray of int
    """
    offsets = np.asarray(offsets, dtype=np.int64)
    idx = np.arange(1, offsets[-1] + 1, dtype=np.int64)
    idx[offsets[1:] - 1] = offsets[:-1]
    return idx


def ring_coordinates(net: Any) -> np.ndarray:
    """Cell vertex coordinates of a network, unwrapped, relative to each cell's first vertex.

    Parameters
    ----------
    net : cvtinfer.geometry.network.Network
        Consecutive vertices of a cell are joined by their minimum-image vector
        (``net.edge_vectors``), so a cell that crosses the periodic box comes out in one piece.

    Returns
    -------
    (M, 2) ndarray of float
        Row ``k`` belongs to the cell entry ``net.cell_vertices[k]``; the first vertex of
        every cell is at the origin. Add ``net.vertices[net.cell_vertices[net.cell_offsets[:-1]]]``
        (repeated per cell) to get absolute coordinates.
    """
    d = np.asarray(net.edge_vectors, dtype=np.float64)
    offsets = np.asarray(net.cell_offsets)
    csum = np.cumsum(d, axis=0)
    start = offsets[:-1]
    before = np.concatenate([np.zeros((1, 2)), csum[:-1]])  # sum of the edges before entry k
    return before - np.repeat(before[start], np.diff(offsets), axis=0)


def segment_sum(values: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Per-polygon sums (non-empty segments). ``reduceat``, not a global cumsum: a cumsum
    difference loses the digits of a tiny cell next to large ones."""
    return np.add.reduceat(values, offsets[:-1], axis=0)


def polygon_moments(coords: np.ndarray, offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Area, centroid and polar second moment about the centroid of every polygon.

    Parameters
    ----------
    coords : (M, 2) ndarray of float
        Unwrapped vertices, polygon after polygon, counter-clockwise.
    offsets : (C+1,) ndarray of int
        Polygon boundaries in ``coords``.

    Returns
    -------
    area : (C,) ndarray
        Signed shoelace area (positive for counter-clockwise loops).
    centroid : (C, 2) ndarray
        Area centroid, in the frame of ``coords`` (NaN where the area is zero).
    polar : (C,) ndarray
        ``J = ∫ |x - centroid|² dA`` (NaN where the area is zero).

    Notes
    -----
    With ``c_k = x_k y_{k+1} - x_{k+1} y_k`` (Green's theorem):
    ``A = ½ Σ c_k``, ``A·x̄ = ⅙ Σ (x_k + x_{k+1}) c_k``,
    ``∫x² = 1/12 Σ (x_k² + x_k x_{k+1} + x_{k+1}²) c_k`` (same for y), and
    ``J = ∫x² + ∫y² − A |x̄|²``. The sums are taken about each polygon's first vertex, which
    keeps them accurate for cells far from the origin. Only meaningful for simple polygons:
    check :func:`polygon_is_simple` first.
    """
    coords = np.asarray(coords, dtype=np.float64)
    offsets = np.asarray(offsets, dtype=np.int64)
    first = np.repeat(coords[offsets[:-1]], np.diff(offsets), axis=0)
    r = coords - first
    rn = r[next_in_ring(offsets)]
    cross = r[:, 0] * rn[:, 1] - rn[:, 0] * r[:, 1]
    area = 0.5 * segment_sum(cross, offsets)
    moment = segment_sum((r + rn) * cross[:, None], offsets) / 6.0
    quad = segment_sum((r * r + r * rn + rn * rn).sum(axis=1) * cross, offsets) / 12.0
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = moment / area[:, None]
        polar = quad - area * (rel * rel).sum(axis=1)
    zero = area == 0
    rel[zero] = np.nan
    polar[zero] = np.nan
    return area, rel + coords[offsets[:-1]], polar


def polygon_inertia(coords: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """(C, 3) area second moments about the centroid, ``(∫x², ∫y², ∫xy)`` with x, y from the centroid.

    Green's theorem with ``c_k = x_k y_{k+1} - x_{k+1} y_k``: ``∫x² = 1/12 Σ (x_k² + x_k x_{k+1}
    + x_{k+1}²) c_k``, ``∫xy = 1/24 Σ (x_k y_{k+1} + 2 x_k y_k + 2 x_{k+1} y_{k+1} + x_{k+1} y_k) c_k``,
    then shifted to the centroid. Their trace is the polar moment of :func:`polygon_moments`; their
    anisotropy is the cell's elongation. NaN where the area is zero.

    Examples
    --------
    >>> import numpy as np
    >>> rect = np.array([[0., 0.], [2., 0.], [2., 1.], [0., 1.]])
    >>> np.round(polygon_inertia(rect, np.array([0, 4]))[0] * 12, 12).tolist()   # (a³b, ab³, 0) / 12
    [8.0, 2.0, 0.0]
    """
    coords = np.asarray(coords, dtype=np.float64)
    offsets = np.asarray(offsets, dtype=np.int64)
    first = np.repeat(coords[offsets[:-1]], np.diff(offsets), axis=0)
    r = coords - first
    rn = r[next_in_ring(offsets)]
    x, y, xn, yn = r[:, 0], r[:, 1], rn[:, 0], rn[:, 1]
    cross = x * yn - xn * y
    area = 0.5 * segment_sum(cross, offsets)
    mx = segment_sum((x + xn) * cross, offsets) / 6.0
    my = segment_sum((y + yn) * cross, offsets) / 6.0
    ixx = segment_sum((x * x + x * xn + xn * xn) * cross, offsets) / 12.0
    iyy = segment_sum((y * y + y * yn + yn * yn) * cross, offsets) / 12.0
    ixy = segment_sum((x * yn + 2 * x * y + 2 * xn * yn + xn * y) * cross, offsets) / 24.0
    with np.errstate(divide="ignore", invalid="ignore"):
        cx, cy = mx / area, my / area
        out = np.stack([ixx - area * cx * cx, iyy - area * cy * cy, ixy - area * cx * cy], axis=1)
    out[area == 0] = np.nan
    return out


def polygon_perimeter(coords: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """(C,) perimeter of every polygon of unwrapped ``coords`` (see :func:`polygon_moments`)."""
    coords = np.asarray(coords, dtype=np.float64)
    offsets = np.asarray(offsets, dtype=np.int64)
    d = coords[next_in_ring(offsets)] - coords
    return segment_sum(np.hypot(d[:, 0], d[:, 1]), offsets)


def _pairs(k: int) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs (i, j), i < j, of non-adjacent edges of a k-gon."""
    i, j = np.triu_indices(k, 2)
    keep = ~((i == 0) & (j == k - 1))
    return i[keep], j[keep]


def polygon_is_simple(coords: np.ndarray, offsets: np.ndarray, *, rtol: float = 1e-12) -> np.ndarray:
    """True for every polygon whose boundary neither crosses nor touches itself.

    Parameters
    ----------
    coords : (M, 2) ndarray of float
        Unwrapped vertices, polygon after polygon (either orientation).
    offsets : (C+1,) ndarray of int
        Polygon boundaries in ``coords``.
    rtol : float, default 1e-12
        Orientation tests closer to zero than ``rtol · d²`` (``d`` the polygon's diameter)
        count as collinear, so touching within round-off counts as touching.

    Returns
    -------
    (C,) ndarray of bool
        False where two non-adjacent edges intersect or touch (crossings, figure-eights,
        pinches, a vertex visited twice), where two consecutive edges fold back onto each
        other (a spike), or where fewer than three distinct vertices remain. Zero-length
        edges are ignored.

    Notes
    -----
    Convex polygons (all turns to the same side, total turning ±2π) are accepted without the
    pairwise test; the others are checked edge pair by edge pair, grouped by vertex count,
    O(k²) per k-gon.
    """
    coords = np.asarray(coords, dtype=np.float64)
    offsets = np.asarray(offsets, dtype=np.int64)
    n = np.diff(offsets)
    lo = np.minimum.reduceat(coords, offsets[:-1], axis=0)
    hi = np.maximum.reduceat(coords, offsets[:-1], axis=0)
    diam2 = ((hi - lo) ** 2).sum(axis=1)
    # Zero-length edges (a vertex repeated in place, e.g. an edge about to T1) are dropped first.
    step = coords[next_in_ring(offsets)] - coords
    keep = (step * step).sum(axis=1) > (rtol * rtol) * np.repeat(diam2, n)
    if not keep.all():
        cell = np.repeat(np.arange(n.size), n)
        left = np.bincount(cell[keep], minlength=n.size)
        ok = left >= 3  # fewer than three distinct vertices left: not simple
        keep &= ok[cell]
        out = np.zeros(n.size, bool)
        out[ok] = polygon_is_simple(coords[keep], np.concatenate([[0], np.cumsum(left[ok])]), rtol=rtol)
        return out
    nxt = next_in_ring(offsets)
    prv = np.empty_like(nxt)
    prv[nxt] = np.arange(nxt.size)
    e = coords[nxt] - coords  # edge leaving each vertex
    ein = e[prv]  # edge entering each vertex
    turn_cross = ein[:, 0] * e[:, 1] - ein[:, 1] * e[:, 0]
    turn_dot = (ein * e).sum(axis=1)
    tol = rtol * np.repeat(diam2, n)
    spike = (np.abs(turn_cross) <= tol) & (turn_dot < 0)
    simple = segment_sum(spike.astype(np.float64), offsets) == 0
    total_turn = segment_sum(np.arctan2(turn_cross, turn_dot), offsets)
    left = segment_sum((turn_cross > tol).astype(np.float64), offsets) == n
    right = segment_sum((turn_cross < -tol).astype(np.float64), offsets) == n
    convex = (left | right) & (np.abs(np.abs(total_turn) - 2 * np.pi) < 1e-6)
    check = np.flatnonzero(simple & ~convex & (n > 3))
    for k in np.unique(n[check]):
        cells = check[n[check] == k]
        base = offsets[cells][:, None] + np.arange(k)
        p = coords[base]  # (m, k, 2)
        q = coords[nxt[base]]
        i, j = _pairs(int(k))
        a, b, c, d = p[:, i], q[:, i], p[:, j], q[:, j]
        t = rtol * diam2[cells][:, None]
        hit = _segments_touch(a, b, c, d, t)
        simple[cells[hit.any(axis=1)]] = False
    return simple


def _orient(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    return (b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1]) - (b[..., 1] - a[..., 1]) * (c[..., 0] - a[..., 0])


def _segments_touch(a, b, c, d, tol) -> np.ndarray:
    """Do closed segments ab and cd share a point? Orientation tests within ``tol`` are 0."""

    def sgn(x):
        return np.where(x > tol, 1, np.where(x < -tol, -1, 0))

    o1, o2 = sgn(_orient(a, b, c)), sgn(_orient(a, b, d))
    o3, o4 = sgn(_orient(c, d, a)), sgn(_orient(c, d, b))
    proper = (o1 * o2 <= 0) & (o3 * o4 <= 0) & ~((o1 == 0) & (o2 == 0))
    # Collinear: the two segments overlap iff their bounding boxes do (projections).
    collinear = (o1 == 0) & (o2 == 0)
    overlap = np.all(
        (np.minimum(a, b) <= np.maximum(c, d) + 1e-300) & (np.minimum(c, d) <= np.maximum(a, b) + 1e-300), axis=-1
    )
    return proper | (collinear & overlap)
