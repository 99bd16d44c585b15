"""``np.percentile`` and ``np.quantile`` of an image without partitioning the whole image (private).

The front end takes a few tail percentiles of every image (normalisation, ridge scale, vertex
fit), and ``np.percentile`` partitions a copy of the whole array for each call: a tenth of a raw
image's measurement. :func:`percentile` finds the same order statistics among the few pixels
between two thresholds read off a strided sample, then interpolates them exactly as numpy's
``"linear"`` method does (the same operations in the same dtypes), so the values are the ones
``np.percentile`` gives, bit for bit (``tests/test_order.py``; each process checks it once against
the numpy it runs with, and uses numpy alone if they differ). Where the sample's thresholds do
not bracket an order statistic, or the array is small or not plain floats without NaN, it calls
``np.percentile`` itself.
"""

from __future__ import annotations

import numpy as np

#: Arrays smaller than this are left to np.percentile (partitioning them is cheap).
MIN_SIZE = 16384
#: Size of the strided sample that sets the thresholds.
SAMPLE = 4096


def _order_statistics(a: np.ndarray, ranks: tuple[int, int], sorted_sample: np.ndarray) -> np.ndarray | None:
    """``np.sort(a)[list(ranks)]`` from the pixels between two thresholds, or None if they miss."""
    n, m = a.size, sorted_sample.size
    slack = 4.0 / np.sqrt(m) + 2.0 / m  # sampling error of a rank fraction, with room
    lo_f, hi_f = ranks[0] / n - slack, (ranks[1] + 1) / n + slack
    lo = sorted_sample[int(np.floor(lo_f * m))] if lo_f > 0 else None
    hi = sorted_sample[min(int(np.ceil(hi_f * m)), m - 1)] if hi_f < 1 else None
    if lo is None and hi is None:
        return None
    if lo is None:
        inside = a <= hi
        below = 0
    elif hi is None:
        inside = a >= lo
        below = n - int(np.count_nonzero(inside))
    else:
        inside = (a >= lo) & (a <= hi)
        below = int(np.count_nonzero(a < lo))
    cand = a[inside]
    k0, k1 = ranks[0] - below, ranks[1] - below
    if k0 < 0 or k1 >= cand.size:  # the thresholds did not bracket the ranks
        return None
    cand.partition((k0, k1))
    return cand[[k0, k1]]


def percentile(a, q):
    """``np.percentile(a, q)`` (linear interpolation, whole array), the same values.

    Parameters
    ----------
    a : array_like of float
    q : float or sequence of float
        Percentiles in [0, 100].

    Returns
    -------
    float or ndarray
        As ``np.percentile(a, q)`` returns it (dtype included).
    """
    return _quantile(a, q, np.true_divide(q, 100), np.percentile)


def quantile(a, q):
    """``np.quantile(a, q)`` (linear interpolation, whole array), the same values (see :func:`percentile`)."""
    return _quantile(a, q, np.asanyarray(q), np.quantile)


_agrees_with_numpy: bool | None = None


def _check_against_numpy() -> bool:
    """Once per process: does this numpy interpolate as :func:`_quantile` does? (else numpy alone)."""
    global _agrees_with_numpy
    if _agrees_with_numpy is None:
        _agrees_with_numpy = True  # the check itself runs the fast path
        ok = False
        try:
            rng = np.random.default_rng(0)
            ok = True
            for dtype in (np.float32, np.float64):
                x = rng.random(MIN_SIZE + 7).astype(dtype)
                for q in (0.5, 99.8, [1.0, 99.5]):
                    a, b = percentile(x, q), np.percentile(x, q)
                    ok &= (bool(np.array_equal(a, b)) and np.asarray(a).dtype == np.asarray(b).dtype
                           and type(a) is type(b))
        finally:
            _agrees_with_numpy = ok
    return _agrees_with_numpy


def _quantile(a, q, quantiles, fallback):
    arr = np.asarray(a)
    weak_q = type(q) in (int, float)
    if arr.size < MIN_SIZE or arr.dtype not in (np.float32, np.float64) or np.ndim(q) > 1:
        return fallback(arr, q)
    if not _check_against_numpy():  # a numpy whose linear method differs: its own answer
        return fallback(arr, q)
    flat = arr.reshape(-1)
    if not (np.isfinite(flat.max()) and np.isfinite(flat.min())):  # NaN or inf: numpy's own rules
        return fallback(arr, q)
    if quantiles.dtype not in (np.float32, np.float64):  # integer or float16 q: numpy's own paths
        return fallback(arr, q)
    if not (np.all(quantiles >= 0) and np.all(quantiles <= 1)):
        return fallback(arr, q)  # let numpy raise its error
    n = flat.size
    virtual = np.asanyarray((n - 1) * quantiles)  # numpy's virtual index of the linear method
    previous = np.floor(virtual)
    sample = np.sort(flat[:: max(1, n // SAMPLE)])
    lows, highs = [], []
    for v, p in zip(np.atleast_1d(virtual), np.atleast_1d(previous)):
        i = int(min(max(p, 0), n - 1))
        j = int(min(i + 1, n - 1))
        if v >= n - 1:
            i = j = n - 1
        stats = _order_statistics(flat, (i, j), sample)
        if stats is None:
            return fallback(arr, q)
        lows.append(stats[0])
        highs.append(stats[1])
    prev_v = np.array(lows, dtype=arr.dtype).reshape(np.shape(virtual))
    next_v = np.array(highs, dtype=arr.dtype).reshape(np.shape(virtual))
    # the interpolation weight as numpy computes it (where the index is past the end both values
    # are the maximum and the weight does not matter)
    gamma = np.asanyarray(np.where(virtual >= n - 1, 0.0, virtual - previous), dtype=virtual.dtype)
    if weak_q:
        gamma = float(gamma)
    # numpy's _lerp, operation for operation
    diff = next_v - prev_v
    out = np.asanyarray(np.add(prev_v, diff * gamma))
    np.subtract(next_v, diff * (1 - gamma), out=out, where=np.asanyarray(gamma) >= 0.5, casting="unsafe",
                dtype=type(out.dtype))
    return out[()] if out.ndim == 0 else out
