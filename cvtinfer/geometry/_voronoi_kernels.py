"""Numba kernels behind :func:`cvtinfer.geometry.voronoi.perturbed_polar` (private: call the wrappers there).

They repeat, operation for operation and in the same order, the numpy code of
:mod:`cvtinfer.geometry.voronoi` (``_ccw``, ``_circumcentres`` and the polar moment of
``_region_moments``), so that their results are bit-for-bit the same; they only skip numpy's
temporaries, which cost more than the arithmetic for the few hundred triangles of a tissue.
The kernels trust their inputs: C-contiguous float64 points, int64 triangles.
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
