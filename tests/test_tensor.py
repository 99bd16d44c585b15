"""The stretch-tensor inference on a synthetic library: the axis, its calibrated interval, e1 >= e2,
and what a not-confident answer says; the design and the turned views of a tensor library."""

import math

import numpy as np
import pandas as pd
import pytest

from cvtinfer.calibration.aniso import (AnisoRanges, aniso_design, render_turned, tensor_truth, tile_periodic,
                                        with_anisotropy, wrap_half_turn)
from cvtinfer.errors import LibraryError
from cvtinfer.inference.library import Library
from cvtinfer.inference.tensor import HALF_TURN, add_tensor, is_tensor_library, predict_theta


def _synthetic(n, seed):
    """Tissues whose elongation order grows with e_aniso; the measured axis scatters about the true
    one by 20° / (1 + 40 * order), so the axis is sharp for anisotropic tissues and lost for round ones."""
    rng = np.random.default_rng(seed)
    p0 = rng.uniform(3.6, 4.6, n)
    e = rng.uniform(0, 0.4, n)
    a = np.where(rng.random(n) < 0.2, 0.0, rng.uniform(0, 0.25, n))
    order = 1.2 * a + 0.01 * rng.random(n)
    theta = rng.uniform(0, 180, n)
    scatter = np.where(a > 0.02, 20.0 / (1 + 40 * order), 90.0)
    axis = (theta + scatter * rng.standard_normal(n)) % 180
    t = pd.DataFrame({
        "p0": p0, "e": e, "p0_eff": p0 / (1 + e), "seed": np.arange(n), "view": "img0", "e_aniso": a,
        "e1": (1 + e) * (1 + a) - 1, "e2": (1 + e) / (1 + a) - 1, "theta_deg": theta, "elong_axis_deg": axis,
        "theta_offset_deg": wrap_half_turn(theta - axis), "n_cells": 200,
        "mean_p": 3.7 + 0.3 * (p0 / (1 + e) - 3.6) + 0.2 * a + 0.005 * rng.standard_normal(n),
        "var_p": 0.01 * p0 + 0.002 * rng.standard_normal(n), "p6": 0.9 - 0.4 * (p0 - 3.6) + 0.01 * rng.standard_normal(n),
        "delta_cvt": 0.05 * e + 0.1 * a + 0.002 * rng.standard_normal(n),
        "elong_order": order, "shape_log_ratio": 2 * np.log1p(a) * 0.9 + 0.005 * rng.standard_normal(n),
    })
    return t


@pytest.fixture(scope="module")
def lib():
    table = _synthetic(240, 0)
    lib = Library(table, {"name": "synthetic_tensor", "tensor": {"axis": "elong_axis_deg"},
                          "inference": {"extra_features": ["shape_log_ratio"]}})
    lib.finalize_card(method="knn", k=10, targets=("e", "p0", "p0_eff", "e_aniso", "e1", "e2"))
    return lib


def test_the_card_carries_the_axis_calibration(lib):
    assert is_tensor_library(lib)
    ten = lib.card["tensor"]
    assert {"axis", "k", "q", "floor", "cv"} <= set(ten)
    assert 0.85 <= ten["cv"]["cover_theta"] <= 0.95
    assert "shape_log_ratio" in lib.card["inference"]["features"]


def test_theta_intervals_cover_and_narrow_with_anisotropy(lib):
    test = _synthetic(300, 1)
    hit, half_aniso, half_iso = [], [], []
    for _, r in test.iterrows():
        theta, half = predict_theta(lib, r.to_dict())
        assert theta == pytest.approx(r.elong_axis_deg % 180)
        if r.e_aniso > 0.02:
            hit.append(abs(wrap_half_turn(r.theta_deg - theta)) <= half)
            half_aniso.append(half) if r.e_aniso > 0.15 else None
        else:
            half_iso.append(half)
    assert 0.83 <= np.mean(hit) <= 0.97
    assert np.median(half_aniso) < 10 and np.median(half_iso) >= 60


def test_answers_order_the_principal_stretches_and_report_theta(lib):
    obs = _synthetic(5, 7).iloc[3].to_dict()
    res = lib.infer(obs)
    assert res["e1"]["value"] >= res["e2"]["value"]
    th = res["theta_deg"]
    assert 0 <= th["value"] < 180 and th["low"] <= th["value"] <= th["high"]
    assert "theta_deg" in res["identifiable"]
    # crossed point estimates are reported with the larger as e1
    fake = {"e1": {"value": 0.1, "low": 0, "high": 0.2}, "e2": {"value": 0.2, "low": 0.1, "high": 0.3},
            "confident": False, "identifiable": {}}
    out = add_tensor(fake, lib, obs)
    assert out["e1"]["value"] == 0.2 and out["e2"]["value"] == 0.1
    # not confident: no direction
    assert out["theta_deg"]["high"] - out["theta_deg"]["low"] == pytest.approx(2 * HALF_TURN)
    assert out["identifiable"]["theta_deg"] is False


def test_a_library_without_the_offsets_is_refused(lib):
    from cvtinfer.inference.tensor import calibrate_theta

    with pytest.raises(LibraryError, match="theta_offset_deg"):
        calibrate_theta(_synthetic(60, 3).drop(columns="theta_offset_deg"), lib.model())


def test_the_design_covers_its_ranges_and_turns_every_view():
    ranges = AnisoRanges(p0=(3.7, 4.5), e=(0.0, 0.3), e_aniso=(0.0, 0.2), isotropic_fraction=0.25)
    pts = aniso_design(64, ranges=ranges, seed=2)
    a = np.array([p.nuisance["e_aniso"] for p in pts])
    assert np.mean(a == 0) == pytest.approx(0.25, abs=0.05) and a.max() <= 0.2
    assert all(3.7 <= p.p0 <= 4.5 and 0 <= p.e <= 0.3 for p in pts)
    turns = [v["rotation_deg"] for p in pts for v in p.nuisance["views"]]
    assert len(turns) == 128 and 0 <= min(turns) and max(turns) < 180
    assert [p.nuisance for p in aniso_design(64, ranges=ranges, seed=2)] == [p.nuisance for p in pts]
    with pytest.raises(LibraryError):
        AnisoRanges(e_aniso=(0.3, 0.1))


def test_with_anisotropy_sets_the_stretch_and_refuses_a_scene_without_one():
    import sim

    s = with_anisotropy(sim.scenes.aniso_static(p0=3.8, e=0.1, n_cells=16), 0.2)
    assert s.phases[-1].effect("aniso_static_stretch").e_aniso == 0.2
    truth = tensor_truth(s)
    assert truth["e1"] == pytest.approx(1.1 * 1.2 - 1) and truth["e_aniso"] == pytest.approx(0.2)
    with pytest.raises(LibraryError, match="no anisotropic stretch"):
        with_anisotropy(sim.scenes.static(p0=3.8, e=0.1, n_cells=16), 0.2)
    assert with_anisotropy(sim.scenes.static(p0=3.8, e=0.1, n_cells=16), 0.0).phases[-1].effect("static_stretch")


def _stretched_honeycomb(fx, fy, n=64):
    from sim._start import honeycomb

    from cvtinfer.geometry.network import Network

    pos, cells, box = honeycomb(n, 1.0)
    offsets = np.concatenate([[0], np.cumsum([len(c) for c in cells])])
    return Network(np.asarray(pos) * [fx, fy], np.concatenate(cells), offsets, box=np.asarray(box) * [fx, fy])


def test_the_tiling_joins_its_copies_exactly():
    from cvtinfer.observables.summary import measure

    net = _stretched_honeycomb(1.2, 1 / 1.2)
    tiled = tile_periodic(net, reach=1)
    assert tiled.n_cells == 9 * net.n_cells
    assert np.bincount(np.asarray(tiled.cell_vertices)).max() == 3  # no vertex in more cells than a junction holds
    np.testing.assert_allclose(np.sort(tiled.cell_area())[: net.n_cells], np.sort(net.cell_area()), rtol=1e-12)
    o, t = measure(net, extended=False), measure(tiled, extended=False)
    assert t["n_cells"] >= 5 * net.n_cells  # every cell but the outer ring is complete: the copies are joined
    assert t["shape_log_ratio"] == pytest.approx(o["shape_log_ratio"], rel=1e-9)


@pytest.mark.parametrize("turn", [0.0, 35.0, 90.0, 151.0])
def test_a_turned_view_turns_every_direction(turn):
    from cvtinfer.observables.summary import measure

    net = _stretched_honeycomb(1.25, 1 / 1.25)
    r = render_turned(net, turn, cell_diameter_px=20, snr=None, seed=1)
    o = measure(r.network, extended=False)
    assert abs(wrap_half_turn(o["shape_axis_deg"] - turn)) < 0.5
    assert o["shape_log_ratio"] == pytest.approx(2 * math.log(1.25), rel=0.02)
    assert 0.6 * net.n_cells <= o["n_cells"] <= net.n_cells


def test_a_turned_view_shows_its_field_of_view():
    """The prior's ``field`` (a fraction of the box's area) shrinks the window, not the cells."""
    from cvtinfer.observables.summary import measure

    net = _stretched_honeycomb(1.25, 1 / 1.25, n=256)
    full = measure(render_turned(net, 20.0, cell_diameter_px=20, snr=None, seed=1).network, extended=False)
    part = measure(render_turned(net, 20.0, field=0.25, cell_diameter_px=20, snr=None, seed=1).network, extended=False)
    assert 0.12 * full["n_cells"] < part["n_cells"] < 0.4 * full["n_cells"]
    assert part["shape_log_ratio"] == pytest.approx(2 * math.log(1.25), rel=0.05)
    with pytest.raises(ValueError, match="field"):
        render_turned(net, 0.0, field=0.0)


@pytest.fixture(scope="module")
def tested():
    """A synthetic tensor library finished like the shipped one: θ calibration and anisotropy test."""
    from cvtinfer.calibration.aniso import finalize_tensor_card

    lib = Library(_synthetic(400, 0), {"name": "synthetic_tensor_test"})
    finalize_tensor_card(lib, method="knn", k=10, targets=("e", "p0", "p0_eff", "e_aniso", "e1", "e2"))
    return lib


def test_the_anisotropy_threshold_is_the_conformal_quantile_of_isotropic_tissues(tested):
    from cvtinfer.inference.validation import cross_validate

    test = tested.card["tensor"]["isotropy"]["plain"]
    inf = tested.card["inference"]
    # independent: the out-of-fold e_aniso and its normaliser, divided by hand
    oof = cross_validate(tested.training_table, method="knn", features=inf["features"], targets=("e_aniso",), k=10)
    z = oof["e_aniso_pred"] / (oof["e_aniso_sigma"] + inf["calibration"]["sigma_floor"]["e_aniso"])
    zi = np.sort(z[tested.training_table["e_aniso"] == 0].to_numpy())
    assert test["n_isotropic"] == len(zi)
    rank = math.ceil((len(zi) + 1) * 0.9)  # the conformal order statistic (1-based), or just above it
    assert zi[rank - 1] <= test["threshold"] <= zi[rank]
    assert test["cv"]["iso_reads_zero"] >= max(0.9, test["cv"]["iso_reads_zero_symmetric"])
    # one threshold per predicted phase, each the conformal quantile of its own isotropic rows
    solid = (oof["p_solid"] >= 0.5).to_numpy()
    iso = (tested.training_table["e_aniso"] == 0).to_numpy()
    for name, m in (("solid", solid), ("fluid", ~solid)):
        zp = np.sort(z[iso & m].to_numpy())
        if len(zp) >= 20:
            r = math.ceil((len(zp) + 1) * 0.9)
            assert zp[r - 1] <= test["threshold_by_phase"][name] <= zp[min(r, len(zp) - 1)]
        else:
            assert test["threshold_by_phase"][name] == test["threshold"]
    assert test["cv"]["cover_e_aniso"] >= test["cv"]["cover_e_aniso_symmetric"]
    assert {"plain", "e_known"} == set(tested.card["tensor"]["isotropy"])


def test_isotropic_tissues_read_zero_and_anisotropic_ones_are_detected(tested):
    """On fresh synthetic tissues: an isotropic tissue's interval reaches 0 in about 90 % (the
    symmetric interval alone reaches it less often), and clear anisotropy is still detected."""
    test = _synthetic(500, 11)
    model = tested.model()
    sym = model.predict(test)
    iso_zero, iso_zero_sym, detected = [], [], []
    for i, r in test.iterrows():
        res = tested.infer(r.to_dict())
        if not res["confident"]:
            continue
        ea = res["e_aniso"]
        assert ea["low"] <= ea["value"] <= ea["high"]
        assert res["identifiable"]["anisotropic"] == (ea["low"] > 0)
        if r.e_aniso == 0:
            iso_zero.append(ea["low"] <= 1e-12)
            iso_zero_sym.append(sym.loc[i, "e_aniso_low"] <= 1e-12)
            assert "consistent with an isotropic stretch" in res["identifiable"]["note"] or ea["low"] > 0
        elif r.e_aniso >= 0.15:
            detected.append(res["identifiable"]["anisotropic"])
    assert len(iso_zero) > 60
    assert np.mean(iso_zero) >= 0.85 and np.mean(iso_zero) >= np.mean(iso_zero_sym)
    assert np.mean(detected) >= 0.9


def test_label_rows_get_their_own_model_and_calibrations():
    from cvtinfer.calibration.aniso import finalize_tensor_card
    from cvtinfer.inference.tensor import tensor_block

    raw = _synthetic(240, 3).assign(input="raw")
    lab = raw.assign(input="labels", mean_p=raw.mean_p + 0.05)  # label images read a little differently
    lib = Library(pd.concat([raw, lab], ignore_index=True), {"name": "synthetic_tensor_labels"})
    ten = finalize_tensor_card(lib, method="knn", k=10, targets=("e", "p0", "p0_eff", "e_aniso", "e1", "e2"))
    assert lib.inputs == ("raw", "labels")
    assert {"axis", "q", "floor", "isotropy"} <= set(ten["by_input"]["labels"])
    assert "labels" in lib.card["inference_by_input"]
    child = lib.for_input("labels")
    assert "shape_log_ratio" in child.card["inference"]["features"]  # the labels model reads the invariants too
    assert tensor_block(child) is ten["by_input"]["labels"] and tensor_block(lib) is ten
    obs = lab.iloc[5].to_dict()
    res = lib.infer(obs, input_kind="labels")
    assert res["model_input"] == "labels" and {"theta_deg", "e1", "e2", "e_aniso"} <= set(res)


def test_a_tensor_job_measures_each_rendering_raw_and_as_labels():
    """One tissue of a tensor design: the exact network, then per view a raw and a labels row from
    one rendering over the view's field, every row with the truth in its own (turned) frame."""
    from cvtinfer.calibration.aniso import run_aniso_job
    from cvtinfer.calibration.jobs import load_scene, make_jobs
    from cvtinfer.calibration.nuisance import NuisancePrior, Uniform

    template = load_scene("aniso_static", n_cells=64, prep_motility_steps=200, prep_relax_steps=200, steps=400,
                          ramp_steps=200)
    prior = NuisancePrior(view={"cell_diameter_px": Uniform(22.0, 24.0), "snr": Uniform(20.0, 25.0),
                                "junction_width_px": Uniform(1.0, 1.5), "field": Uniform(0.5, 0.6)}, n_views=2)
    pts = [p for p in aniso_design(8, ranges=AnisoRanges(p0=(3.7, 3.75), e=(0.1, 0.2), e_aniso=(0.1, 0.2),
                                                              isotropic_fraction=0.0), prior=prior, seed=4)][:1]
    res = run_aniso_job(make_jobs(template, pts)[0])
    rows = pd.DataFrame(res["rows"])
    assert "error" not in res
    assert list(rows["input"]) == ["network", "raw", "labels", "raw", "labels"]
    assert list(rows["view"]) == ["exact", "img0", "img0", "img1", "img1"]
    for view, g in rows[rows.view != "exact"].groupby("view"):
        turn = pts[0].nuisance["views"][int(view[-1])]["rotation_deg"]
        assert (g["rotation_deg"] == turn).all() and g["field"].between(0.5, 0.6).all()
        # both rows of one rendering carry the same truth, and a field of half the box shows about half the cells
        assert g["theta_deg"].nunique() == 1
        assert abs(wrap_half_turn(g["theta_deg"].iloc[0] - turn)) < 1e-9  # stretched along x, turned by the view
        assert (g["n_cells"] < 0.8 * 64).all()
    lab = rows[rows.input == "labels"]
    assert (np.abs(wrap_half_turn(lab["theta_deg"] - lab["elong_axis_deg"])) < 15).all()
    assert np.allclose(rows["theta_offset_deg"], wrap_half_turn(rows["theta_deg"] - rows["elong_axis_deg"]))


def test_theta_intervals_take_one_quantile_for_sharp_and_one_for_diffuse_axes():
    """Mondrian θ calibration: each axis group (neighbours' RMS offset below or above
    SHARP_AXIS_DEG) covers 90 % of its own rows, and an answer's half width uses its group's q."""
    from cvtinfer.inference.tensor import SHARP_AXIS_DEG, calibrate_theta, theta_spread

    table = _synthetic(1200, 21)
    big = Library(table, {"name": "synthetic_theta_groups", "tensor": {"axis": "elong_axis_deg"},
                          "inference": {"extra_features": ["shape_log_ratio"]}})
    big.finalize_card(method="knn", k=10, targets=("e", "p0", "p0_eff", "e_aniso", "e1", "e2"))
    cal = calibrate_theta(big.training_table, big.model(), k=10)
    assert set(cal["q_group"]) == {"sharp", "diffuse"} and cal["q_group"]["sharp"] != cal["q_group"]["diffuse"]
    off = wrap_half_turn(big.training_table["theta_offset_deg"].to_numpy(float))
    seeds = big.training_table["seed"].to_numpy()
    sigma = theta_spread(big.model(), big.training_table, off, 10, groups=seeds, row_groups=seeds)
    for name, m in (("sharp", sigma < SHARP_AXIS_DEG), ("diffuse", sigma >= SHARP_AXIS_DEG)):
        half = np.minimum(cal["q_group"][name] * (sigma[m] + cal["floor"]), HALF_TURN)
        assert 0.89 <= np.mean(np.abs(off[m]) <= half + 1e-9) <= 0.93
    big.card["tensor"] = cal
    row = _synthetic(40, 22).query("e_aniso > 0.2").iloc[0].to_dict()
    s = float(theta_spread(big.model(), row, off, 10)[0])
    assert s < SHARP_AXIS_DEG
    assert predict_theta(big, row)[1] == pytest.approx(min(cal["q_group"]["sharp"] * (s + cal["floor"]), HALF_TURN))
