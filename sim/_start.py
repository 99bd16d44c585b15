"""Initial networks: honeycomb and random Voronoi, on a periodic box of area ``n * a0``."""

from __future__ import annotations

import math

import numpy as np

from .errors import SceneError

__all__ = ["honeycomb", "voronoi", "honeycomb_shape"]


def honeycomb_shape(n: int) -> tuple[int, int]:
    """(rows, cols) of the honeycomb for ``n`` cells: an even number of rows, the box as
    nearly square as possible (``sqrt(n) x sqrt(n)`` when ``sqrt(n)`` is an even integer).

    Raises
    ------
    SceneError
        If ``n`` is odd (a periodic honeycomb needs an even number of rows).
    """
    if n < 4 or n % 2:
        raise SceneError(f"a periodic honeycomb needs an even number of cells >= 4, got {n}; "
                         f"use an even n_cells or start='voronoi'")
    best = None
    for rows in range(2, n + 1, 2):
        if n % rows:
            continue
        cols = n // rows
        # box aspect: Lx / Ly = cols * sqrt(3) / (1.5 * rows)
        aspect = cols * math.sqrt(3.0) / (1.5 * rows)
        score = abs(math.log(aspect))
        if best is None or score < best[0] - 1e-12:
            best = (score, rows, cols)
    return best[1], best[2]


def _merge_periodic(points: np.ndarray, box: np.ndarray, tol: float) -> np.ndarray:
    """Label array mapping each point to a representative, merging periodic images < tol."""
    from scipy.spatial import cKDTree

    p = np.mod(points, box)
    p[p >= box] -= np.broadcast_to(box, p.shape)[p >= box]
    tree = cKDTree(p, boxsize=box)
    parent = np.arange(len(p))

    def find(a):
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for a, b in sorted(tree.query_pairs(tol)):
        ra, rb = find(a), find(b)
        if ra != rb:
            parent[max(ra, rb)] = min(ra, rb)
    return np.array([find(a) for a in range(len(p))])


def _assemble(corners: list[np.ndarray], box: np.ndarray, tol: float):
    """Merge the corner lists of all cells into shared vertices; (pos, cells)."""
    flat = np.concatenate(corners)
    rep = _merge_periodic(flat, box, tol)
    uniq, new_index = np.unique(rep, return_inverse=True)
    pos = np.mod(flat[uniq], box)
    pos[pos >= box] -= np.broadcast_to(box, pos.shape)[pos >= box]
    cells = []
    k = 0
    for c in corners:
        cells.append(new_index[k:k + len(c)].astype(np.int64))
        k += len(c)
    return pos, cells


def honeycomb(n: int, a0: float = 1.0):
    """Regular honeycomb of ``n`` hexagons of area ``a0`` (pointy-top, rows offset by half).

    Returns
    -------
    pos : (2n, 2) ndarray of float64
    cells : list of (6,) int64 arrays, counter-clockwise
    box : (2,) ndarray of float64, ``Lx * Ly = n * a0``
    """
    rows, cols = honeycomb_shape(n)
    a = math.sqrt(2.0 * a0 / (3.0 * math.sqrt(3.0)))  # side of the hexagon of area a0
    w = math.sqrt(3.0) * a
    box = np.array([cols * w, rows * 1.5 * a])
    ang = np.pi / 6 + np.arange(6) * np.pi / 3
    hexv = a * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    corners = []
    for r in range(rows):
        for c in range(cols):
            centre = np.array([(c + 0.5 * (r % 2) + 0.25) * w, (r + 0.5) * 1.5 * a])
            corners.append(centre + hexv)
    pos, cells = _assemble(corners, box, 1e-6 * a)
    return pos, cells, box


def voronoi(n: int, rng: np.random.Generator, a0: float = 1.0, *, max_tries: int = 20):
    """Periodic Voronoi tessellation of ``n`` uniform random points in a square box.

    The points are tiled 3 x 3 and tessellated with :class:`scipy.spatial.Voronoi`; the
    central copy's regions become the cells. Degenerate draws (a vertex not 3-fold) are
    redrawn from the same generator.

    Returns
    -------
    pos, cells, box
        As :func:`honeycomb`; the box is ``sqrt(n a0)`` square.
    """
    from scipy.spatial import Voronoi

    L = math.sqrt(n * a0)
    box = np.array([L, L])
    shifts = np.array([(i, j) for i in (-1, 0, 1) for j in (-1, 0, 1)], dtype=float) * L
    for _ in range(max_tries):
        pts = rng.uniform(0.0, L, size=(n, 2))
        tiled = np.concatenate([pts + s for s in shifts])
        vor = Voronoi(tiled)
        centre = 4 * n  # shift (0, 0) is the fifth block
        corners = []
        ok = True
        for k in range(n):
            region = vor.regions[vor.point_region[centre + k]]
            if len(region) < 3 or -1 in region:
                ok = False
                break
            poly = vor.vertices[region]
            x, y = poly[:, 0], poly[:, 1]
            if np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y) < 0:
                poly = poly[::-1]
            corners.append(poly)
        if not ok:
            continue
        pos, cells = _assemble(corners, box, 1e-9 * L)
        counts = np.bincount(np.concatenate(cells), minlength=len(pos))
        if len(pos) == 2 * n and np.all(counts == 3) and all(len(c) >= 3 for c in cells):
            return pos, cells, box
    raise SceneError(f"could not draw a non-degenerate Voronoi start for n_cells={n} "
                     f"in {max_tries} tries")
