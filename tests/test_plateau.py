"""The plateau criterion (cvtinfer.calibration.plateau) on series with known answers, and as the
stop criterion of a simulation."""

import numpy as np
import pytest

import sim
from cvtinfer.calibration.plateau import DEFAULT_TOL, OBSERVABLES, Plateau, plateaued

STEPS = np.arange(1, 201) * 500.0
TOL = {"x": 0.002}


def first_stop(series, steps=STEPS, **kw):
    """Phase step of the first check at which the criterion says stop (None: never)."""
    kw = {"tol": TOL, **kw}
    for m in range(1, len(steps) + 1):
        if plateaued(steps[:m], {k: v[:m] for k, v in series.items()}, **kw):
            return steps[m - 1]
    return None


def test_exponential_relaxation_stops_once_the_drift_is_below_the_floor():
    tau = 8000.0
    x = 4.0 + 0.3 * np.exp(-STEPS / tau)
    stop = first_stop({"x": x}, min_steps=20000)
    # the drift across the window (s/2, s] is ~0.3 (e^{-5s/8tau} - e^{-7s/8tau}): below 0.002 from s ~ 7.6 tau
    assert 7.0 * tau <= stop <= 8.5 * tau
    assert abs(x[STEPS == stop][0] - 4.0) < 0.002  # what is left is below the floor


def test_a_steady_drift_is_caught_once_the_window_resolves_it():
    """A trend of rate r moves the window's halves apart by r s / 4: it is seen from s > 4 tol / r,
    so min_steps sets the slowest trend the criterion catches."""
    x = 4.0 - 1e-6 * STEPS
    assert first_stop({"x": x}, min_steps=10000) is None
    assert first_stop({"x": x}) < 8000  # earlier, the window is too short to tell it from a plateau


def test_stationary_noise_stops_as_soon_as_the_window_is_full():
    rng = np.random.default_rng(0)
    x = 4.0 + 0.02 * rng.standard_normal(len(STEPS))  # noise 10x the floor: k sigma sqrt(4/n) decides
    stop = first_stop({"x": x}, min_checks=4)
    assert stop is not None and stop <= 20 * 500
    stops = [first_stop({"x": 4.0 + 0.02 * np.random.default_rng(s).standard_normal(len(STEPS))}) for s in range(20)]
    assert sum(s is not None for s in stops) >= 19


def test_a_drift_well_above_the_noise_is_seen():
    rng = np.random.default_rng(1)
    x = 4.0 + 0.002 * rng.standard_normal(len(STEPS)) - 2e-6 * STEPS  # 0.05 over the window, noise 0.002
    assert first_stop({"x": x}, min_steps=10000) is None


def test_every_observable_must_plateau():
    flat = np.full(len(STEPS), 0.1)
    slow = 0.1 + 0.3 * np.exp(-STEPS / 30000.0)
    assert first_stop({"x": flat}) == 3500.0  # min_checks: 4 checks in (s/2, s] first at s = 3500
    assert first_stop({"x": flat, "y": slow}, tol={"x": 0.002, "y": 0.002}) is None  # y still drifts at the end


def test_min_steps_and_min_checks():
    flat = {"x": np.full(len(STEPS), 1.0)}
    assert first_stop(flat, min_steps=20000) == 20000
    assert first_stop(flat, min_checks=10) == 9500  # (4750, 9500] holds ten checks
    assert not plateaued([], {"x": []}, tol=TOL)
    assert not plateaued(STEPS[:10], {"x": np.r_[np.ones(9), np.nan]}, tol=TOL)


def test_plateau_needs_known_observables():
    with pytest.raises(ValueError, match="unknown observable"):
        Plateau(tol={"mean_p": 0.01, "speed": 1.0})
    with pytest.raises(ValueError, match="at least one"):
        Plateau(tol={})
    assert set(DEFAULT_TOL) == set(OBSERVABLES)


def test_plateau_stops_a_cyclic_simulation_on_a_whole_cycle():
    scene = sim.scenes.cyclic(p0=4.6, e=0.1, seed=3, n_cells=36, prep_motility_steps=300, prep_relax_steps=200,
                              cycles=400)
    crit = Plateau(min_steps=2000)
    t = sim.simulate(scene, stop=crit, every=250)
    assert t.meta["stopped_early"] and crit.steps is not None and crit.steps % 50 == 0
    assert t.meta["steps"] == 500 + crit.steps < scene.total_steps
    assert [h["phase_step"] for h in crit.history] == list(range(250, crit.steps + 1, 250))
    # the stopped tissue is the scene run for exactly that many cycles
    short = sim.simulate(sim.scenes.cyclic(p0=4.6, e=0.1, seed=3, n_cells=36, prep_motility_steps=300,
                                           prep_relax_steps=200, cycles=crit.steps // 50))
    np.testing.assert_array_equal(t.vertices, short.vertices)
