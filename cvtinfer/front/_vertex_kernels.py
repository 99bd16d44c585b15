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
    h, w = image.shape
    n_v = vertices.shape[0]
    out = vertices.copy()
    ok = np.zeros(n_v, dtype=np.bool_)
    rmax = int(math.ceil(radius.max())) if n_v else 0
    cap = (2 * rmax + 1) ** 2
    px = np.empty(cap)
    py = np.empty(cap)
    val = np.empty(cap)
    g = np.empty(cap)
    jv = np.empty((cap, 3))  # d g / d (vx, vy, s)
    jt = np.empty(cap)  # d g / d theta of the nearest ray
    near = np.empty(cap, dtype=np.int64)
    np_ = 3 + _MAX_RAYS
    hess = np.empty((np_, np_))
    grad = np.empty(np_)
    theta = np.empty(_MAX_RAYS)
    theta0 = np.empty(_MAX_RAYS)
    theta_prev = np.empty(_MAX_RAYS)
    ux = np.empty(_MAX_RAYS)
    uy = np.empty(_MAX_RAYS)
    for v in range(n_v):
        k0, k1 = nbr_off[v], nbr_off[v + 1]
        nk = k1 - k0
        if nk < 3 or nk > _MAX_RAYS:
            continue
        x0, y0 = vertices[v, 0], vertices[v, 1]
        for j in range(nk):
            theta[j] = 0.0  # turn of every ray away from the chord to its neighbour (fitted)
        r = radius[v]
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
        if n_px < 12:
            continue
        n_par = 3 + nk if angle_sd > 0.0 else 3
        vx, vy, s = x0, y0, sigma
        pvx, pvy, ps = vx, vy, s
        for j in range(nk):
            theta_prev[j] = theta[j]
        lam = 1e-3
        cost = -1.0
        for it in range(n_iter + 1):
            for j in range(nk):
                # rays aim at the neighbours from where the vertex is now, turned by theta
                theta0[j] = math.atan2(vertices[nbr[k0 + j], 1] - vy, vertices[nbr[k0 + j], 0] - vx)
                ux[j] = math.cos(theta0[j] + theta[j])
                uy[j] = math.sin(theta0[j] + theta[j])
            inv = 1.0 / (s * s)
            sg = 0.0
            sgg = 0.0
            sy = 0.0
            sgy = 0.0
            for q in range(n_px):
                wx, wy = px[q] - vx, py[q] - vy
                best = 1e300
                bj = 0
                bgx = 0.0
                bgy = 0.0
                bgt = 0.0
                for j in range(nk):
                    t = wx * ux[j] + wy * uy[j]
                    if t > 0.0:
                        c = ux[j] * wy - uy[j] * wx
                        d = abs(c)
                        if d < best:
                            sg_ = 1.0 if c >= 0.0 else -1.0
                            best, bj = d, j
                            bgx, bgy, bgt = sg_ * uy[j], -sg_ * ux[j], -sg_ * t
                    else:
                        d = math.sqrt(wx * wx + wy * wy)
                        if d < best:
                            best, bj = d, j
                            if d > 0.0:
                                bgx, bgy = -wx / d, -wy / d
                            else:
                                bgx, bgy = 0.0, 0.0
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
            det = n_px * sgg - sg * sg
            if not det > 1e-12 * n_px * n_px:
                break
            a = (n_px * sgy - sg * sy) / det
            b = (sy - a * sg) / n_px
            c_now = 0.0
            for i in range(n_par):
                grad[i] = 0.0
                for j in range(n_par):
                    hess[i, j] = 0.0
            for q in range(n_px):
                res = b + a * g[q] - val[q]
                c_now += res * res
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
            if n_par > 3:
                # prior on the directions, scaled by the residual variance (MAP)
                wp = (c_now / n_px) / (angle_sd * angle_sd)
                for j in range(nk):
                    hess[3 + j, 3 + j] += wp
                    grad[3 + j] += wp * theta[j]
                    c_now += wp * theta[j] ** 2
            if cost >= 0.0 and c_now > cost:
                vx, vy, s = pvx, pvy, ps  # the last step made it worse: undo, damp more
                for j in range(nk):
                    theta[j] = theta_prev[j]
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
            step, good = _solve(hess, grad, n_par)
            if not good:
                break
            shift = math.sqrt(step[0] ** 2 + step[1] ** 2)
            if shift > 1.0:  # at most a pixel per step
                for i in range(n_par):
                    step[i] /= shift
            pvx, pvy, ps = vx, vy, s
            for j in range(nk):
                theta_prev[j] = theta[j]
                if n_par > 3:
                    theta[j] += max(-0.3, min(0.3, step[3 + j]))
            vx += step[0]
            vy += step[1]
            s = min(4.0 * sigma + 1.0, max(0.3, s + step[2]))
            lam = max(lam / 3.0, 1e-6)
        moved = math.sqrt((vx - x0) ** 2 + (vy - y0) ** 2)
        if moved <= max_shift and math.isfinite(vx) and math.isfinite(vy) and cost >= 0.0:
            out[v, 0] = vx
            out[v, 1] = vy
            ok[v] = True
    return out, ok
