"""Library: loading (names, files, scene TOMLs), checksums, save/read, and the inference answer."""

import json
import math
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import sim
from cvtinfer.errors import InputError, LibraryError
from cvtinfer.inference.library import Library

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_inference import synthetic_table  # noqa: E402

KEYS = {"scene", "library", "e", "p0", "p0_eff", "phase", "p_solid", "in_distribution",
        "why_out_of_distribution", "identifiable", "e_source"}


@pytest.fixture(scope="module")
def lib():
    card = {"name": "synthetic", "scene": "static", "area_pins_e": True,
            "inference": {"method": "knn", "k": 8, "features": ["mean_p", "var_p", "p6"]}}
    return Library(synthetic_table(seeds=3), card)


def test_unknown_name_lists_the_valid_ones():
    with pytest.raises(LibraryError, match="valid names") as info:
        Library.load("no-such-library")
    for name in Library.available():
        assert name in str(info.value)


def test_infer_answers_every_key_of_the_design(lib):
    r = lib.infer({"mean_p": 4.0, "var_p": 0.0095, "p6": 0.7, "n_cells": 200})
    assert KEYS <= set(r)
    for t in ("e", "p0", "p0_eff"):
        assert set(r[t]) == {"value", "low", "high"}
        assert r[t]["low"] <= r[t]["value"] <= r[t]["high"]
        assert all(isinstance(v, float) and math.isfinite(v) for v in r[t].values())
    assert r["phase"] == "fluid" and r["p_solid"] < 0.5
    assert r["in_distribution"] is True and r["why_out_of_distribution"] is None
    assert r["identifiable"]["p0_eff"] is True and r["e_source"] == "geometry"
    json.dumps(r)  # plain JSON types only


def test_out_of_distribution_says_why(lib):
    r = lib.infer({"mean_p": 6.0, "var_p": 0.0095, "p6": 0.7, "n_cells": 200})
    assert r["in_distribution"] is False and "mean_p" in r["why_out_of_distribution"]
    r = lib.infer({"mean_p": 4.0, "var_p": 0.0095, "p6": 0.7, "n_cells": 12})
    assert r["in_distribution"] is False and "12 interior cells" in r["why_out_of_distribution"]


def test_reference_area_pins_e(lib):
    # a fluid tissue at p0 = 4.4, e = 0.1 (synthetic world: p6 = 0.8 - 0.4 (p0 - 3.7)); its mean
    # area is (1.1^2) A_ref, here in pixels of 0.5 µm
    a_ref = 50.0
    mean_area_px = 1.21 * a_ref / 0.25
    obs = {"mean_p": 4.0, "var_p": 0.0095, "p6": 0.52, "n_cells": 200, "area_cv": 0.2, "mean_area": mean_area_px}
    r = lib.infer(obs, reference_area=a_ref, pixel_size=0.5)
    assert r["e"]["value"] == pytest.approx(0.1, abs=1e-12)
    # a library without renders: the interval is the sampling error of the mean area alone,
    # 1.645 * cv / sqrt(n) in log area
    rel = 1.645 * 0.2 / math.sqrt(200)
    assert r["e"]["high"] == pytest.approx(math.sqrt(1.21 * math.exp(rel)) - 1)
    assert r["e"]["low"] == pytest.approx(math.sqrt(1.21 * math.exp(-rel)) - 1)
    assert r["e_source"] == "reference_area" and r["identifiable"]["e"] is True
    assert r["p0"]["low"] <= 4.4 <= r["p0"]["high"]
    assert r["p0"]["value"] == pytest.approx(4.4, abs=0.06)


def test_reference_area_interval_holds_the_front_end_error_of_the_mean_area():
    """With renders in the library, the interval also holds how far the front end's mean area
    strays from the render's true one (pi d^2 / 4), per the library's own rows of the image's phase."""
    from cvtinfer.inference.answer import area_error_quantiles

    t = synthetic_table(seeds=3)
    rng = np.random.default_rng(0)
    t["cell_diameter_px"] = 20.0
    # measured areas: fluids scatter 20 % low to 5 % high (raw segmentation merges and splits their
    # irregular cells), solids within 2 %
    fluid = t["p0_eff"].to_numpy() >= 3.81
    spread = np.where(fluid, rng.uniform(-0.2, 0.05, len(t)), rng.uniform(-0.02, 0.02, len(t)))
    t["mean_area"] = np.pi * 100.0 * np.exp(spread)
    card = {"name": "renders", "scene": "static", "area_pins_e": True,
            "inference": {"method": "knn", "k": 8, "features": ["mean_p", "var_p", "p6"]}}
    lib = Library(t, card)
    r = np.log(t["mean_area"] / (np.pi * 100.0)).to_numpy()
    assert area_error_quantiles(lib) == pytest.approx((np.quantile(r, 0.05), np.quantile(r, 0.95)))
    below, above = area_error_quantiles(lib, solid=False)
    assert (below, above) == pytest.approx((np.quantile(r[fluid], 0.05), np.quantile(r[fluid], 0.95)))
    assert -0.2 < below < -0.17 and 0.03 < above < 0.05
    s_below, s_above = area_error_quantiles(lib, solid=True)
    assert -0.02 <= s_below < s_above <= 0.02
    # a fluid image (p0 = 4.4, e = 0.1): the fluid rows' error enters, in quadrature with the sampling
    obs = {"mean_p": 4.0, "var_p": 0.0095, "p6": 0.52, "n_cells": 200, "area_cv": 0.2, "mean_area": 1.21 * 400.0}
    ans = lib.infer(obs, reference_area=400.0, pixel_size=1.0)
    assert ans["phase"] == "fluid"
    rel = 1.645 * 0.2 / math.sqrt(200)
    assert ans["e"]["value"] == pytest.approx(0.1)
    assert ans["e"]["high"] == pytest.approx(math.sqrt(1.21 * math.exp(math.hypot(below, rel))) - 1)
    assert ans["e"]["low"] == pytest.approx(math.sqrt(1.21 * math.exp(-math.hypot(above, rel))) - 1)
    # a measured area up to 20 % low means the true stretch may be ~10 % larger: the interval says so
    assert ans["e"]["high"] > 0.19 and ans["e"]["low"] < 0.09


@pytest.mark.parametrize("kw, match", [
    ({"reference_area": -1.0, "pixel_size": 0.5}, "positive"),
    ({"reference_area": 50.0}, "pixel-size"),
    ({"reference_area": 50.0, "pixel_size": 0.0}, "positive"),
])
def test_reference_area_errors(lib, kw, match):
    obs = {"mean_p": 4.0, "var_p": 0.0095, "p6": 0.6, "n_cells": 200, "mean_area": 100.0}
    with pytest.raises(InputError, match=match):
        lib.infer(obs, **kw)


def test_reference_area_refused_where_images_are_not_stretched():
    cyc = Library(synthetic_table(seeds=2), {"scene": "cyclic", "area_pins_e": False,
                                             "inference": {"k": 8, "features": ["mean_p", "var_p", "p6"]}})
    with pytest.raises(InputError, match="does not pin e"):
        cyc.infer({"mean_p": 4.0, "var_p": 0.01, "p6": 0.6, "mean_area": 100.0}, reference_area=1.0, pixel_size=1.0)


def test_save_read_roundtrip_and_checksum(lib, tmp_path):
    path = lib.save(tmp_path / "syn.csv")
    back = Library.read(path)
    pd.testing.assert_frame_equal(back.table, lib.table)
    assert back.card["csv_sha256"] == lib.card["csv_sha256"]
    a = lib.infer({"mean_p": 3.9, "var_p": 0.004, "p6": 0.7})
    b = back.infer({"mean_p": 3.9, "var_p": 0.004, "p6": 0.7})
    assert a == {**b, "library": a["library"]}
    # an edited table no longer matches its card
    text = path.read_text().replace("3.75", "3.76", 1)
    path.write_text(text)
    with pytest.raises(LibraryError, match="checksum"):
        Library.read(path)


def test_not_a_library_file(tmp_path):
    p = tmp_path / "x.csv"
    p.write_text("a,b\n1,2\n")
    with pytest.raises(LibraryError, match="lacks column"):
        Library.load(p)
    with pytest.raises(LibraryError, match="not found"):
        Library.load(tmp_path / "missing.csv")


def test_scene_toml_without_library_gives_the_command(tmp_path, monkeypatch):
    monkeypatch.setenv("CVTINFER_CACHE", str(tmp_path / "cache"))
    scene = tmp_path / "slow.toml"
    sim.scenes.get("cyclic", p0=4.0, period_steps=100, cycles=1000).to_toml(scene)
    with pytest.raises(LibraryError, match=r"cvtinfer calibrate --scene .*slow\.toml .*--out .*cache"):
        Library.load(scene)


def test_finalize_card_stores_calibration_and_cv(tmp_path):
    lib = Library(synthetic_table(seeds=2), {"name": "syn2", "scene": "static"})
    inf = lib.finalize_card(k=8)
    assert set(inf["calibration"]["q"]) == {"e", "p0", "p0_eff"}
    assert 0 < inf["cv"]["all"]["mae_e"] < 0.2 and 0.8 < inf["cv"]["all"]["phase_acc"] <= 1
    json.dumps(lib.card, allow_nan=False)
    # the card's calibration is what the model then uses
    assert lib.model().calibration == inf["calibration"]


def _two_input_table():
    """Raw rows read var(p) 0.004 high (a segmentation's error); label rows are exact."""
    raw = synthetic_table(seeds=2).assign(input="raw")
    labels = synthetic_table(seeds=2, rng=1).assign(input="labels")
    raw["var_p"] += 0.004
    return pd.concat([raw, labels], ignore_index=True)


def test_each_input_is_answered_by_the_model_fitted_on_rows_made_like_it(tmp_path):
    t = _two_input_table()
    t = t[np.isclose((t["p0"] * 10) % 2, 1) & np.isclose((t["e"] * 20) % 2, 0)]  # a coarse grid: fast
    lib = Library(t.reset_index(drop=True), {"name": "two", "scene": "static", "area_pins_e": True,
                                             "inference": {"method": "trees", "k": 4}})
    assert lib.inputs == ("raw", "labels")
    lib.finalize_card(k=4)
    assert set(lib.card["inference_by_input"]) == {"labels"}
    assert len(lib.training_table) == len(lib.for_input("labels").training_table) == len(lib.table) // 2
    assert set(lib.for_input("skeleton").training_table["input"]) == {"labels"}
    assert lib.for_input("raw") is lib and lib.for_input("network") is lib.for_input("labels")
    assert lib.for_input("labels").for_input("raw") is lib
    # a fluid at p0 4.4, e 0.1 (p0_eff 4.0) as label rows read it: var(p) 0.0095
    obs = {"mean_p": 4.0, "var_p": 0.0095, "p6": 0.8 - 0.4 * 0.7, "n_cells": 200}
    as_labels = lib.infer(obs, input_kind="labels")
    as_raw = lib.infer(obs, input_kind="raw")
    assert as_labels["model_input"] == "labels" and as_raw["model_input"] == "raw"
    assert abs(as_labels["p0_eff"]["value"] - 4.0) < abs(as_raw["p0_eff"]["value"] - 4.0)
    # both models' trees are stored beside the table; a library read back fits nothing
    path = lib.save(tmp_path / "two.csv")
    assert {"two.plain.trees.npz", "two.e_known.trees.npz", "two.labels.plain.trees.npz",
            "two.labels.e_known.trees.npz"} <= {f.name for f in tmp_path.iterdir()}
    labels = Library.read(path).for_input("labels")
    assert labels._stored_trees(labels.training_table, labels._fit_settings(False)) is not None
    assert labels.infer(obs)["p0_eff"] == as_labels["p0_eff"]


def test_a_library_without_label_rows_answers_every_input_with_its_one_model(lib):
    assert lib.inputs == ("raw",) and lib.for_input("labels") is lib
    assert lib.infer({"mean_p": 4.0, "var_p": 0.0095, "p6": 0.7, "n_cells": 200},
                     input_kind="labels")["model_input"] == "raw"


def test_bad_input_column_is_refused(tmp_path):
    t = _two_input_table()
    t.loc[3, "input"] = "photo"
    t.to_csv(tmp_path / "bad.csv", index=False)
    with pytest.raises(LibraryError, match="column 'input' must be raw, labels or network"):
        Library.read(tmp_path / "bad.csv")


# -- the shipped libraries ----------------------------------------------------------------------
SHIPPED = ("static", "cyclic", "quench")


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_library_loads_with_a_consistent_card(name):
    assert name in Library.available()
    lib = Library.load(name)  # verifies the CSV's SHA-256 against the card
    card = lib.card
    g = card["grid"]
    if g.get("kind") == "sobol":  # a design over p0, e and the nuisance prior
        assert card["n_tissues"] + card["n_failed"] == g["n_tissues"]
        assert lib.table.groupby(["p0", "e", "seed"]).ngroups == card["n_tissues"]
        assert lib.table["p0"].between(*g["p0"]).all() and lib.table["e"].between(*g["e"]).all()
        assert set(lib.table["input"]) == {"raw", "labels"} and "labels" in card["inference_by_input"]
        assert {"sigma_area", "world", "field", "shear_modulus", "t1_rate"} <= set(lib.table.columns)
    else:  # a grid in the paper's world, three fixed image views
        assert card["n_tissues"] + card["n_failed"] == len(g["p0"]) * len(g["e"]) * g["seeds"]
        assert lib.table.groupby(["p0", "e", "seed"]).ngroups == card["n_tissues"]
        assert set(lib.table["view"]) == {"exact", "img16", "img24", "img36"}
    np.testing.assert_allclose(lib.table["p0_eff"], lib.table["p0"] / (1 + lib.table["e_eff"]))
    inf = card["inference"]
    assert inf["method"] in ("knn", "gbr", "trees") and inf["features"]
    assert 0.8 <= inf["cv"]["all"]["cover_e"] <= 1.0
    # the card's Markdown twin quotes the same checksum
    from importlib.resources import files
    assert card["csv_sha256"] in (files("cvtinfer.models") / f"{name}.md").read_text()


def test_shipped_static_library_reads_rendered_raw_images_of_unseen_tissues():
    """End to end on two fresh tissues: a relaxed fluid and a stretched solid."""
    from cvtinfer.pipeline import analyze
    from cvtinfer.geometry.network import Network
    from cvtinfer.front.render import render_network

    lib = Library.load("static")
    for p0, e, phase in ((4.4, 0.0, "fluid"), (3.8, 0.3, "solid")):
        tissue = sim.simulate(sim.scenes.get("static", p0=p0, e=e, seed=987_654 + int(10 * p0)))
        img = render_network(Network.from_tissue(tissue), cell_diameter_px=22, snr=9, seed=5).image
        r = lib.infer(analyze(img, kind="raw", infer=False).observables)
        assert r["phase"] == phase, r
        assert r["in_distribution"], r["why_out_of_distribution"]
        p0_eff = p0 / (1 + e)
        assert r["p0_eff"]["low"] - 0.02 <= p0_eff <= r["p0_eff"]["high"] + 0.02, r
        assert abs(r["e"]["value"] - e) < 0.15, r
    assert r["identifiable"]["phase"] is True
