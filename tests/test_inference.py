"""The inference model on synthetic tables with a known, partly unidentifiable structure.

In the synthetic world below ``mean_p`` and ``var_p`` follow p0_eff = p0 / (1 + e) and ``p6``
follows p0 alone, so e and p0 are identifiable everywhere except where ``p6`` saturates; a
feature ``junk`` is pure noise. The model must recover the targets, cover them at about the
nominal 90 %, and widen its intervals where a quantity is not determined.
"""

import json
import math

import numpy as np
import pandas as pd
import pytest

from cvtinfer.errors import LibraryError
from cvtinfer.inference.features import Standardizer, select_features
from cvtinfer.inference.model import P_RIGIDITY, fit_model
from cvtinfer.inference.validation import calibrate_intervals, cross_validate, summarize_errors


def synthetic_table(seeds=4, *, rng=0, e_informative=True):
    rng = np.random.default_rng(rng)
    rows = []
    for p0 in np.round(np.arange(3.7, 4.61, 0.05), 10):
        for e in np.round(np.arange(0.0, 0.51, 0.05), 10):
            for s in range(seeds):
                pe = p0 / (1 + e)
                rows.append({
                    "p0": p0, "e": e, "seed": s, "p0_eff": pe, "view": "img24",
                    "mean_p": max(pe, 3.75) + 0.004 * rng.normal(),
                    "var_p": max(pe - 3.81, 0.0) * 0.05 + 0.001 * abs(rng.normal()),
                    "p6": (0.8 - 0.4 * (p0 - 3.7) if e_informative else 0.6) + 0.01 * rng.normal(),
                    "junk": rng.normal(),
                    "n_cells": 200, "mean_area": 400.0 * (1 + e) ** 2,
                })
    return pd.DataFrame(rows)


def test_select_features_drops_truth_length_and_constant_columns():
    t = synthetic_table(seeds=1)
    t["pn_6"] = t["p6"]
    t["pn_12"] = 0.0  # constant -> dropped
    t["pn_7"] = 0.1 * t["p6"]
    feats = select_features(t.columns, table=t)
    assert feats[:3] == ["mean_p", "var_p", "p6"]
    assert feats[3:] == ["pn_6", "pn_7"]  # natural order, constant pn_12 dropped
    assert not {"p0", "e", "p0_eff", "mean_area", "n_cells", "junk"} & set(feats)


def test_cells_in_view_is_a_feature_capped_where_library_images_end():
    from cvtinfer.inference.features import CELLS_CAP, table_matrix

    t = synthetic_table(seeds=1)
    assert "cells_in_view" not in select_features(t.columns, table=t)  # constant: dropped
    t["n_cells"] = np.linspace(40, 400, len(t))
    assert "cells_in_view" in select_features(t.columns, table=t)
    got = table_matrix(pd.DataFrame({"n_cells": [50.0, CELLS_CAP, 2400.0]}), ["cells_in_view"])[:, 0]
    np.testing.assert_allclose(got, np.log([50.0, CELLS_CAP, CELLS_CAP]))  # 2400 cells look like a full field


def test_standardizer_matches_numpy_and_maps_nan_to_centre():
    X = np.array([[1.0, 10.0], [2.0, 10.0], [4.0, 10.0], [np.nan, 10.0]])
    s = Standardizer.fit(X)
    assert s.center[0] == pytest.approx(2.0)
    assert s.scale[0] == pytest.approx(np.std([1.0, 2.0, 4.0]))
    assert s.scale[1] == 1.0  # constant column keeps unit scale
    Z = s.transform(X)
    assert Z[3, 0] == 0.0 and np.all(np.isfinite(Z))
    assert Z[2, 0] == pytest.approx((4.0 - 2.0) / np.std([1.0, 2.0, 4.0]))


@pytest.mark.parametrize("method", ["knn", pytest.param("gbr", marks=pytest.mark.slow)])
def test_recovers_targets_and_covers_at_nominal_level(method):
    t = synthetic_table(seeds=4)
    feats = ["mean_p", "var_p", "p6", "junk"]
    cal = calibrate_intervals(t, method=method, features=feats, k=8)
    cv = cross_validate(t, method=method, features=feats, k=8, calibration=cal)
    s = summarize_errors(cv)
    # independent check of the summary against a direct computation
    assert s.loc["all", "mae_e"] == pytest.approx(np.mean(np.abs(cv["e_pred"] - cv["e"])))
    # p0 is carried by p6 everywhere, p0_eff by mean_p in the fluid; e only where both are
    assert s.loc["all", "mae_p0"] < 0.06
    assert s.loc["fluid", "mae_p0_eff"] < 0.08
    assert s.loc["fluid", "mae_e"] < 0.04
    assert s.loc["solid", "mae_e"] > 2 * s.loc["fluid", "mae_e"]  # mean_p saturates in the solid
    assert s.loc["all", "phase_acc"] > 0.95
    for t_ in ("e", "p0", "p0_eff"):
        assert 0.85 <= s.loc["all", f"cover_{t_}"] <= 0.95, (t_, s.loc["all", f"cover_{t_}"])
        # the intervals say where the quantity is not determined
    assert s.loc["solid", "width_p0_eff"] > 2 * s.loc["fluid", "width_p0_eff"]


def test_intervals_widen_where_a_quantity_is_not_identifiable():
    # p6 carries no information on p0, so e is undetermined everywhere and p0_eff in the solid
    t = synthetic_table(seeds=3, e_informative=False)
    feats = ["mean_p", "var_p", "p6"]
    m = fit_model(t, method="knn", features=feats, k=10)
    solid_row = {"mean_p": 3.75, "var_p": 0.0005, "p6": 0.6}
    fluid_row = {"mean_p": 4.1, "var_p": 0.0145 + 0.0005, "p6": 0.6}
    ps, pf = m.predict(solid_row).iloc[0], m.predict(fluid_row).iloc[0]
    assert ps["phase"] == "solid" and ps["p_solid"] > 0.9
    assert pf["phase"] == "fluid" and pf["p_solid"] < 0.1
    assert pf["p0_eff"] == pytest.approx(4.1, abs=0.03)
    assert (ps["p0_eff_high"] - ps["p0_eff_low"]) > 3 * (pf["p0_eff_high"] - pf["p0_eff_low"])
    assert pf["p0_eff_low"] <= 4.1 <= pf["p0_eff_high"]
    assert (ps["e_high"] - ps["e_low"]) > 0.25  # most of the library's 0..0.5
    # in the fluid, p0_eff = 4.1 and p0 <= 4.6 bound e <= 0.12: the interval must hold that
    assert pf["e_low"] >= 0.0 and 0.08 <= pf["e_high"] <= 0.2


def test_conditioning_on_e_pins_p0():
    t = synthetic_table(seeds=3, e_informative=False)
    feats = ["mean_p", "var_p", "p6"]
    m = fit_model(t, method="knn", features=[*feats, "e_known"], k=10, condition_on_e=True)
    # fluid: p0 = p0_eff (1 + e) is determined once e is known
    row = {"mean_p": 4.0, "var_p": 0.0095 + 0.0005, "p6": 0.6, "e_known": 0.1}
    p = m.predict(row).iloc[0]
    assert p["p0"] == pytest.approx(4.4, abs=0.05)
    assert p["p0_low"] <= 4.4 <= p["p0_high"]


def test_domain_flags_far_and_missing_observables():
    t = synthetic_table(seeds=2)
    m = fit_model(t, method="knn", features=["mean_p", "var_p", "p6"], k=8)
    ok, why = m.domain({"mean_p": 3.9, "var_p": 0.005, "p6": 0.7})
    assert ok and why is None
    ok, why = m.domain({"mean_p": 5.5, "var_p": 0.005, "p6": 0.7})
    assert not ok and "mean_p" in why and "outside" in why
    ok, why = m.domain({"mean_p": 3.9, "var_p": float("nan"), "p6": 0.7})
    assert not ok and "var_p is missing" in why
    ok, why = m.domain({"mean_p": 3.9, "var_p": "not a number", "p6": 0.7})
    assert not ok and "var_p is missing" in why


def test_calibration_is_json_and_reused_without_refitting():
    t = synthetic_table(seeds=2)
    feats = ["mean_p", "var_p", "p6"]
    m1 = fit_model(t, features=feats, k=8)
    cal = json.loads(json.dumps(m1.calibration))
    m2 = fit_model(t, features=feats, k=8, calibration=cal)
    row = t.iloc[[5]]
    pd.testing.assert_frame_equal(m1.predict(row), m2.predict(row))


def test_bad_tables_raise_library_errors():
    t = synthetic_table(seeds=2)
    with pytest.raises(LibraryError, match="lacks column"):
        fit_model(t.drop(columns="p0_eff"))
    with pytest.raises(LibraryError, match="rows"):
        fit_model(t.iloc[:5], features=["mean_p"])
    with pytest.raises(LibraryError, match="unknown inference method"):
        fit_model(t, method="magic", features=["mean_p"])
    with pytest.raises(LibraryError, match="two seeds"):
        cross_validate(t[t.seed == 0], features=["mean_p"])


def test_summary_splits_solid_and_fluid_by_true_p0_eff():
    pred = pd.DataFrame({"e": [0.1, 0.1], "p0": [3.8, 4.4], "p0_eff": [3.8 / 1.1, 4.4 / 1.1],
                         "e_pred": [0.2, 0.2], "p0_pred": [3.8, 4.3], "p0_eff_pred": [3.5, 3.7],
                         "p_solid": [0.9, 0.6]})
    s = summarize_errors(pred)
    assert s.loc["solid", "n"] == 1 and s.loc["fluid", "n"] == 1
    assert s.loc["solid", "mae_e"] == pytest.approx(0.1) and s.loc["fluid", "mae_e"] == pytest.approx(0.1)
    assert s.loc["fluid", "phase_acc"] == 0.0 and s.loc["solid", "phase_acc"] == 1.0
    assert 3.8 / 1.1 < P_RIGIDITY < 4.4 / 1.1
    assert math.isclose(s.loc["all", "mae_p0"], 0.05)


def test_cv_folds_deal_the_tissues_of_a_sobol_design_at_random():
    """The folds must not split a Sobol library along e: its tissue index (``seed``) is correlated
    with its coordinates, and dealing equal-size groups in index order (scikit-learn's GroupKFold)
    gave folds of e < 0.25 and e >= 0.25 only, so every out-of-fold prediction extrapolated."""
    from cvtinfer.calibration.design import sobol_design
    from cvtinfer.calibration.nuisance import NO_NUISANCE
    from cvtinfer.inference.validation import group_folds

    pts = sobol_design(512, p0=(3.7, 5.4), e=(0.0, 0.5), prior=NO_NUISANCE, seed=3)
    e = np.repeat([pt.e for pt in pts], 2)  # two views per tissue
    seed = np.repeat(np.arange(len(pts)), 2)
    folds = group_folds(seed, 4)
    tested = np.concatenate([test for _, test in folds])
    assert sorted(tested) == list(range(len(seed)))  # every row tested once
    for train, test in folds:
        assert not set(seed[train]) & set(seed[test])  # a tissue's views stay together
        assert abs(len(test) - len(seed) / 4) <= 2
        assert e[test].min() < 0.05 and e[test].max() > 0.45  # each fold spans the stretch
        assert abs(e[test].mean() - 0.25) < 0.03
    assert [t.tolist() for _, t in group_folds(seed, 4)] == [t.tolist() for _, t in folds]  # deterministic
