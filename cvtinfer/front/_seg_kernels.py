"""Numba kernels of the label-image -> network step (private; see :mod:`cvtinfer.front.labels`).

The kernels trust their inputs: C-contiguous int32 arrays, shapes as documented. The
public wrappers in :mod:`cvtinfer.front.labels` validate and coerce.
"""

from __future__ import annotations

import numpy as np
from sim.jit import njit

# Direction d: 0 = +col (right), 1 = +row (down), 2 = -col (left), 3 = -row (up).
_DI = np.array([0, 1, 0, -1], dtype=np.int64)
_DJ = np.array([1, 0, -1, 0], dtype=np.int64)
# An edge needs this many boundary points before a parabola may replace its line: shorter edges
# barely bow, and on 10 px cells the parabola followed the pixel staircase (Δ⟨p⟩ +0.002).
_CURVE_MIN_POINTS = 10


@njit(cache=True)
def fill_gaps(labels, rmax):
    """Give every 0 pixel the label of the nearest non-zero pixel within ``rmax`` (Euclidean).

    Parameters
    ----------
    labels : (H, W) int32
    rmax : int

    Returns
    -------
    filled : (H, W) int32
        Labels, with 0 pixels within ``rmax`` of a label replaced by that label.
    src : (H, W, 2) int32
        Row and column of the pixel whose label each pixel carries (itself if non-zero or
        left at 0).
    dist2 : (H, W) int32
        Squared distance to that pixel (0 for non-zero pixels, -1 where nothing was found).
    """
    h, w = labels.shape
    filled = labels.copy()
    src = np.empty((h, w, 2), dtype=np.int32)
    dist2 = np.zeros((h, w), dtype=np.int32)
    for i in range(h):
        for j in range(w):
            src[i, j, 0] = i
            src[i, j, 1] = j
            if labels[i, j] != 0:
                continue
            best = -1
            bi = i
            bj = j
            for k in range(1, rmax + 1):
                # ring k: rows i-k and i+k fully, columns j-k and j+k in between
                for di in range(-k, k + 1):
                    ii = i + di
                    if ii < 0 or ii >= h:
                        continue
                    if di == -k or di == k:
                        step = 1
                    else:
                        step = 2 * k
                    dj = -k
                    while dj <= k:
                        jj = j + dj
                        if 0 <= jj < w and labels[ii, jj] != 0:
                            d2 = di * di + dj * dj
                            if best < 0 or d2 < best:
                                best = d2
                                bi = ii
                                bj = jj
                        dj += step
                if best >= 0 and best <= k * k:
                    break
            if best >= 0 and best <= rmax * rmax:
                filled[i, j] = labels[bi, bj]
                src[i, j, 0] = bi
                src[i, j, 1] = bj
                dist2[i, j] = best
            else:
                dist2[i, j] = -1
    return filled, src, dist2


@njit(cache=True)
def _edge_pixels(i, j, d):
    """Interior and exterior pixel of the crack leaving corner (i, j) in direction d."""
    if d == 0:
        return i, j, i - 1, j
    elif d == 1:
        return i, j - 1, i, j
    elif d == 2:
        return i - 1, j - 1, i, j - 1
    else:
        return i - 1, j, i - 1, j - 1


@njit(cache=True)
def trace_cells(padded, src, has_src, corner_cluster, starts, n_cells, max_cracks):
    """Walk the outer boundary of every cell, listing the vertex clusters it passes.

    Parameters
    ----------
    padded : (Hp, Wp) int32
        Label image with a one-pixel ring of outside labels (> ``n_cells``); 0 = background;
        cells are 1..n_cells.
    src : (Hp, Wp, 2) int32
        Source pixel (row, col) of every padded pixel, in padded coordinates (itself unless
        the pixel was filled from a neighbouring label). Only read if ``has_src``.
    has_src : bool
        False: every pixel is its own source (no junction gaps were filled).
    corner_cluster : (Hp+1, Wp+1) int32
        Vertex-cluster id of every pixel corner, -1 where fewer than three labels meet.
        Corner (i, j) is the top-left corner of pixel (i, j).
    starts : (n_cells, 2) int32
        A pixel of each cell whose upper neighbour is not in the cell (the first in raster
        order); row -1 for labels that do not occur.
    n_cells : int
    max_cracks : int
        Capacity of the crack output.

    Returns
    -------
    loop_ids : (L,) int32, loop_offsets : (n_cells+1,) int64
        Clusters visited by every cell's boundary, counter-clockwise in (x = col, y = row),
        consecutive repeats removed.
    crack_xy : (N, 2) float64
        Boundary points: midpoints between the source pixels on either side of every crack
        walked, in (x, y) of the *padded* image.
    crack_cell : (N,) int32, crack_seg : (N,) int32
        The cell walking the crack and the loop segment it lies on (segment s runs from
        loop vertex s to s+1; -2 = inside a vertex cluster).
    touches : (n_cells,) uint8
        1 where the boundary touches background (0) or the outside ring.
    n_cracks : int
    """
    hp, wp = padded.shape
    loop_ids = np.empty(max_cracks, dtype=np.int32)
    loop_offsets = np.zeros(n_cells + 1, dtype=np.int64)
    crack_xy = np.empty((max_cracks, 2), dtype=np.float64)
    crack_cell = np.empty(max_cracks, dtype=np.int32)
    crack_seg = np.empty(max_cracks, dtype=np.int32)
    touches = np.zeros(n_cells, dtype=np.uint8)
    nl = 0
    nc = 0
    for c in range(n_cells):
        a = c + 1
        r0 = starts[c, 0]
        c0 = starts[c, 1]
        loop_start = nl
        if r0 < 0:
            loop_offsets[c + 1] = nl
            continue
        crack_start = nc
        i = r0
        j = c0
        d = 0
        last = -1
        steps = 0
        while True:
            pi, pj, qi, qj = _edge_pixels(i, j, d)
            b = padded[qi, qj]
            if b == 0 or b > n_cells:
                touches[c] = 1
            if nc < max_cracks:
                if has_src:
                    crack_xy[nc, 0] = 0.5 * (src[pi, pj, 1] + src[qi, qj, 1])
                    crack_xy[nc, 1] = 0.5 * (src[pi, pj, 0] + src[qi, qj, 0])
                else:
                    crack_xy[nc, 0] = 0.5 * (pj + qj)
                    crack_xy[nc, 1] = 0.5 * (pi + qi)
                crack_cell[nc] = c
                crack_seg[nc] = (nl - loop_start) - 1
                nc += 1
            i += _DI[d]
            j += _DJ[d]
            k = corner_cluster[i, j]
            if k >= 0 and k != last:
                if nl < max_cracks:
                    loop_ids[nl] = k
                    nl += 1
                last = k
            # next direction: towards the interior first (4-connected cells), then straight, then away
            nd = -1
            for t in range(3):
                cand = (d + 1 - t) % 4
                ii, ij, ei, ej = _edge_pixels(i, j, cand)
                if 0 <= ii < hp and 0 <= ij < wp and padded[ii, ij] == a:
                    if not (0 <= ei < hp and 0 <= ej < wp) or padded[ei, ej] != a:
                        nd = cand
                        break
            if nd < 0:
                nd = (d + 2) % 4
            if i == r0 and j == c0 and nd == 0:
                break
            d = nd
            steps += 1
            if steps > 4 * hp * wp:
                break
        n = nl - loop_start
        # cracks before the first vertex belong to the last segment (it wraps around)
        for q in range(crack_start, nc):
            if crack_seg[q] == -1:
                crack_seg[q] = n - 1
        if n >= 2 and loop_ids[nl - 1] == loop_ids[loop_start]:
            # the start corner lies inside the first cluster: cracks between its two visits are inside it
            for q in range(crack_start, nc):
                if crack_seg[q] == n - 1:
                    crack_seg[q] = -2
            nl -= 1
        loop_offsets[c + 1] = nl
    return loop_ids[:nl].copy(), loop_offsets, crack_xy[:nc].copy(), crack_cell[:nc].copy(), crack_seg[:nc].copy(), touches, nc


@njit(cache=True)
def watershed_levels(elev, markers, n_levels):
    """Seeded watershed by flooding with a hierarchical (bucket) queue, 4-connected.

    Parameters
    ----------
    elev : (H, W) int32
        Elevation quantised to ``0 .. n_levels - 1``.
    markers : (H, W) int32
        Seeds > 0; 0 = to be flooded. Modified in place and returned.
    n_levels : int

    Returns
    -------
    (H, W) int32
        Every pixel reachable from a seed carries the label of the basin that reached it
        first (a pixel is labelled when it enters the queue, at level
        ``max(current level, its elevation)``).
    """
    h, w = elev.shape
    n = h * w
    head = np.full(n_levels, -1, dtype=np.int64)
    tail = np.full(n_levels, -1, dtype=np.int64)
    nxt = np.full(n, -1, dtype=np.int64)
    lab = markers.ravel()
    el = elev.ravel()
    for p in range(n):
        if lab[p] > 0:
            lv = el[p]
            if tail[lv] < 0:
                head[lv] = p
            else:
                nxt[tail[lv]] = p
            tail[lv] = p
    level = 0
    while level < n_levels:
        p = head[level]
        if p < 0:
            level += 1
            continue
        head[level] = nxt[p]
        if head[level] < 0:
            tail[level] = -1
        i = p // w
        j = p - i * w
        lp = lab[p]
        for t in range(4):
            if t == 0:
                if i == 0:
                    continue
                q = p - w
            elif t == 1:
                if i == h - 1:
                    continue
                q = p + w
            elif t == 2:
                if j == 0:
                    continue
                q = p - 1
            else:
                if j == w - 1:
                    continue
                q = p + 1
            if lab[q] != 0:
                continue
            lab[q] = lp
            lq = el[q]
            if lq < level:
                lq = level
            nxt[q] = -1
            if tail[lq] < 0:
                head[lq] = q
            else:
                nxt[tail[lq]] = q
            tail[lq] = q
    return markers


@njit(cache=True)
def corner_mask(padded):
    """(Hp-1, Wp-1) bool: True where the 2x2 window below-right of a corner holds >= 3 labels."""
    hp, wp = padded.shape
    out = np.zeros((hp - 1, wp - 1), dtype=np.bool_)
    for i in range(hp - 1):
        for j in range(wp - 1):
            a = padded[i, j]
            b = padded[i, j + 1]
            c = padded[i + 1, j]
            d = padded[i + 1, j + 1]
            n = 1
            if b != a:
                n += 1
            if c != a and c != b:
                n += 1
            if d != a and d != b and d != c:
                n += 1
            out[i, j] = n >= 3
    return out


@njit(cache=True)
def first_pixels(padded, n_cells):
    """(n_cells, 2) int32: first pixel (raster order) of labels 1..n_cells; -1 if absent."""
    hp, wp = padded.shape
    starts = np.full((n_cells, 2), -1, dtype=np.int32)
    for i in range(hp):
        for j in range(wp):
            a = padded[i, j]
            if 0 < a <= n_cells and starts[a - 1, 0] < 0:
                starts[a - 1, 0] = i
                starts[a - 1, 1] = j
    return starts


@njit(cache=True)
def refine_normal_equations(v0, loop_ids, loop_off, crack_xy, crack_cell, crack_seg, keep, exclude, f_curve):
    """Normal equations of the least-squares intersection of the edge lines at every vertex.

    For every loop segment (cell c, segment s from vertex ka to kb) the boundary points
    farther than ``exclude`` from both ends are fitted twice: by a straight line (total least
    squares) and, in the frame of the chord ka -> kb, by a parabola ``h(s)``. Where the
    parabola fits significantly better (F statistic ``(RSS_line - RSS_parabola) /
    (RSS_parabola / (n - 3)) > f_curve``, at least ``_CURVE_MIN_POINTS`` points) each end takes the parabola's
    tangent line there, so curved junctions give the direction they have at the vertex;
    otherwise both ends take the straight line. Every line (unit normal n, offset n.x = q)
    adds ``w n n^T`` and ``w q n`` to its vertex, w = points x anisotropy of the scatter (0 for
    fewer than 3 points or a round scatter).

    Returns
    -------
    (n_v, 5) float64: a11, a12, a22, b1, b2 per vertex.
    """
    m = loop_ids.size
    n_v = v0.shape[0]
    # per loop entry: n, sx, sy, sxx, sxy, syy (image frame) and in the chord frame
    # (u = (s - L/2) / L, h): su, su2, su3, su4, sh, suh, su2h, shh
    acc = np.zeros((m, 14))
    for q in range(crack_xy.shape[0]):
        c = crack_cell[q]
        s = crack_seg[q]
        if s < 0 or not keep[c]:
            continue
        start = loop_off[c]
        n_sides = loop_off[c + 1] - start
        g = start + s
        ka = loop_ids[g]
        kb = loop_ids[start + (s + 1) % n_sides]
        x = crack_xy[q, 0]
        y = crack_xy[q, 1]
        da = np.hypot(x - v0[ka, 0], y - v0[ka, 1])
        db = np.hypot(x - v0[kb, 0], y - v0[kb, 1])
        if da < exclude or db < exclude:
            continue
        tx = v0[kb, 0] - v0[ka, 0]
        ty = v0[kb, 1] - v0[ka, 1]
        ll = np.hypot(tx, ty)
        if ll == 0.0:
            continue
        tx /= ll
        ty /= ll
        u = (((x - v0[ka, 0]) * tx + (y - v0[ka, 1]) * ty) - 0.5 * ll) / ll
        h = -(x - v0[ka, 0]) * ty + (y - v0[ka, 1]) * tx
        acc[g, 0] += 1.0
        acc[g, 1] += x
        acc[g, 2] += y
        acc[g, 3] += x * x
        acc[g, 4] += x * y
        acc[g, 5] += y * y
        acc[g, 6] += u
        acc[g, 7] += u * u
        acc[g, 8] += u * u * u
        acc[g, 9] += u * u * u * u
        acc[g, 10] += h
        acc[g, 11] += u * h
        acc[g, 12] += u * u * h
        acc[g, 13] += h * h
    out = np.zeros((n_v, 5))
    for c in range(loop_off.size - 1):
        if not keep[c]:
            continue
        start = loop_off[c]
        n_sides = loop_off[c + 1] - start
        for s in range(n_sides):
            g = start + s
            n = acc[g, 0]
            if n < 3:
                continue
            mx = acc[g, 1] / n
            my = acc[g, 2] / n
            sxx = acc[g, 3] - n * mx * mx
            sxy = acc[g, 4] - n * mx * my
            syy = acc[g, 5] - n * my * my
            tr = sxx + syy
            if tr <= 0:
                continue
            aniso = np.sqrt((sxx - syy) ** 2 + 4 * sxy * sxy) / tr
            if aniso <= 0.5:
                continue
            w = n * aniso
            ka = loop_ids[g]
            kb = loop_ids[start + (s + 1) % n_sides]
            # straight line (total least squares)
            theta = 0.5 * np.arctan2(2 * sxy, sxx - syy)
            lnx = -np.sin(theta)
            lny = np.cos(theta)
            lq = lnx * mx + lny * my
            curved = False
            if n >= _CURVE_MIN_POINTS and f_curve > 0:
                curved, c0, c1, c2 = _parabola_if_better(acc[g], f_curve)
            for e in range(2):
                k = ka if e == 0 else kb
                nx, ny, qq = lnx, lny, lq
                if curved:
                    nx, ny, qq = _tangent_line(v0[ka], v0[kb], c0, c1, c2, -0.5 if e == 0 else 0.5)
                out[k, 0] += w * nx * nx
                out[k, 1] += w * nx * ny
                out[k, 2] += w * ny * ny
                out[k, 3] += w * nx * qq
                out[k, 4] += w * ny * qq
    return out


@njit(cache=True)
def _parabola_if_better(a, f_curve):
    """Least-squares h = c0 + c1 u + c2 u^2 from the sums of one edge; used if F > f_curve."""
    n, su, su2, su3, su4 = a[0], a[6], a[7], a[8], a[9]
    sh, suh, su2h, shh = a[10], a[11], a[12], a[13]
    # straight line h = b0 + b1 u (ordinary least squares in the chord frame)
    dl = n * su2 - su * su
    if dl <= 0:
        return False, 0.0, 0.0, 0.0
    b1 = (n * suh - su * sh) / dl
    b0 = (sh - b1 * su) / n
    rss_line = shh - b0 * sh - b1 * suh
    # normal equations [[n, su, su2], [su, su2, su3], [su2, su3, su4]] c = [sh, suh, su2h], by Cramer's rule
    m11, m12, m13, m22, m23, m33 = n, su, su2, su2, su3, su4
    a11 = m22 * m33 - m23 * m23
    a12 = m13 * m23 - m12 * m33
    a13 = m12 * m23 - m13 * m22
    det = m11 * a11 + m12 * a12 + m13 * a13
    if not abs(det) > 1e-12 * n * n * n:
        return False, 0.0, 0.0, 0.0
    a22 = m11 * m33 - m13 * m13
    a23 = m12 * m13 - m11 * m23
    a33 = m11 * m22 - m12 * m12
    c0 = (a11 * sh + a12 * suh + a13 * su2h) / det
    c1 = (a12 * sh + a22 * suh + a23 * su2h) / det
    c2 = (a13 * sh + a23 * suh + a33 * su2h) / det
    rss_quad = shh - c0 * sh - c1 * suh - c2 * su2h
    if rss_quad < 0:
        rss_quad = 0.0
    if (rss_line - rss_quad) > f_curve * max(rss_quad, 1e-12) / (n - 3):
        return True, c0, c1, c2
    return False, 0.0, 0.0, 0.0


@njit(cache=True)
def _tangent_line(pa, pb, c0, c1, c2, u):
    """Unit normal and offset (n.x = q) of the parabola's tangent at chord coordinate u."""
    tx = pb[0] - pa[0]
    ty = pb[1] - pa[1]
    ll = np.hypot(tx, ty)
    tx /= ll
    ty /= ll
    # point: a + (u + 1/2) L t + h(u) nrm,  nrm = (-ty, tx);  dh/ds = (c1 + 2 c2 u) / L
    h = c0 + c1 * u + c2 * u * u
    slope = (c1 + 2.0 * c2 * u) / ll
    px = pa[0] + (u + 0.5) * ll * tx - h * ty
    py = pa[1] + (u + 0.5) * ll * ty + h * tx
    dx = tx - slope * ty
    dy = ty + slope * tx
    dn = np.hypot(dx, dy)
    nx = -dy / dn
    ny = dx / dn
    return nx, ny, nx * px + ny * py
