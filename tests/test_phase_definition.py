"""What "solid" means: the phase by p0_eff < 3.81, or by measured rigidity (G >= G_SOLID) where a
library measured the shear modulus. With a spread of p0 between cells the two disagree, and the
classifier, its cross-validated accuracy and the answer must follow the library's definition."""

import math

import numpy as np
import pandas as pd
import pytest

from cvtinfer.errors import LibraryError
from cvtinfer.inference.model import G_SOLID, PHASE_DEFINITIONS, fit_model, solid_labels
from cvtinfer.inference.validation import cross_validate, summarize_errors


def _table(n=400, seed=0):
    """A synthetic library where rigidity extends above p0_eff 3.81 (to 4.0, as a spread of p0 makes
    it) and an observable ("eq") sees G while mean_p sees p0_eff; some G unmeasured (NaN)."""
    rng = np.random.default_rng(seed)
    t = pd.DataFrame({"p0": rng.uniform(3.6, 4.4, n), "e": rng.uniform(0, 0.3, n), "view": "img",
                      "seed": np.arange(n)})
    t["p0_eff"] = t.p0 / (1 + t.e)
    g = np.clip(4.0 - t.p0_eff, 0, None) * 0.5
    g[g == 0] = 1e-8  # a fluid's numerical zero
    t["shear_modulus"] = g
    t.loc[rng.random(n) < 0.05, "shear_modulus"] = np.nan
    t["mean_p"] = t.p0_eff + 0.01 * rng.standard_normal(n)
    t["eq"] = np.tanh(20 * np.nan_to_num(t["shear_modulus"], nan=0.0)) + 0.02 * rng.standard_normal(n)
    t["var_p"] = 0.01 + 0.01 * t.e + 0.001 * rng.standard_normal(n)
    return t


def test_solid_labels_follow_their_definition_and_leave_unmeasured_tissues_unknown():
    t = pd.DataFrame({"p0_eff": [3.7, 3.85, 4.1, 3.9], "shear_modulus": [0.5, 0.02, 1e-8, np.nan]})
    assert solid_labels(t, "p0_eff").tolist() == [1.0, 0.0, 0.0, 0.0]
    by_g = solid_labels(t, "shear_modulus")
    assert by_g[:3].tolist() == [1.0, 1.0, 0.0] and math.isnan(by_g[3])
    assert solid_labels(pd.DataFrame({"p0_eff": [3.7], "shear_modulus": [G_SOLID]}), "shear_modulus")[0] == 1.0
    with pytest.raises(LibraryError, match="calibrate --rigidity"):
        solid_labels(t[["p0_eff"]], "shear_modulus")
    with pytest.raises(LibraryError, match="unknown phase definition"):
        solid_labels(t, "energy")
    assert set(PHASE_DEFINITIONS) == {"p0_eff", "shear_modulus"}


@pytest.mark.parametrize("method", ["knn", "trees"])
def test_p_solid_is_the_probability_of_the_library_definition(method):
    t = _table()
    feats = ["mean_p", "eq", "var_p"]
    probe = pd.DataFrame({"mean_p": [3.9, 3.9], "eq": [np.tanh(20 * 0.05), 0.0], "var_p": [0.012, 0.012]})
    by_p = fit_model(t, method=method, features=feats, phase_by="p0_eff").predict(probe)
    by_g = fit_model(t, method=method, features=feats, phase_by="shear_modulus").predict(probe)
    # p0_eff 3.9 is fluid by the label whatever eq says; by G a tissue that is still rigid is solid
    assert (by_p["p_solid"] < 0.5).all()
    assert by_g["p_solid"].iloc[0] > 0.5 and by_g["p_solid"].iloc[1] < 0.5
    assert fit_model(t, method=method, features=feats, phase_by="shear_modulus").phase_by == "shear_modulus"


def test_cross_validated_phase_accuracy_is_scored_against_the_same_definition():
    t = _table(n=500, seed=1)
    feats = ["mean_p", "eq", "var_p"]
    cv = cross_validate(t, method="knn", features=feats, targets=("p0_eff",), phase_by="shear_modulus")
    by_g = summarize_errors(cv, targets=("p0_eff",), phase_by="shear_modulus")
    by_p = summarize_errors(cv, targets=("p0_eff",), phase_by="p0_eff")
    # scored by hand: unmeasured tissues (NaN G) do not count
    known = cv["shear_modulus"].notna().to_numpy()
    want = ((cv["p_solid"].to_numpy() >= 0.5) == (cv["shear_modulus"].to_numpy() >= G_SOLID))[known].mean()
    assert by_g.loc["all", "phase_acc"] == pytest.approx(want)
    assert by_g.loc["all", "phase_acc"] > 0.9
    # scored against the label it was not trained for, the tissues rigid above 3.81 count as errors
    assert by_p.loc["all", "phase_acc"] < by_g.loc["all", "phase_acc"] - 0.05


def test_a_library_with_measured_G_defines_its_phase_by_rigidity_and_says_so(tmp_path):
    from cvtinfer.inference.library import Library

    t = _table(n=300, seed=2)
    p = tmp_path / "lib.csv"
    t.to_csv(p, index=False)
    lib = Library.read(p)
    inf = lib.finalize_card(method="knn", k=10)
    assert inf["phase_by"] == "shear_modulus" and inf["phase_definition"] == PHASE_DEFINITIONS["shear_modulus"]
    assert lib._fit_settings(False)["phase_by"] == "shear_modulus"
    ans = lib.infer({"mean_p": 3.9, "eq": float(np.tanh(20 * 0.05)), "var_p": 0.012, "n_cells": 200})
    assert ans["phase_definition"] == PHASE_DEFINITIONS["shear_modulus"]
    assert ans["phase"] == "solid"


def test_a_library_without_G_keeps_the_p0_eff_phase_and_its_tree_fingerprint(tmp_path):
    from cvtinfer.inference.library import Library

    t = _table(n=300, seed=3).drop(columns=["shear_modulus", "eq"])
    p = tmp_path / "lib.csv"
    t.to_csv(p, index=False)
    lib = Library.read(p)
    lib.finalize_card(method="knn", k=10)
    assert lib.card["inference"]["phase_by"] == "p0_eff"
    assert "phase_by" not in lib._fit_settings(False)  # so stored tree files of such libraries stay valid
    ans = lib.infer({"mean_p": 3.7, "var_p": 0.012, "n_cells": 200})
    assert ans["phase_definition"] == "p0_eff < 3.81"


def test_a_shear_modulus_interval_never_reaches_below_zero():
    t = _table(n=300, seed=4)
    t.loc[t["shear_modulus"] < 1e-4, "shear_modulus"] = -1.5e-6  # a fluid's measured numerical zero
    m = fit_model(t, method="knn", features=["mean_p", "eq", "var_p"], targets=("e", "p0", "p0_eff", "shear_modulus"))
    assert m.ranges["shear_modulus"][0] == 0.0 and m.ranges["p0_eff"][0] == pytest.approx(t["p0_eff"].min())
    pred = m.predict(t.head(50)).dropna(subset=["shear_modulus_low"])  # NaN: no neighbour measured G
    assert len(pred) >= 45
    assert (pred["shear_modulus_low"] >= 0).all() and (pred["shear_modulus"] >= 0).all()


@pytest.mark.parametrize("phase, p_solid, g, settled", [
    ("fluid", 0.04, (0.033, 0.103), False),   # MDCK Image53's raw stack: G says rigid, the classifier fluid
    ("solid", 0.99, (0.0, 5e-5), False),      # the other way round
    ("solid", 0.99, (0.02, 0.40), True),      # they agree
    ("fluid", 0.02, (0.0, 5e-5), True),
])
def test_a_classifier_and_a_shear_modulus_that_disagree_identify_neither(phase, p_solid, g, settled):
    from types import SimpleNamespace

    from cvtinfer.inference.answer import _identifiable

    model = SimpleNamespace(targets=("p0_eff", "shear_modulus"), ranges={"p0_eff": (3.0, 5.0), "shear_modulus": (0.0, 2.0)},
                            phase_by="shear_modulus")
    res = {"confident": True, "phase": phase, "p_solid": p_solid, "why_out_of_distribution": None,
           "adequacy": {"verdict": "the model reproduces this tissue"},
           "p0_eff": {"value": 3.9, "low": 3.85, "high": 3.95},
           "shear_modulus": {"value": sum(g) / 2, "low": g[0], "high": g[1]}}
    out = _identifiable(res, model, pinned=False)
    assert out["phase"] is settled and out["shear_modulus"] is settled
    assert ("neither is identified" in out["note"]) is not settled
