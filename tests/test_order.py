"""cvtinfer.front._order gives np.percentile's and np.quantile's values bit for bit, faster."""

from __future__ import annotations

import numpy as np
import pytest

from cvtinfer.front._order import MIN_SIZE, percentile, quantile


def _same(a, b):
    return np.array_equal(a, b, equal_nan=True) and np.asarray(a).dtype == np.asarray(b).dtype and type(a) is type(b)


def _arrays(rng):
    for n in (MIN_SIZE, 20_011, 250_000):
        for x in (rng.random(n), rng.normal(size=n), rng.lognormal(size=n),
                  np.round(rng.random(n) * 20) / 20,              # many ties
                  np.clip(rng.normal(size=n), -0.5, 1.0),          # saturated at both ends
                  np.zeros(n)):                                    # all equal
            yield x
            yield x.astype(np.float32)


@pytest.mark.parametrize("q", [0.5, 1.0, 98.0, 99.5, 99.8, 50.0, 0.0, 100.0, 37, [0.5, 99.8], [1.0, 99.5],
                               (0.0, 100.0), [12.5]])
def test_percentile_is_numpys_bit_for_bit(q):
    rng = np.random.default_rng(0)
    for x in _arrays(rng):
        assert _same(percentile(x, q), np.percentile(x, q)), (x.dtype, x.size, q)
        img = x[: (x.size // 128) * 128].reshape(-1, 128)   # images too
        assert _same(percentile(img, q), np.percentile(img, q))


@pytest.mark.parametrize("q", [0.98, 0.5, [0.1, 0.9], 0.0, 1.0, 1])
def test_quantile_is_numpys_bit_for_bit(q):
    rng = np.random.default_rng(1)
    for x in _arrays(rng):
        assert _same(quantile(x, q), np.quantile(x, q)), (x.dtype, x.size, q)


def test_what_it_does_not_handle_goes_to_numpy():
    x = np.random.default_rng(2).random(50_000)
    small = x[:100]
    assert _same(percentile(small, 90.0), np.percentile(small, 90.0))
    ints = (x * 1000).astype(np.int64)
    assert _same(percentile(ints, 90.0), np.percentile(ints, 90.0))
    with_nan = x.copy()
    with_nan[7] = np.nan
    assert np.isnan(percentile(with_nan, 90.0)) and np.isnan(np.percentile(with_nan, 90.0))
    with_inf = x.copy()
    with_inf[7] = np.inf
    with np.errstate(invalid="ignore"):  # numpy's own inf - inf at the top
        assert _same(percentile(with_inf, [50.0, 100.0]), np.percentile(with_inf, [50.0, 100.0]))
    with pytest.raises(ValueError):
        percentile(x, 101.0)
    with pytest.raises(ValueError):
        quantile(x, -0.1)


def test_integer_and_float16_quantiles_are_numpys():
    x = np.random.default_rng(5).random(80_000).astype(np.float32)
    for q in ([0, 1], np.int64(1), 1):
        assert _same(quantile(x, q), np.quantile(x, q)), q
    with np.errstate(over="ignore", invalid="ignore"):  # numpy's own float16 index overflows to nan
        assert _same(percentile(x, np.float16(50)), np.percentile(x, np.float16(50)))


def test_it_does_not_modify_its_input():
    x = np.random.default_rng(3).random(40_000).astype(np.float32)
    before = x.copy()
    percentile(x, [0.5, 99.8])
    assert np.array_equal(x, before)


def test_a_numpy_that_interpolates_otherwise_is_left_to_itself(monkeypatch):
    import cvtinfer.front._order as O

    monkeypatch.setattr(O, "_agrees_with_numpy", None)
    assert O._check_against_numpy() is True  # this numpy: the fast path is exact
    monkeypatch.setattr(O, "_agrees_with_numpy", False)
    calls = []
    monkeypatch.setattr(O, "_order_statistics", lambda *a: calls.append(1))
    x = np.random.default_rng(4).random(50_000)
    assert _same(O.percentile(x, 99.0), np.percentile(x, 99.0)) and not calls
