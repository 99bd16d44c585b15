"""Numba kernels behind :mod:`cvtinfer.front.render` (private: call the wrappers there).

Pixel convention: pixel ``(row, col)`` has its centre at ``(x, y) = (col, row)``.
The kernels trust their inputs: C-contiguous float64 / int64 arrays of the shapes stated.
"""

from __future__ import annotations

import math

import numpy as np
from sim.jit import njit

#: ln sqrt(pi)
_LOG_SQRT_PI = 0.5723649429247001
#: Added to the log of junction_field's tail bound: covers 1 / (1 - 1e-6) and the rounding of the logs.
_LOG_MARGIN = 1e-5
#: ln 1e-8: where the maximum so far is below 1e-8 of a segment's peak ``b / g(0)``, erf's absolute
#: rounding (1e-14 allowed) could matter, and junction_field skips nothing.
_LOG_ROUNDING_FLOOR = -18.420680743952367


@njit(cache=True)
def junction_field(shape_hw, segments, brightness, line_width, sigma, reach):  # pragma: no cover - numba
    """Distance to the nearest segment and the blurred junction signal at every pixel centre.

    Parameters
    ----------
    shape_hw : (2,) int64
        Image height and width.
    segments : (E, 4) float64
        ``x0, y0, x1, y1`` of every junction (or junction piece) in pixel coordinates.
    brightness : (E,) float64
        Peak brightness of every segment.
    line_width : float
        Width of the junction (a box profile across the line) in pixels.
    sigma : (E,) float64
        Standard deviation (> 0) of the Gaussian blur across every segment, in pixels (for an
        anisotropic point-spread function, its s.d. along the segment's normal).
    reach : float
        Pixels farther than ``reach`` from a segment are not visited for it.

    Returns
    -------
    dist : (H, W) float64
        Distance from each pixel centre to the nearest segment (``inf`` beyond ``reach``).
    signal : (H, W) float64
        ``max_e brightness_e * g_e(d_e) / g_e(0)`` where ``g_e`` is the box profile of width
        ``line_width`` blurred by a Gaussian of s.d. ``sigma_e``.

    Notes
    -----
    The same values as :func:`junction_field_reference`, bit for bit, with fewer ``erf``
    evaluations (a pixel is within reach of ~9 pieces of a curved junction, and only the
    largest value counts): a first pass finds every pixel's nearest segment and starts the
    maximum ``S`` from its exact value; a second pass evaluates another segment at a pixel only
    when an upper bound of its value exceeds ``S``. Values skipped are at most ``S``, so the
    maximum is the same.

    The bound: the value is ``v = b g(d) / g(0)`` with ``g(d) = (erf((h - d)/s2) + erf((h + d)/s2)) / 2``,
    ``h`` half the line width, ``s2 = sqrt(2) sigma``. Beyond the line, ``A = (d - h)/s2 > 0`` and
    ``g(d) = (1/sqrt(pi)) ∫_A^{A+W} exp(-x²) dx`` with ``W = 2h/s2``, at most
    ``W exp(-A²) / sqrt(pi)`` (the integrand decreases). The computed ``g`` differs from the exact
    one by at most ~1e-15 (erf is accurate to an ulp). So ``v <= S`` is certain when both
    ``b W exp(-A²) / (sqrt(pi) g(0)) <= (1 - 1e-6) S`` (in logs, with ``_LOG_MARGIN`` for
    rounding) and ``b 1e-14 / g(0) <= 1e-6 S`` (``_LOG_ROUNDING_FLOOR``): two comparisons per
    pair and no transcendental function, ``ln S`` being kept per pixel. Inside the line
    (``A <= 0``) nothing is skipped. Tests compare both kernels bit for bit.
    """
    h, w = shape_hw[0], shape_hw[1]
    dist = np.full((h, w), np.inf)
    signal = np.zeros((h, w))
    nearest = np.full((h, w), -1, np.int64)
    half = 0.5 * line_width
    n_seg = segments.shape[0]
    for e in range(n_seg):  # pass 1: distances and the nearest segment
        x0, y0, x1, y1 = segments[e, 0], segments[e, 1], segments[e, 2], segments[e, 3]
        dx, dy = x1 - x0, y1 - y0
        ll = dx * dx + dy * dy
        c0 = max(0, int(math.floor(min(x0, x1) - reach)))
        c1 = min(w - 1, int(math.ceil(max(x0, x1) + reach)))
        r0 = max(0, int(math.floor(min(y0, y1) - reach)))
        r1 = min(h - 1, int(math.ceil(max(y0, y1) + reach)))
        for r in range(r0, r1 + 1):
            ca, cb = _row_span(r, x0, y0, x1, y1, reach, c0, c1)
            for c in range(ca, cb + 1):
                d = _segment_distance(c - x0, r - y0, dx, dy, ll)
                if d > reach:
                    continue
                if d < dist[r, c]:
                    dist[r, c] = d
                    nearest[r, c] = e
    g0s = np.empty(n_seg)
    for e in range(n_seg):
        g0s[e] = math.erf(half / (math.sqrt(2.0) * sigma[e]))
    for r in range(h):  # the nearest segment's value starts the maximum
        for c in range(w):
            e = nearest[r, c]
            if e >= 0:
                s2 = math.sqrt(2.0) * sigma[e]
                d = dist[r, c]
                v = brightness[e] * (0.5 * (math.erf((half - d) / s2) + math.erf((half + d) / s2)) / g0s[e])
                if v > signal[r, c]:
                    signal[r, c] = v
    log_signal = np.log(signal)  # -inf where 0: nothing is skipped there
    for e in range(n_seg):  # pass 2: every other segment whose bound exceeds the maximum so far
        x0, y0, x1, y1 = segments[e, 0], segments[e, 1], segments[e, 2], segments[e, 3]
        s2 = math.sqrt(2.0) * sigma[e]
        g0 = math.erf(half / s2)
        dx, dy = x1 - x0, y1 - y0
        ll = dx * dx + dy * dy
        c0 = max(0, int(math.floor(min(x0, x1) - reach)))
        c1 = min(w - 1, int(math.ceil(max(x0, x1) + reach)))
        r0 = max(0, int(math.floor(min(y0, y1) - reach)))
        r1 = min(h - 1, int(math.ceil(max(y0, y1) + reach)))
        b = brightness[e]
        if not (b > 0.0 and g0 > 0.0):
            log_peak = math.inf  # never skip
        else:
            log_peak = math.log(b) - math.log(g0)
        log_tail = log_peak + math.log(2.0 * half / s2) - _LOG_SQRT_PI + _LOG_MARGIN
        log_floor = log_peak + _LOG_ROUNDING_FLOOR
        for r in range(r0, r1 + 1):
            ca, cb = _row_span(r, x0, y0, x1, y1, reach, c0, c1)
            for c in range(ca, cb + 1):
                if nearest[r, c] == e:
                    continue
                d = _segment_distance(c - x0, r - y0, dx, dy, ll)
                if d > reach:
                    continue
                a = (d - half) / s2
                if a > 0.0 and log_tail - a * a <= log_signal[r, c] and log_floor <= log_signal[r, c]:
                    continue  # this segment's value is at most the maximum so far (see Notes)
                g = 0.5 * (math.erf((half - d) / s2) + math.erf((half + d) / s2)) / g0
                v = b * g
                if v > signal[r, c]:
                    signal[r, c] = v
                    log_signal[r, c] = math.log(v)
    return dist, signal


@njit(cache=True, inline="always")
def _segment_distance(px, py, dx, dy, ll):  # pragma: no cover - numba
    """Distance from ``(px, py)`` (relative to the segment's start) to the segment ``(dx, dy)``, ``ll = |d|²``."""
    t = 0.0
    if ll > 0.0:
        t = (px * dx + py * dy) / ll
        t = min(1.0, max(0.0, t))
    qx, qy = px - t * dx, py - t * dy
    return math.sqrt(qx * qx + qy * qy)


@njit(cache=True, inline="always")
def _row_span(r, x0, y0, x1, y1, reach, c0, c1):  # pragma: no cover - numba
    """Columns of row ``r`` (within ``c0..c1``) that may lie within ``reach`` of a segment.

    A pixel within ``reach`` has a nearest point ``q`` on the segment with
    ``|x - q_x| <= sqrt(reach² - g²)``, ``g`` the row's distance from the segment's y-range, and
    ``q_x`` within the segment's x-range: a superset of the pixels in reach (widened by a pixel
    against rounding), about a third fewer than the bounding box for short pieces.
    """
    g = max(0.0, min(y0, y1) - r, r - max(y0, y1))
    half_width = math.sqrt(max(0.0, reach * reach - g * g))
    ca = max(c0, int(math.floor(min(x0, x1) - half_width)) - 1)
    cb = min(c1, int(math.ceil(max(x0, x1) + half_width)) + 1)
    return ca, cb


@njit(cache=True)
def add_spots(image, xy, amplitude, cov, reach):  # pragma: no cover - numba
    """Add a Gaussian spot ``amplitude_k * exp(-d^T C^-1 d / 2)`` centred on every ``xy[k]``.

    Parameters
    ----------
    image : (H, W) float64
        Added to in place.
    xy : (K, 2) float64
        Spot centres (x = col, y = row).
    amplitude : (K,) float64
        Peak value of every spot.
    cov : (3,) float64
        ``cxx, cxy, cyy`` of the spot's covariance matrix C (positive definite), px².
    reach : float
        Pixels farther than ``reach`` (px) from a centre, along either axis, are left as they are.
    """
    h, w = image.shape
    det = cov[0] * cov[2] - cov[1] * cov[1]
    ixx, ixy, iyy = cov[2] / det, -cov[1] / det, cov[0] / det
    for k in range(xy.shape[0]):
        x0, y0, a = xy[k, 0], xy[k, 1], amplitude[k]
        c0 = max(0, int(math.floor(x0 - reach)))
        c1 = min(w - 1, int(math.ceil(x0 + reach)))
        r0 = max(0, int(math.floor(y0 - reach)))
        r1 = min(h - 1, int(math.ceil(y0 + reach)))
        for r in range(r0, r1 + 1):
            dy = r - y0
            for c in range(c0, c1 + 1):
                dx = c - x0
                q = ixx * dx * dx + 2.0 * ixy * dx * dy + iyy * dy * dy
                image[r, c] += a * math.exp(-0.5 * q)
    return image


@njit(cache=True)
def fill_polygons(labels, xy, offsets, values):  # pragma: no cover - numba
    """Write ``values[k]`` into every pixel whose centre lies inside polygon ``k``.

    Parameters
    ----------
    labels : (H, W) int32
        Written in place; pixels outside every polygon are left as they are.
    xy : (M, 2) float64
        Polygon vertices, concatenated, in pixel coordinates (x = col, y = row).
    offsets : (K+1,) int64
        Polygon ``k`` is ``xy[offsets[k]:offsets[k+1]]``.
    values : (K,) int32
        Label of every polygon.

    Notes
    -----
    Even-odd (crossing number) rule on pixel centres; polygons are assumed not to overlap,
    so a pixel centre exactly on a shared edge goes to one of the two (it is a junction
    pixel anyway once junctions at least 1 px wide are drawn).

    Scanline form of the rule: on every row the crossings ``xc`` of the polygon's edges are
    computed once (the same expression as a per-pixel test) and sorted; a pixel centre ``x``
    is inside when an odd number of them satisfy ``x < xc``. The pixels filled are exactly
    those of the per-pixel test (:func:`fill_polygons_reference`), in O(edges + pixels) per
    row instead of O(edges x pixels).
    """
    h, w = labels.shape
    cross = np.empty(max(xy.shape[0], 1))
    for k in range(offsets.size - 1):
        s, t = offsets[k], offsets[k + 1]
        xmin, xmax = xy[s, 0], xy[s, 0]
        ymin, ymax = xy[s, 1], xy[s, 1]
        for i in range(s, t):
            xmin = min(xmin, xy[i, 0])
            xmax = max(xmax, xy[i, 0])
            ymin = min(ymin, xy[i, 1])
            ymax = max(ymax, xy[i, 1])
        c0 = max(0, int(math.ceil(xmin)))
        c1 = min(w - 1, int(math.floor(xmax)))
        r0 = max(0, int(math.ceil(ymin)))
        r1 = min(h - 1, int(math.floor(ymax)))
        if c1 < c0:
            continue
        for r in range(r0, r1 + 1):
            y = float(r)
            n = 0
            j = t - 1
            for i in range(s, t):
                yi, yj = xy[i, 1], xy[j, 1]
                if (yi > y) != (yj > y):
                    cross[n] = xy[i, 0] + (y - yi) * (xy[j, 0] - xy[i, 0]) / (yj - yi)
                    n += 1
                j = i
            if n == 0:
                continue
            xs = np.sort(cross[:n])
            # above: crossings with x < xc, i.e. those not <= x; walk the columns left to right
            p = 0
            for c in range(c0, c1 + 1):
                x = float(c)
                while p < n and xs[p] <= x:
                    p += 1
                if (n - p) % 2 == 1:
                    labels[r, c] = values[k]
    return labels


@njit(cache=True)
def fill_polygons_reference(labels, xy, offsets, values):  # pragma: no cover - numba
    """:func:`fill_polygons` by the per-pixel crossing test (the definition; for tests)."""
    h, w = labels.shape
    for k in range(offsets.size - 1):
        s, t = offsets[k], offsets[k + 1]
        xmin, xmax = xy[s, 0], xy[s, 0]
        ymin, ymax = xy[s, 1], xy[s, 1]
        for i in range(s, t):
            xmin = min(xmin, xy[i, 0])
            xmax = max(xmax, xy[i, 0])
            ymin = min(ymin, xy[i, 1])
            ymax = max(ymax, xy[i, 1])
        c0 = max(0, int(math.ceil(xmin)))
        c1 = min(w - 1, int(math.floor(xmax)))
        r0 = max(0, int(math.ceil(ymin)))
        r1 = min(h - 1, int(math.floor(ymax)))
        for r in range(r0, r1 + 1):
            y = float(r)
            for c in range(c0, c1 + 1):
                x = float(c)
                inside = False
                j = t - 1
                for i in range(s, t):
                    yi, yj = xy[i, 1], xy[j, 1]
                    if (yi > y) != (yj > y):
                        xc = xy[i, 0] + (y - yi) * (xy[j, 0] - xy[i, 0]) / (yj - yi)
                        if x < xc:
                            inside = not inside
                    j = i
                if inside:
                    labels[r, c] = values[k]
    return labels


@njit(cache=True)
def junction_field_reference(shape_hw, segments, brightness, line_width, sigma, reach):  # pragma: no cover - numba
    """:func:`junction_field` evaluating every (pixel, segment) pair in reach (the definition; for tests)."""
    h, w = shape_hw[0], shape_hw[1]
    dist = np.full((h, w), np.inf)
    signal = np.zeros((h, w))
    half = 0.5 * line_width
    for e in range(segments.shape[0]):
        x0, y0, x1, y1 = segments[e, 0], segments[e, 1], segments[e, 2], segments[e, 3]
        s2 = math.sqrt(2.0) * sigma[e]
        g0 = math.erf(half / s2)
        dx, dy = x1 - x0, y1 - y0
        ll = dx * dx + dy * dy
        c0 = max(0, int(math.floor(min(x0, x1) - reach)))
        c1 = min(w - 1, int(math.ceil(max(x0, x1) + reach)))
        r0 = max(0, int(math.floor(min(y0, y1) - reach)))
        r1 = min(h - 1, int(math.ceil(max(y0, y1) + reach)))
        b = brightness[e]
        for r in range(r0, r1 + 1):
            for c in range(c0, c1 + 1):
                px, py = c - x0, r - y0
                t = 0.0
                if ll > 0.0:
                    t = (px * dx + py * dy) / ll
                    t = min(1.0, max(0.0, t))
                qx, qy = px - t * dx, py - t * dy
                d = math.sqrt(qx * qx + qy * qy)
                if d > reach:
                    continue
                if d < dist[r, c]:
                    dist[r, c] = d
                g = 0.5 * (math.erf((half - d) / s2) + math.erf((half + d) / s2)) / g0
                v = b * g
                if v > signal[r, c]:
                    signal[r, c] = v
    return dist, signal
