"""The paper scripts' own arithmetic: effective shape indices, sweep tables, collapse scores.

``benchmarks/paper/`` is not a package; its modules are loaded from their files. Nothing here
simulates (the sweeps themselves are benchmarks, not tests).
"""

from __future__ import annotations

import importlib
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import integrate

PAPER = Path(__file__).resolve().parents[1] / "benchmarks" / "paper"


@pytest.fixture(scope="module")
def paper(tmp_path_factory):
    sys.path.insert(0, str(PAPER))
    try:
        mods = {name: importlib.import_module(name) for name in ("_common", "_collapse", "fig2_cyclic", "sweeps")}
        yield mods
    finally:
        sys.path.remove(str(PAPER))


def stretch(t, e):
    """The cyclic protocol: s(t) = 1 + (e/2)(1 - cos 2πt), period 1."""
    return 1.0 + 0.5 * e * (1.0 - np.cos(2.0 * np.pi * t))


@pytest.mark.parametrize("e", [0.05, 0.2, 0.5, 1.0])
def test_fast_cycle_p0_eff_is_the_mean_of_one_over_s(paper, e):
    # independent: quadrature of <1/s> over one period
    mean_inv, _ = integrate.quad(lambda t: 1.0 / stretch(t, e), 0.0, 1.0, epsabs=1e-13)
    p0 = 4.5
    assert paper["fig2_cyclic"].p0_eff_fast(p0, e) == pytest.approx(p0 * mean_inv, rel=1e-10)
    # the paper's e/2 is the first-order expansion: p0/(1 + <s> - 1)
    mean_s, _ = integrate.quad(lambda t: stretch(t, e), 0.0, 1.0)
    assert paper["fig2_cyclic"].p0_eff_half(p0, e) == pytest.approx(p0 / mean_s, rel=1e-12)
    # and the two differ at second order in e: (1 + e/2)/sqrt(1 + e) - 1 = e^2/8 + O(e^3)
    gap = paper["fig2_cyclic"].p0_eff_fast(p0, e) / paper["fig2_cyclic"].p0_eff_half(p0, e) - 1.0
    assert 0 < gap < e * e / 8.0
    if e <= 0.05:
        assert gap == pytest.approx(e * e / 8.0, rel=0.05)


def test_issue_numbers_for_p0_4_5_e_0_2(paper):
    f = paper["fig2_cyclic"]
    assert round(float(f.p0_eff_fast(4.5, 0.2)), 4) == 4.1079
    assert round(float(f.p0_eff_half(4.5, 0.2)), 4) == 4.0909
    # the largest gap in 1 + e_eff over the paper's range e <= 0.5 is 2.1 %, at e = 0.5: from the
    # helpers on a fine grid, not from the formula
    es = np.linspace(0.0, 0.5, 501)
    gap = f.p0_eff_fast(4.5, es) / f.p0_eff_half(4.5, es) - 1.0
    assert int(np.argmax(gap)) == len(es) - 1 and gap.max() == pytest.approx(0.0206, abs=1e-4)


def test_simulator_surrogate_matches_the_fast_cycle_average(paper):
    import sim

    for e in (0.1, 0.3, 0.5):
        eh = sim.CyclicSurrogate(e).static_e
        assert 4.2 / (1 + eh) == pytest.approx(float(paper["fig2_cyclic"].p0_eff_fast(4.2, e)), rel=1e-12)


def test_grid_includes_both_ends(paper):
    g = paper["_common"].grid
    assert g(3.7, 4.5, 0.1) == [3.7, 3.8, 3.9, 4.0, 4.1, 4.2, 4.3, 4.4, 4.5]
    assert g(0.0, 0.5, 0.1)[-1] == 0.5
    assert len(g(3.7, 4.5, 0.05)) == 17


def test_sweep_rows_round_trip(paper, tmp_path):
    c = paper["_common"]
    rows = [{"scene": "static", "p0": 4.0, "e": 0.1, "seed": 2, "mean_p": 3.9, "status": "ok"},
            {"scene": "static", "p0": 3.8, "e": 0.0, "seed": 1, "mean_p": 3.81, "status": "ok",
             "extra": 7}]
    path = tmp_path / "sweep.csv"
    c.write_rows(path, rows)
    back = c.read_rows(path)
    assert [(r["p0"], r["seed"]) for r in back] == [(3.8, 1), (4.0, 2)]     # sorted by key
    assert back[0]["extra"] == 7.0 and back[1]["extra"] == ""
    assert isinstance(back[0]["seed"], int) and back[0]["scene"] == "static"
    assert not list(tmp_path.glob("*.tmp*"))                               # written atomically


def test_run_sweep_uses_the_cache_and_never_simulates_cached_points(paper, tmp_path):
    c = paper["_common"]
    path = tmp_path / "sweep.csv"
    c.write_rows(path, [{"scene": "none", "p0": 3.9, "e": 0.0, "seed": 1, "status": "ok", "mean_p": 3.9}])
    pts = [{"scene": "none", "p0": 3.9, "e": 0.0, "seed": 1, "keep": True}]
    rows = c.run_sweep(path, pts)            # network file absent: still not re-simulated
    assert len(rows) == 1 and rows[0]["mean_p"] == 3.9
    assert c.run_sweep(path, [{"scene": "none", "p0": 4.0, "e": 0.0, "seed": 1}], plot_only=True) == []


def test_grouped_mean_and_standard_error(paper):
    rows = [{"p0": 4.0, "v": 1.0}, {"p0": 4.0, "v": 3.0}, {"p0": 3.9, "v": 5.0}]
    g = paper["_common"].grouped(rows, ("p0",), "v")
    assert list(g) == [(3.9,), (4.0,)]
    assert g[(4.0,)] == (2.0, pytest.approx(1.0), 2)      # s.d. sqrt(2) / sqrt(2)
    assert g[(3.9,)] == (5.0, 0.0, 1)


def test_collapse_rms_against_an_exact_curve(paper):
    col = paper["_collapse"]
    rx = np.linspace(3.7, 4.5, 9)
    ry = 0.3 * (rx - 3.6)
    x = np.array([3.75, 4.05, 4.4, 5.0])               # the last lies outside the curve: ignored
    y = 0.3 * (x - 3.6) + np.array([0.01, -0.01, 0.0, 9.0])
    rms, n = col.rms_to_curve(x, y, rx, ry, np.ones(4, bool))
    assert n == 3 and rms == pytest.approx(math.sqrt(2e-4 / 3), rel=1e-12)


def test_nearest_neighbour_across_seeds_never_matches_its_own_seed(paper):
    col = paper["_collapse"]
    rows = []
    for seed, shift in ((1, 0.0), (2, 0.001)):
        for p0 in (3.8, 4.2):
            for e in (0.0, 0.2):
                rows.append({"seed": seed, "p0": p0, "e": e, "mean_p": p0 / (1 + e) + shift,
                             "p6": 0.5 + p0 / 10 + shift})
    pred = col.nearest_neighbour_e(rows)
    # every tissue finds its twin of the other seed, so (p0, e) is recovered exactly
    np.testing.assert_allclose(pred, [[r["p0"], r["e"]] for r in rows])
    # with one seed it is leave-one-out: a tissue never predicts itself
    single = [r for r in rows if r["seed"] == 1]
    pred1 = col.nearest_neighbour_e(single)
    assert not np.any(np.all(pred1 == [[r["p0"], r["e"]] for r in single], axis=1))


def test_quick_sweeps_are_small(paper):
    s = paper["sweeps"]
    assert all(p["overrides"]["n_cells"] == 64 for p in s.cyclic_points(True))
    assert len(s.cyclic_points(True)) == 15 and len(s.cyclic_points(False)) == 108
    # surrogate sweep: one static_surrogate and one static(e/2) tissue per cyclic e > 0 point
    pts = s.surrogate_points(False)
    assert {p["scene"] for p in pts} == {"static_surrogate", "static"}
    assert sorted({p["e"] for p in pts if p["scene"] == "static"}) == [0.05, 0.1, 0.15, 0.2, 0.25]
