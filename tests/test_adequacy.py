"""The adequacy test: a joint distance in whitened feature space and a posterior predictive check."""

import numpy as np
import pandas as pd
import pytest

from cvtinfer.inference.adequacy import Adequacy


def _world(n=1500, seed=0):
    """Library tissues with a known joint structure: b follows a closely, c follows theta."""
    rng = np.random.default_rng(seed)
    theta = rng.uniform(0.0, 1.0, n)
    a = rng.normal(size=n)
    return pd.DataFrame({"theta": theta, "seed": np.arange(n), "n_cells": 200,
                         "mean_p": a, "var_p": a + 0.05 * rng.normal(size=n),
                         "area_cv": 0.2 + 0.1 * theta + 0.01 * rng.normal(size=n)})


FEATURES = ["mean_p", "var_p", "area_cv"]


@pytest.fixture(scope="module")
def world():
    lib = _world()
    ad = Adequacy.fit(lib, FEATURES, targets=("theta",), k=10)
    oof = pd.DataFrame({"theta_pred": lib["theta"], "theta_low": lib["theta"] - 0.05, "theta_high": lib["theta"] + 0.05})
    cal = ad.calibrate(lib, oof)
    return lib, Adequacy.fit(lib, FEATURES, targets=("theta",), k=10, calibration=cal), cal


def test_flags_about_one_percent_of_held_out_in_model_tissues(world):
    _, ad, cal = world
    fresh = _world(n=600, seed=1)
    flagged = np.mean([ad.distance(r) > cal["distance_threshold"] for r in fresh.to_dict("records")])
    assert flagged < 0.04


def test_a_joint_mismatch_is_flagged_although_every_feature_is_in_range(world):
    lib, ad, cal = world
    row = {"mean_p": 1.0, "var_p": -1.0, "area_cv": 0.25}  # each value common, the pair never seen
    for f in ("mean_p", "var_p"):
        assert lib[f].min() < row[f] < lib[f].max()
    assert ad.distance(row) > 3 * cal["distance_threshold"]
    verdict = ad.assess(row, {"theta": {"value": 0.5, "low": 0.45, "high": 0.55}})
    assert not verdict["ok"] and "combine" in verdict["verdict"]


def test_the_whitening_is_the_library_covariance(world):
    lib, ad, _ = world
    W = ad.whiten(lib)
    np.testing.assert_allclose(np.cov(W, rowvar=False), np.eye(3), atol=0.02 + 0.01 * 100)  # floored: <= identity
    assert np.all(np.diag(np.cov(W, rowvar=False)) <= 1.0 + 1e-6)


def test_posterior_predictive_check_names_the_observable_the_model_cannot_reproduce(world):
    lib, ad, cal = world
    est = {"theta": {"value": 0.2, "low": 0.15, "high": 0.25}}
    good = {"mean_p": 0.3, "var_p": 0.31, "area_cv": 0.22, "n_cells": 200}
    ok = ad.assess(good, est)
    assert ok["ok"] and ok["verdict"] == "the model reproduces this tissue"
    bad = dict(good, area_cv=0.29)  # at theta = 0.2 the library's tissues have area_cv 0.22 +- 0.01
    res = ad.assess(bad, est)
    assert not res["ok"] and res["failed"][0] == "area_cv"
    assert res["ppc"]["area_cv"]["expected"] == pytest.approx(0.22, abs=0.005)
    assert res["ppc"]["area_cv"]["z"] > cal["ppc_z"]
    assert "area_cv" in res["verdict"] and "high" in res["verdict"]


def test_fewer_cells_than_the_library_widen_the_predictive_spread(world):
    _, ad, _ = world
    est = {"theta": {"value": 0.2, "low": 0.15, "high": 0.25}}
    row = {"mean_p": 0.3, "var_p": 0.31, "area_cv": 0.25}
    z_big = ad.predictive({**row, "n_cells": 200}, est)["area_cv"]["z"]
    z_small = ad.predictive({**row, "n_cells": 50}, est)["area_cv"]["z"]
    assert z_small == pytest.approx(z_big / 2.0, rel=1e-6)


def test_a_value_no_library_tissue_has_is_flagged_even_where_the_neighbourhood_is_broad(world):
    """Two cell types give a moment kurtosis no library tissue has, beside library tissues so
    varied that no z-score stands out: the envelope names it."""
    lib, ad, cal = world
    broad = {"theta": {"value": 0.5, "low": 0.0, "high": 1.0}}  # every library tissue is a neighbour
    hi = float(lib["area_cv"].max())
    row = {"mean_p": 0.3, "var_p": 0.31, "area_cv": hi + 0.03, "n_cells": 200}
    res = ad.assess(row, broad)
    assert abs(res["ppc"]["area_cv"]["z"]) < cal["ppc_z"]  # the predictive check alone would pass it
    assert not res["ok"] and list(res["outside_envelope"]) == ["area_cv"]
    assert "above every library tissue's" in res["verdict"] and "\n" not in res["verdict"]
    inside = [not ad.outside_envelope(r) for r in _world(n=600, seed=2).to_dict("records")]
    assert np.mean(inside) > 0.99  # fresh in-model tissues stay inside
    assert not ad.outside_envelope({**row, "n_cells": 20})  # a small image's statistics are noisier


def test_the_envelope_also_checks_the_cells_two_fold_shape_order():
    """``gamma2_order`` is not compared by the predictive check but bounded by the envelope: an
    anisotropic stretch gives an order no isotropic library tissue has."""
    from cvtinfer.inference.adequacy import ENVELOPE_ONLY

    lib = _world()
    lib["gamma2_order"] = np.random.default_rng(3).uniform(0.0, 0.2, len(lib))
    ad = Adequacy.fit(lib, FEATURES, targets=("theta",), k=10)
    assert "gamma2_order" in ENVELOPE_ONLY and "gamma2_order" in ad.envelope_names
    assert "gamma2_order" not in ad.ppc_names
    row = {"mean_p": 0.3, "var_p": 0.31, "area_cv": 0.25, "n_cells": 200}
    est = {"theta": {"value": 0.5, "low": 0.45, "high": 0.55}}
    assert not ad.outside_envelope({**row, "gamma2_order": 0.1})
    res = ad.assess({**row, "gamma2_order": 0.35}, est)
    assert not res["ok"] and "gamma2_order" in res["outside_envelope"] and "gamma2_order" in res["verdict"]
