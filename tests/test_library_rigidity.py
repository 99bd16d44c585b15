"""Libraries that measure rigidity: every tissue's shear modulus and T1 rate in its rows, and the
shear modulus as an inferred target where it was measured."""

import numpy as np
import pandas as pd
import pytest

from cvtinfer.calibration.build import _template, calibrate, make_jobs, run_header
from cvtinfer.calibration.design import grid_design
from cvtinfer.calibration.views import View
from cvtinfer.inference.finalize import MIN_FINITE, default_targets
from cvtinfer.inference.library import Library

EXACT = [View("exact")]


@pytest.fixture(scope="module")
def rigid_lib(tmp_path_factory):
    out = tmp_path_factory.mktemp("rig") / "lib.csv"
    calibrate("static", out, p0="3.7:4.3:0.6", e="0:0.3:0.3", seeds=2, views=EXACT, workers=1, progress=False,
              overrides={"n_cells": 64}, rigidity=True)
    return Library.read(out)


def test_rows_carry_the_shear_modulus_and_t1_rate_of_their_tissue(rigid_lib):
    import sim

    t = rigid_lib.table
    for c in ("shear_modulus", "shear_modulus_unstretched", "shear_modulus_rel", "t1_rate"):
        assert c in t
    assert np.isfinite(t["shear_modulus"]).all() and (t["shear_modulus"] > -1e-6).all()
    solid = t[(t.p0 == 3.7) & (t.e == 0.3)]["shear_modulus"]
    fluid = t[(t.p0 == 4.3) & (t.e == 0.0)]["shear_modulus"]
    assert solid.min() > 0.1 and fluid.max() < sim.rigidity.FLUID_G  # a stretched solid is stiff, a fluid floppy
    # the row's G is the one sim.rigidity measures on the same tissue
    job = make_jobs(_template("static", {"n_cells": 64}), grid_design([3.7], [0.3], 1), views=EXACT, rigidity=True)[0]
    tissue = sim.simulate(sim.Scene.from_dict(job["scene"]))
    g = sim.rigidity.library_columns(tissue, sim.Scene.from_dict(job["scene"]))["shear_modulus"]
    assert g == pytest.approx(float(t[(t.p0 == 3.7) & (t.e == 0.3) & (t.seed == 0)]["shear_modulus"].iloc[0]), rel=1e-9)


def test_a_run_with_rigidity_is_another_run_for_its_journal():
    scene = _template("static", {"n_cells": 64})
    plain, rigid = ({"p0": [3.7], "e": [0.0], "seeds": 1}, {"p0": [3.7], "e": [0.0], "seeds": 1, "rigidity": True})
    assert run_header(scene, plain, EXACT) != run_header(scene, rigid, EXACT)


def test_shear_modulus_is_a_target_where_measured_and_its_failures_leave_only_its_own_fit():
    from cvtinfer.inference.model import fit_model
    from cvtinfer.inference.validation import calibrate_intervals, cross_validate, summarize_errors

    rng = np.random.default_rng(0)
    n = 400
    t = pd.DataFrame({"p0": rng.uniform(3.7, 4.5, n), "e": rng.uniform(0, 0.5, n), "view": "img", "seed": np.arange(n)})
    t["p0_eff"] = t.p0 / (1 + t.e)
    t["mean_p"] = np.maximum(t.p0_eff, 3.75) + 0.01 * rng.standard_normal(n)
    t["p6"] = 0.9 - 0.5 * (t.p0_eff - 3.7).clip(0) + 0.02 * rng.standard_normal(n)
    t["var_p"] = 0.01 + 0.01 * t.e + 0.001 * rng.standard_normal(n)
    t["shear_modulus"] = np.clip(3.81 - t.p0_eff, 0, None)
    t["eq"] = 0.16 + 0.05 * t["shear_modulus"] + 0.001 * rng.standard_normal(n)  # an observable that sees G
    assert "shear_modulus" in default_targets(t)
    failed = rng.random(n) < 0.1  # relaxations that did not converge
    t.loc[failed, "shear_modulus"] = np.nan
    assert "shear_modulus" in default_targets(t)  # 90 % measured: still a target
    many = t.copy()
    many.loc[: int(n * (1 - MIN_FINITE)) + 5, "shear_modulus"] = np.nan
    assert "shear_modulus" not in default_targets(many)
    targets = ("e", "p0", "p0_eff", "shear_modulus")
    cal = calibrate_intervals(t, method="gbr", targets=targets, k=10)
    assert np.isfinite(cal["q"]["shear_modulus"])
    m = fit_model(t, method="gbr", targets=targets, k=10, calibration=cal)
    pred = m.predict(t)
    assert np.isfinite(pred[["e", "p0_eff", "shear_modulus", "shear_modulus_low"]].to_numpy()).all()
    assert m.ranges["shear_modulus"][1] == pytest.approx(float(np.nanmax(t["shear_modulus"])))
    oof = cross_validate(t, method="gbr", targets=targets, k=10, calibration=cal)
    s = summarize_errors(oof, targets=targets).loc["all"]
    assert s["mae_shear_modulus"] < 0.05 and 0.8 < s["cover_shear_modulus"] <= 1.0
    lib = Library.__new__(Library)
    lib.table, lib.card, lib.input_kind = t, {"inference": {"targets": list(targets)}}, "raw"
    assert len(lib.training_table) == n  # the other targets keep every tissue
