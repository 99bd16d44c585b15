"""Numba kernel behind :mod:`cvtinfer.front.vertices` (private: call :func:`~cvtinfer.front.vertices.refine_vertices`).

Pixel convention: pixel ``(row, col)`` has its centre at ``(x, y) = (col, row)``. The kernel
trusts its inputs: C-contiguous float64 / int64 arrays of the shapes stated.
"""

from __future__ import annotations

import math

import numpy as np
from sim.jit import njit


_MAX_RAYS = 8


@njit(cache=True)
def _solve(m, b, n):  # pragma: no cover - numba
    """Solve the n x n system ``m x = b`` (copies) by Gaussian elimination with partial pivoting."""
    a = m[:n, :n].copy()
    x = b[:n].copy()
    for k in range(n):
        p = k
        for i in range(k + 1, n):
            if abs(a[i, k]) > abs(a[p, k]):
                p = i
        if a[p, k] == 0.0:
            return x, False
        if p != k:
            for j in range(n):
                t = a[k, j]
                a[k, j] = a[p, j]
                a[p, j] = t
            t = x[k]
            x[k] = x[p]
            x[p] = t
        for i in range(k + 1, n):
            f = a[i, k] / a[k, k]
            for j in range(k, n):
                a[i, j] -= f * a[k, j]
            x[i] -= f * x[k]
    for k in range(n - 1, -1, -1):
        t = x[k]
        for j in range(k + 1, n):
            t -= a[k, j] * x[j]
        x[k] = t / a[k, k]
    return x, True


@njit(cache=True)
def fit_vertices(image, vertices, nbr_off, nbr, sigma, radius, max_shift, n_iter, angle_sd):  # pragma: no cover - numba
    """Fit every vertex to the image as the meeting point of blurred straight rays.

    Around vertex ``v`` (pixel centres within ``radius[v]``) the image is modelled as
    ``b + a exp(-d^2 / (2 s^2))`` with ``d`` the distance to the nearest of ``k`` rays leaving
    ``v``, one per junction, each aimed at its neighbour and turned from that chord by an angle
    ``t_j`` (a Gaussian prior of s.d. ``angle_sd`` holds it near 0). ``v``, ``s`` and the turns
    are fitted by damped Gauss-Newton (Levenberg-Marquardt; the chords' own dependence on ``v``
    is left out of the Jacobian), with ``a`` and ``b`` solved linearly at every step (variable
    projection). The turns let curved junctions meet at their own angle.

    Parameters
    ----------
    image : (H, W) float64
        Bright junctions.
    vertices : (V, 2) float64
        Starting positions (x, y).
    nbr_off : (V+1,) int64, nbr : (K,) int64
        Neighbours of vertex ``v``: ``nbr[nbr_off[v]:nbr_off[v+1]]``; vertices with fewer than
        three or more than eight are left where they are.
    sigma : float
        Starting Gaussian s.d. of the junction profile, px.
    radius : (V,) float64
        Fitting radius of every vertex, px (keep it below the distance to the neighbours).
    max_shift : float
        Fits that move a vertex farther than this (px) from its start are rejected.
    n_iter : int
        Gauss-Newton steps.
    angle_sd : float
        S.d. (rad) of a Gaussian prior holding every direction near its chord (0: directions
        fixed along the chords).

    Returns
    -------
    out : (V, 2) float64
        Fitted positions (the start where a fit was rejected or not attempted).
    ok : (V,) bool
        True where the fit was accepted.
    """
    n_v = vertices.shape[0]
    out = vertices.copy()
    ok = np.zeros(n_v, dtype=np.bool_)
    rmax = int(math.ceil(radius.max())) if n_v else 0
    buf = _buffers((2 * rmax + 1) ** 2)
    for v in range(n_v):
        k0, k1 = nbr_off[v], nbr_off[v + 1]
        if k1 - k0 < 3 or k1 - k0 > _MAX_RAYS:
            continue
        n_px = _window(image, vertices[v, 0], vertices[v, 1], radius[v], buf)
        if n_px < 12:
            continue
        vx, vy, good = _fit_one(vertices, v, nbr[k0:k1], n_px, buf, sigma, n_iter, angle_sd)
        moved = math.sqrt((vx - vertices[v, 0]) ** 2 + (vy - vertices[v, 1]) ** 2)
        if good and moved <= max_shift and math.isfinite(vx) and math.isfinite(vy):
            out[v, 0] = vx
            out[v, 1] = vy
            ok[v] = True
    return out, ok


@njit(cache=True)
def _buffers(cap):  # pragma: no cover - numba
    """Work arrays of one vertex fit, by position: 0-2 pixel x, y, value; 3 model g; 4 dg/d(vx, vy, s);
    5 dg/d(turn); 6 nearest ray; 7-8 normal matrix and gradient; 9 turns; 10 chord angles; 11-12 ray
    directions."""
    n_par = 3 + _MAX_RAYS
    return (np.empty(cap), np.empty(cap), np.empty(cap), np.empty(cap), np.empty((cap, 3)), np.empty(cap),
            np.empty(cap, dtype=np.int64), np.empty((n_par, n_par)), np.empty(n_par), np.empty(_MAX_RAYS),
            np.empty(_MAX_RAYS), np.empty(_MAX_RAYS), np.empty(_MAX_RAYS))


@njit(cache=True)
def _window(image, x0, y0, r, buf):  # pragma: no cover - numba
    """Pixel centres within ``r`` of (x0, y0) and their values, into the buffers; their number."""
    px, py, val = buf[0], buf[1], buf[2]
    h, w = image.shape
    c0 = max(0, int(math.ceil(x0 - r)))
    c1 = min(w - 1, int(math.floor(x0 + r)))
    r0 = max(0, int(math.ceil(y0 - r)))
    r1 = min(h - 1, int(math.floor(y0 + r)))
    n_px = 0
    for rr in range(r0, r1 + 1):
        for cc in range(c0, c1 + 1):
            if (cc - x0) ** 2 + (rr - y0) ** 2 <= r * r:
                px[n_px] = cc
                py[n_px] = rr
                val[n_px] = image[rr, cc]
                n_px += 1
    return n_px


@njit(cache=True)
def _shape(n_px, vx, vy, s, nk, buf):  # pragma: no cover - numba
    """Model shape ``g = exp(-d^2 / 2 s^2)`` at every pixel (d to the nearest ray) and its derivatives.

    Fills ``g``, ``jv`` (d g / d vx, vy, s), ``jt`` (d g / d turn of the nearest ray) and ``near``;
    returns the sums that give the best height and baseline.
    """
    px, py, val, g, jv, jt, near, ux, uy = buf[0], buf[1], buf[2], buf[3], buf[4], buf[5], buf[6], buf[11], buf[12]
    inv = 1.0 / (s * s)
    sg = sgg = sy = sgy = 0.0
    for q in range(n_px):
        wx, wy = px[q] - vx, py[q] - vy
        best = 1e300
        bj = 0
        bgx = bgy = bgt = 0.0
        for j in range(nk):
            t = wx * ux[j] + wy * uy[j]
            if t > 0.0:  # beside the ray: distance to its line
                c = ux[j] * wy - uy[j] * wx
                d = abs(c)
                if d < best:
                    sgn = 1.0 if c >= 0.0 else -1.0
                    best, bj = d, j
                    bgx, bgy, bgt = sgn * uy[j], -sgn * ux[j], -sgn * t
            else:  # behind it: distance to the vertex
                d = math.sqrt(wx * wx + wy * wy)
                if d < best:
                    best, bj = d, j
                    bgx, bgy = (-wx / d, -wy / d) if d > 0.0 else (0.0, 0.0)
                    bgt = 0.0
        e = math.exp(-0.5 * best * best * inv)
        f = -e * best * inv  # d g / d d
        g[q] = e
        jv[q, 0] = f * bgx
        jv[q, 1] = f * bgy
        jv[q, 2] = e * best * best * inv / s
        jt[q] = f * bgt
        near[q] = bj
        sg += e
        sgg += e * e
        sy += val[q]
        sgy += e * val[q]
    return sg, sgg, sy, sgy


@njit(cache=True)
def _normal_equations(n_px, a, b, n_par, buf):  # pragma: no cover - numba
    """Gauss-Newton matrix and gradient (upper triangle) of the residuals ``b + a g - val``; the cost."""
    val, g, jv, jt, near, hess, grad = buf[2], buf[3], buf[4], buf[5], buf[6], buf[7], buf[8]
    for i in range(n_par):
        grad[i] = 0.0
        for j in range(n_par):
            hess[i, j] = 0.0
    cost = 0.0
    for q in range(n_px):
        res = b + a * g[q] - val[q]
        cost += res * res
        j0, j1, j2, jth = a * jv[q, 0], a * jv[q, 1], a * jv[q, 2], a * jt[q]
        hess[0, 0] += j0 * j0
        hess[0, 1] += j0 * j1
        hess[0, 2] += j0 * j2
        hess[1, 1] += j1 * j1
        hess[1, 2] += j1 * j2
        hess[2, 2] += j2 * j2
        grad[0] += j0 * res
        grad[1] += j1 * res
        grad[2] += j2 * res
        if n_par > 3:
            t_i = 3 + near[q]
            hess[0, t_i] += j0 * jth
            hess[1, t_i] += j1 * jth
            hess[2, t_i] += j2 * jth
            hess[t_i, t_i] += jth * jth
            grad[t_i] += jth * res
    return cost


@njit(cache=True)
def _fit_one(vertices, v, nbrs, n_px, buf, sigma, n_iter, angle_sd):  # pragma: no cover - numba
    """Levenberg-Marquardt fit of one vertex (window already in the buffers); (x, y, converged)."""
    hess, grad, turn, aim, ux, uy = buf[7], buf[8], buf[9], buf[10], buf[11], buf[12]
    nk = nbrs.size
    n_par = 3 + nk if angle_sd > 0.0 else 3
    vx, vy, s = vertices[v, 0], vertices[v, 1], sigma
    pvx, pvy, ps = vx, vy, s
    prev_turn = np.zeros(nk)
    for j in range(nk):
        turn[j] = 0.0
    lam = 1e-3
    cost = -1.0
    for it in range(n_iter + 1):
        for j in range(nk):  # rays aim at the neighbours from where the vertex is now, turned
            aim[j] = math.atan2(vertices[nbrs[j], 1] - vy, vertices[nbrs[j], 0] - vx)
            ux[j] = math.cos(aim[j] + turn[j])
            uy[j] = math.sin(aim[j] + turn[j])
        sg, sgg, sy, sgy = _shape(n_px, vx, vy, s, nk, buf)
        det = n_px * sgg - sg * sg
        if not det > 1e-12 * n_px * n_px:
            break
        a = (n_px * sgy - sg * sy) / det  # best height and baseline for this shape (variable projection)
        b = (sy - a * sg) / n_px
        c_now = _normal_equations(n_px, a, b, n_par, buf)
        if n_par > 3:  # prior on the turns, scaled by the residual variance (MAP)
            wp = (c_now / n_px) / (angle_sd * angle_sd)
            for j in range(nk):
                hess[3 + j, 3 + j] += wp
                grad[3 + j] += wp * turn[j]
                c_now += wp * turn[j] ** 2
        if cost >= 0.0 and c_now > cost:  # the last step made it worse: undo it, damp more
            vx, vy, s = pvx, pvy, ps
            for j in range(nk):
                turn[j] = prev_turn[j]
            lam *= 10.0
            if lam > 1e6:
                break
            continue
        cost = c_now
        if it == n_iter or not a > 0.0:
            break
        for i in range(n_par):
            for j in range(i):
                hess[i, j] = hess[j, i]
            hess[i, i] = hess[i, i] * (1.0 + lam) + 1e-12
            grad[i] = -grad[i]
        step, solved = _solve(hess, grad, n_par)
        if not solved:
            break
        shift = math.sqrt(step[0] ** 2 + step[1] ** 2)
        if shift > 1.0:  # at most a pixel per step
            for i in range(n_par):
                step[i] /= shift
        pvx, pvy, ps = vx, vy, s
        for j in range(nk):
            prev_turn[j] = turn[j]
            if n_par > 3:
                turn[j] += max(-0.3, min(0.3, step[3 + j]))
        vx += step[0]
        vy += step[1]
        s = min(4.0 * sigma + 1.0, max(0.3, s + step[2]))
        lam = max(lam / 3.0, 1e-6)
    return vx, vy, cost >= 0.0
