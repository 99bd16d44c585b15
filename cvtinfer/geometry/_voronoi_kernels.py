"""Numba kernels behind :func:`cvtinfer.geometry.voronoi.perturbed_polar` (private: call the wrappers there).

``ccw_circumcentres`` and ``region_polar`` repeat, operation for operation and in the same order,
the numpy code of :mod:`cvtinfer.geometry.voronoi` (``_ccw``, ``_circumcentres`` and the polar
moment of ``_region_moments``), so that their results are bit-for-bit the same; they only skip
numpy's temporaries, which cost more than the arithmetic for the few hundred triangles of a
tissue. ``lawson_flips`` moves a Delaunay triangulation with its points by edge flips and
``strict_hull`` marks the convex-hull vertices (the certificate of an open diagram). The kernels
trust their inputs: C-contiguous float64 points, int64 triangles.
"""

from __future__ import annotations

import numpy as np
from sim.jit import njit


@njit(cache=True, error_model="numpy")
def ccw_circumcentres(points, simp):  # pragma: no cover - numba
    """Triangles ``simp`` (T, 3) turned counter-clockwise (a copy) and their circumcentres (T, 2).

    A collinear triangle's circumcentre is non-finite, as in ``voronoi._circumcentres``.
    """
    t_n = simp.shape[0]
    out = simp.copy()
    cc = np.empty((t_n, 2))
    for t in range(t_n):
        i0, i1, i2 = out[t, 0], out[t, 1], out[t, 2]
        ax, ay = points[i0, 0], points[i0, 1]
        bx, by = points[i1, 0], points[i1, 1]
        cx, cy = points[i2, 0], points[i2, 1]
        if ((bx - ax) * (cy - ay) - (by - ay) * (cx - ax)) < 0:
            out[t, 1], out[t, 2] = i2, i1
            bx, by, cx, cy = cx, cy, bx, by
        b0, b1 = bx - ax, by - ay
        c0, c1 = cx - ax, cy - ay
        d = 2.0 * (b0 * c1 - b1 * c0)
        b2 = b0 * b0 + b1 * b1
        c2 = c0 * c0 + c1 * c1
        ux = (c1 * b2 - b1 * c2) / d
        uy = (b0 * c2 - c0 * b2) / d
        cc[t, 0] = ax + ux
        cc[t, 1] = ay + uy
    return out, cc


@njit(cache=True, error_model="numpy")
def region_polar(tiled, simp, cc, n, bad):  # pragma: no cover - numba
    """``∫_{V_i} |x − x_i|² dx`` of the regions of generators ``0..n-1`` (NaN where ``bad``).

    ``simp`` are counter-clockwise triangles of ``tiled`` with circumcentres ``cc``; regions of a
    flat triangle's original corners are NaN too. Sums the kite triangles ``(x_i, m1, c)`` of every
    (triangle, original corner) in turn, then the ``(x_i, c, m2)`` ones: the accumulation order of
    ``np.bincount`` in ``voronoi._region_moments``.
    """
    t_n = simp.shape[0]
    polar = np.zeros(n)
    isbad = bad.copy()
    for t in range(t_n):
        if not (np.isfinite(cc[t, 0]) and np.isfinite(cc[t, 1])):
            for k in range(3):
                if simp[t, k] < n:
                    isbad[simp[t, k]] = True
    for half in range(2):
        for t in range(t_n):
            for k in range(3):
                io = simp[t, k]
                if io >= n:
                    continue
                ax, ay = tiled[io, 0], tiled[io, 1]
                j = simp[t, (k + 1) % 3] if half == 0 else simp[t, (k + 2) % 3]
                mx = 0.5 * (tiled[j, 0] - ax)
                my = 0.5 * (tiled[j, 1] - ay)
                cx, cy = cc[t, 0] - ax, cc[t, 1] - ay
                if half == 0:  # u = m1, v = c
                    ux, uy, vx, vy = mx, my, cx, cy
                else:  # u = c, v = m2
                    ux, uy, vx, vy = cx, cy, mx, my
                ar = 0.5 * (ux * vy - uy * vx)
                q = (ux * ux + uy * uy) + (ux * vx + uy * vy) + (vx * vx + vy * vy)
                polar[io] += ar * q
    for i in range(n):
        polar[i] = polar[i] / 6.0
        if isbad[i]:
            polar[i] = np.nan
    return polar


@njit(cache=True, error_model="numpy")
def _left_turn(p, i, j, k):  # pragma: no cover - numba
    """True where ``i, j, k`` turn counter-clockwise beyond round-off (flat or inverted: False)."""
    a = (p[j, 0] - p[i, 0]) * (p[k, 1] - p[i, 1])
    b = (p[j, 1] - p[i, 1]) * (p[k, 0] - p[i, 0])
    return a - b > 1e-14 * (abs(a) + abs(b))


@njit(cache=True, error_model="numpy")
def _inside(p, a, b, c, d):  # pragma: no cover - numba
    """True where ``d`` lies inside the circumcircle of the ccw triangle ``abc`` beyond round-off."""
    adx, ady = p[a, 0] - p[d, 0], p[a, 1] - p[d, 1]
    bdx, bdy = p[b, 0] - p[d, 0], p[b, 1] - p[d, 1]
    cdx, cdy = p[c, 0] - p[d, 0], p[c, 1] - p[d, 1]
    al, bl, cl = adx * adx + ady * ady, bdx * bdx + bdy * bdy, cdx * cdx + cdy * cdy
    det = (bdx * cdy - cdx * bdy) * al + (cdx * ady - adx * cdy) * bl + (adx * bdy - bdx * ady) * cl
    perm = ((abs(bdx * cdy) + abs(cdx * bdy)) * al + (abs(cdx * ady) + abs(adx * cdy)) * bl
            + (abs(adx * bdy) + abs(bdx * ady)) * cl)
    return det > 1e-12 * perm


@njit(cache=True, error_model="numpy")
def lawson_flips(points, simp, nbr, max_flips):  # pragma: no cover - numba
    """The Delaunay triangulation of moved ``points`` by edge flips from a triangulation of them.

    ``simp`` (T, 3) are counter-clockwise triangles that tile a convex domain, ``nbr`` (T, 3) the
    triangle opposite each corner (-1 on the domain's boundary). Flipping every edge that is not
    locally Delaunay (Lawson) ends at the Delaunay triangulation as long as no triangle turns
    over. Returns ``(status, simp, nbr)`` (copies): status 0 done, 1 a triangle was not
    counter-clockwise (the move changed the combinatorics too much), 2 more than ``max_flips``
    flips (round-off cycling); the triangles are only meaningful for status 0. Quads cocircular
    to round-off are left as they are: either diagonal gives the same Voronoi diagram.
    """
    t_n = simp.shape[0]
    tri = simp.copy()
    nb = nbr.copy()
    for t in range(t_n):
        if not _left_turn(points, tri[t, 0], tri[t, 1], tri[t, 2]):
            return 1, tri, nb
    stack = np.empty(3 * t_n + 4 * max_flips + 4, np.int64)
    top = 0
    for t in range(t_n):
        for k in range(3):
            if nb[t, k] > t:
                stack[top] = 3 * t + k
                top += 1
    flips = 0
    while top > 0:
        top -= 1
        t, k = stack[top] // 3, stack[top] % 3
        u = nb[t, k]
        if u < 0:
            continue
        j = 0
        while nb[u, j] != t:
            j += 1
        a, b, c = tri[t, k], tri[t, (k + 1) % 3], tri[t, (k + 2) % 3]
        d = tri[u, j]
        if not _inside(points, a, b, c, d):
            continue
        if flips == max_flips:
            return 2, tri, nb
        flips += 1
        n_ca, n_ab = nb[t, (k + 1) % 3], nb[t, (k + 2) % 3]
        n_bd, n_dc = nb[u, (j + 1) % 3], nb[u, (j + 2) % 3]
        # (a, b, c) + (d, c, b) -> (a, b, d) + (a, d, c)
        tri[t, 0], tri[t, 1], tri[t, 2] = a, b, d
        nb[t, 0], nb[t, 1], nb[t, 2] = n_bd, u, n_ab
        tri[u, 0], tri[u, 1], tri[u, 2] = a, d, c
        nb[u, 0], nb[u, 1], nb[u, 2] = n_dc, n_ca, t
        if not (_left_turn(points, a, b, d) and _left_turn(points, a, d, c)):
            return 1, tri, nb
        if n_bd >= 0:
            for m in range(3):
                if nb[n_bd, m] == u:
                    nb[n_bd, m] = t
        if n_ca >= 0:
            for m in range(3):
                if nb[n_ca, m] == t:
                    nb[n_ca, m] = u
        stack[top] = 3 * t + 0
        stack[top + 1] = 3 * t + 2
        stack[top + 2] = 3 * u + 0
        stack[top + 3] = 3 * u + 1
        top += 4
    return 0, tri, nb


@njit(cache=True, error_model="numpy")
def strict_hull(points, order):  # pragma: no cover - numba
    """Mask of the strict convex-hull vertices of ``points`` (collinear ones, to round-off, excluded).

    ``order`` sorts the points by x, then y (Andrew's monotone chain).
    """
    m = order.size
    hull = np.zeros(points.shape[0], np.bool_)
    chain = np.empty(2 * m + 1, np.int64)
    top = 0
    for sweep in range(2):
        start = top
        for s in range(m):
            i = order[s] if sweep == 0 else order[m - 1 - s]
            while top - start >= 2 and not _left_turn(points, chain[top - 2], chain[top - 1], i):
                top -= 1
            chain[top] = i
            top += 1
        top -= 1  # the last point starts the other chain
    for s in range(top):
        hull[chain[s]] = True
    return hull
