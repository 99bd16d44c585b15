"""Mondrian conformal intervals: one quantile per interval group (predicted phase x predicted
cell-size spread), so that coverage holds within each group and not only over the whole prior."""

import numpy as np
import pandas as pd
import pytest

from cvtinfer.inference.model import MIN_GROUP, SPREAD_SPLIT, fit_model, interval_groups
from cvtinfer.inference.validation import calibrate_intervals


def test_groups_are_phase_and_spread_from_the_predictions():
    g = interval_groups(np.array([0.9, 0.2, 0.5, 0.1]), np.array([0.3, 0.05, SPREAD_SPLIT, 0.2]))
    assert g.tolist() == ["solid/spread", "fluid/uniform", "solid/uniform", "fluid/spread"]
    assert interval_groups(np.array([0.7, 0.3])).tolist() == ["solid", "fluid"]


def _world(n, rng):
    """Truth p0_eff, a noisy observable whose noise is 3x larger where cells are polydisperse."""
    t = pd.DataFrame({"p0": rng.uniform(3.6, 4.2, n), "e": rng.uniform(0, 0.3, n), "view": "img",
                      "seed": np.arange(n), "sigma_area": rng.choice([0.02, 0.35], n)})
    t["p0_eff"] = t.p0 / (1 + t.e)
    noise = np.where(t.sigma_area > SPREAD_SPLIT, 0.06, 0.02)
    t["mean_p"] = t.p0_eff + noise * rng.standard_normal(n)
    t["area_cv"] = t.sigma_area + 0.01 * rng.standard_normal(n)
    t["var_p"] = 0.01 + 0.01 * t.e + 0.002 * rng.standard_normal(n)
    return t


def _coverage(model, test, t="p0_eff"):
    pred = model.predict(test)
    inside = (test[t].to_numpy() >= pred[f"{t}_low"].to_numpy()) & (test[t].to_numpy() <= pred[f"{t}_high"].to_numpy())
    spread = test["sigma_area"].to_numpy() > SPREAD_SPLIT
    return inside[spread].mean(), inside[~spread].mean()


def test_group_quantiles_even_out_coverage_on_fresh_tissues():
    rng = np.random.default_rng(0)
    lib, test = _world(1600, rng), _world(4000, rng)
    feats = ["mean_p", "area_cv", "var_p"]
    targets = ("e", "p0", "p0_eff", "sigma_area")
    # the kNN normaliser sees the local spread only partly: one global quantile under-covers the
    # noisy (polydisperse) half and over-covers the clean half
    cal = calibrate_intervals(lib, method="knn", features=feats, targets=targets)
    assert set(cal["q_group"]["p0_eff"]) <= {"solid/spread", "solid/uniform", "fluid/spread", "fluid/uniform"}
    assert all(np.isfinite(v) and v > 0 for g in cal["q_group"].values() for v in g.values())
    global_only = {k: v for k, v in cal.items() if k != "q_group"}
    spread_g, uniform_g = _coverage(fit_model(lib, method="knn", features=feats, targets=targets,
                                              calibration=global_only), test)
    spread_m, uniform_m = _coverage(fit_model(lib, method="knn", features=feats, targets=targets,
                                              calibration=cal), test)
    assert spread_g < 0.88 and uniform_g > 0.92  # the unevenness the groups are for (0.87 vs 0.94 here)
    assert abs(spread_m - 0.9) < abs(spread_g - 0.9)
    assert abs(spread_m - uniform_m) < abs(spread_g - uniform_g)
    assert 0.85 <= spread_m <= 0.95 and 0.85 <= uniform_m <= 0.95


def test_small_groups_keep_the_global_quantile():
    rng = np.random.default_rng(1)
    lib = _world(MIN_GROUP + 50, rng)  # too few rows for every group to get its own quantile
    cal = calibrate_intervals(lib, method="knn", features=["mean_p", "area_cv", "var_p"],
                              targets=("e", "p0", "p0_eff", "sigma_area"))
    for groups in cal["q_group"].values():
        assert len(groups) >= 2
    m = fit_model(lib, method="knn", features=["mean_p", "area_cv", "var_p"], targets=("e", "p0", "p0_eff", "sigma_area"),
                  calibration=cal)
    pred = m.predict(lib.head(50))
    assert np.isfinite(pred[["p0_eff_low", "p0_eff_high"]].to_numpy()).all()
    assert (pred["p0_eff_low"] <= pred["p0_eff"]).all() and (pred["p0_eff"] <= pred["p0_eff_high"]).all()


def test_a_card_calibration_without_groups_reads_as_before():
    rng = np.random.default_rng(2)
    lib = _world(400, rng)
    feats = ["mean_p", "area_cv", "var_p"]
    cal = calibrate_intervals(lib, method="knn", features=feats)
    old = {k: v for k, v in cal.items() if k != "q_group"}
    a = fit_model(lib, method="knn", features=feats, calibration=old).predict(lib.head(20))
    b = fit_model(lib, method="knn", features=feats, calibration={**old, "q_group": {}}).predict(lib.head(20))
    pd.testing.assert_frame_equal(a, b)
    with pytest.raises(KeyError):
        _ = cal["q_group"]["sigma_area"]  # a library that does not infer sigma_area has no spread groups
