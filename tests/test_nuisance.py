"""The nuisance of a library: priors, the space-filling design, how a draw changes a scene, and views."""

import math

import numpy as np
import pytest

import sim
from cvtinfer.calibration.design import design_hash, sobol_design
from cvtinfer.calibration.nuisance import (DEFAULT_PRIOR, Choice, LogUniform, NuisancePrior, Uniform, apply,
                                           views_for)
from cvtinfer.calibration.views import View, field_window, measure_views
from cvtinfer.errors import LibraryError
from cvtinfer.front.render import voronoi_network
from cvtinfer.geometry.network import Network


def test_distributions_map_the_unit_interval_onto_their_ranges():
    assert Uniform(2.0, 4.0).at(0.25) == 2.5
    assert LogUniform(10.0, 1000.0).at(0.5) == pytest.approx(100.0)
    c = Choice(("a", "b"), (1, 3))
    assert [c.at(u) for u in (0.0, 0.24, 0.26, 0.999)] == ["a", "a", "b", "b"]


def test_prior_values_cover_every_key_and_refuse_unknown_ones():
    prior = DEFAULT_PRIOR
    assert prior.n_dims == len(prior.tissue) + prior.n_views * len(prior.view)
    v = prior.values([0.999] * prior.n_dims)  # the corner: every range's top, a varied world
    assert v["world"] == "varied" and v["sigma_area"] == pytest.approx(0.5, abs=1e-3)
    assert len(v["views"]) == prior.n_views and v["views"][0]["field"] == pytest.approx(1.0, abs=1e-2)
    with pytest.raises(LibraryError, match="need"):
        prior.values([0.5] * (prior.n_dims - 1))
    with pytest.raises(LibraryError, match="unknown nuisance key"):
        NuisancePrior(tissue={"temperature": Uniform(0, 1)})


def test_the_paper_world_leaves_the_scene_as_it_is():
    scene = sim.scenes.static(p0=3.9, e=0.1, seed=3)
    v = DEFAULT_PRIOR.values([0.0] * DEFAULT_PRIOR.n_dims)  # world 'paper'
    assert v["world"] == "paper"
    assert {k for k in v if k != "views"} == {"world", "sigma_area", "sigma_p0", "tension_sigma"}
    assert v["sigma_area"] == v["sigma_p0"] == v["tension_sigma"] == 0.0
    assert apply(scene, v).protocol_hash() == scene.protocol_hash()
    assert apply(scene, v).start == scene.start


def test_a_varied_draw_becomes_effects_read_from_the_scene_not_its_name():
    scene = sim.scenes.static(p0=3.9, e=0.1, seed=3)
    values = {"world": "varied", "start": "voronoi", "motility_v0": 0.37, "prep_scale": 2.0,
              "sigma_area": 0.3, "sigma_p0": 0.04, "tension_sigma": 0.1}
    out = apply(scene, values)
    assert out.start == "voronoi"
    assert {e.kind for e in out.tissue} == {"area_polydispersity", "shape_dispersion"}
    for before, after in zip(scene.phases, out.phases):
        assert after.effect("tension_fluctuations") is not None
        mot = before.effect("motility")
        if mot is not None and mot.active:
            assert after.effect("motility").v0 == 0.37 and after.steps == 2 * before.steps
        else:
            assert after.steps == before.steps
    # the same values applied to a scene with another name mean the same
    renamed = scene.replace(name="my_protocol")
    assert apply(renamed, values).protocol_hash() == out.protocol_hash()


def test_a_noise_preparation_replaces_the_motility_and_nothing_else():
    scene = sim.scenes.static(p0=3.9, e=0.1, seed=3)
    values = {"world": "varied", "start": "honeycomb", "prep": "noise", "prep_temperature": 0.004,
              "motility_v0": 0.37, "prep_scale": 0.5}
    out = apply(scene, values)
    for before, after in zip(scene.phases, out.phases):
        mot = before.effect("motility")
        if mot is not None and mot.active:  # the preparation: thermal noise in place of crawling
            assert after.effect("motility") is None and after.effect("noise").temperature == 0.004
            assert after.steps == round(0.5 * before.steps)
        else:
            assert after == before
    # a motility draw ignores the temperature; the paper's world has neither
    assert apply(scene, {**values, "prep": "motility"}).phases[0].effect("motility").v0 == 0.37
    assert "prep" not in DEFAULT_PRIOR.values([0.0] * DEFAULT_PRIOR.n_dims)
    with pytest.raises(LibraryError, match="prep must be"):
        apply(scene, {**values, "prep": "heat"})
    with pytest.raises(LibraryError, match="needs prep_temperature"):
        apply(scene, {k: v for k, v in values.items() if k != "prep_temperature"})
    with pytest.raises(LibraryError, match="must also draw prep_temperature"):
        NuisancePrior(tissue={"prep": Choice(("motility", "noise"))})
    # a scene with noise of its own in the preparation: the drawn temperature replaces it
    noisy = sim.scenes.static(p0=3.9, e=0.1, seed=3, noise=0.001)
    prep = apply(noisy, values).phases[0]
    assert [e.kind for e in prep.effects] == ["noise"] and prep.effect("noise").temperature == 0.004
    # a third of the varied tissues of a design are prepared by noise, at every temperature of the prior
    pts = sobol_design(256, p0=(3.7, 5.4), e=(0.0, 0.5), prior=DEFAULT_PRIOR, seed=1)
    varied = [pt.nuisance for pt in pts if pt.nuisance["world"] == "varied"]
    by_noise = [v for v in varied if v["prep"] == "noise"]
    assert 0.25 < len(by_noise) / len(varied) < 0.42
    temps = [v["prep_temperature"] for v in by_noise]
    assert min(temps) < 0.001 and max(temps) > 0.005


def test_a_tension_preparation_pulses_the_junctions_in_place_of_the_crawling():
    scene = sim.scenes.static(p0=3.9, e=0.1, seed=3)
    values = {"world": "varied", "prep": "tension", "prep_temperature": 0.004, "prep_tension": 0.4,
              "prep_tension_tau": 2.5, "prep_scale": 0.5, "tension_sigma": 0.05}
    out = apply(scene, values)
    for before, after in zip(scene.phases, out.phases):
        mot = before.effect("motility")
        if mot is not None and mot.active:  # the preparation: pulses, no crawling, no weaker fluctuations
            assert after.effect("motility") is None and after.effect("noise") is None
            pulses = [e for e in after.effects if e.kind == "tension_fluctuations"]
            assert len(pulses) == 1 and (pulses[0].sigma, pulses[0].tau) == (0.4, 2.5)
            assert after.steps == round(0.5 * before.steps)
        else:  # every other phase gets the tissue's own weak fluctuations
            assert after.effect("tension_fluctuations").sigma == 0.05
    # the meaning comes from the effects: the preparation does not change what is measured
    assert out.meaning() == scene.meaning()
    assert apply(scene, {k: v for k, v in values.items() if k != "prep_tension_tau"}).phases[0].effects[0].tau == 1.0
    with pytest.raises(LibraryError, match="needs prep_tension"):
        apply(scene, {k: v for k, v in values.items() if k != "prep_tension"})
    with pytest.raises(LibraryError, match="must also draw prep_tension"):
        NuisancePrior(tissue={"prep": Choice(("motility", "tension"))})
    NuisancePrior(tissue={"prep": Choice(("motility", "tension")), "prep_tension": Choice((0.3,))})  # no noise drawn
    with pytest.raises(LibraryError, match="'Tension' unknown"):
        NuisancePrior(tissue={"prep": Choice(("motility", "Tension"))})
    # the scene simulates
    assert sim.simulate(apply(scene.replace(n_cells=64), values)).n_cells == 64


def test_sobol_design_is_space_filling_deterministic_and_within_ranges():
    a = sobol_design(256, p0=(3.7, 5.4), e=(0.0, 0.5), prior=DEFAULT_PRIOR, seed=4)
    b = sobol_design(256, p0=(3.7, 5.4), e=(0.0, 0.5), prior=DEFAULT_PRIOR, seed=4)
    assert design_hash(a) == design_hash(b) != design_hash(sobol_design(256, p0=(3.7, 5.4), e=(0.0, 0.5),
                                                                        prior=DEFAULT_PRIOR, seed=5))
    p0 = np.array([p.p0 for p in a])
    e = np.array([p.e for p in a])
    assert p0.min() >= 3.7 and p0.max() <= 5.4 and e.min() >= 0 and e.max() <= 0.5
    # balanced: every eighth of each range holds 1/8 of the points (a Sobol net's property)
    for x, (lo, hi) in ((p0, (3.7, 5.4)), (e, (0.0, 0.5))):
        counts = np.histogram(x, bins=8, range=(lo, hi))[0]
        assert counts.min() >= 30 and counts.max() <= 34
    worlds = [p.nuisance["world"] for p in a]
    assert abs(worlds.count("paper") / len(worlds) - 1 / 3) < 0.03
    assert len({p.key for p in a}) == 256
    with pytest.raises(LibraryError, match="at least one tissue"):
        sobol_design(0, p0=(3.7, 5.4), e=(0.0, 0.5), prior=DEFAULT_PRIOR)


def test_views_for_drawn_microscopes_and_the_fallback():
    v = DEFAULT_PRIOR.values([0.3] * DEFAULT_PRIOR.n_dims)
    views = views_for(v, [View("exact")])
    assert [x.name for x in views] == ["img0", "img1"]
    assert dict(views[0].extra)["field"] == pytest.approx(v["views"][0]["field"])
    assert views_for({}, [View("exact")]) == [View("exact")]


def test_field_window_holds_the_asked_fraction_of_the_box():
    net = Network.from_tissue(sim.simulate(sim.scenes.static(p0=3.85, e=0.0, seed=1, n_cells=64)))
    lx, ly = net.box[:2]
    for field in (0.2, 0.5, 1.0):
        x0, y0, x1, y1 = field_window(net, field, seed=3)
        assert (x1 - x0) * (y1 - y0) == pytest.approx(field * lx * ly)
        assert (x1 - x0) / (y1 - y0) == pytest.approx(lx / ly)
    assert field_window(net, 0.5, 3) == field_window(net, 0.5, 3) != field_window(net, 0.5, 4)
    for bad in (0.0, 1.5, math.nan):
        with pytest.raises(ValueError, match="field"):
            field_window(net, bad, 0)


def test_an_image_view_gives_a_raw_and_a_labels_row_and_a_field_shows_fewer_cells():
    net = voronoi_network(144, seed=2, lloyd=10)
    full = View("img0", cell_diameter_px=20.0, snr=12.0)
    part = View("img1", cell_diameter_px=20.0, snr=12.0, extra=(("field", 0.35),))
    rows = measure_views(net, [View("exact"), full, part], measure_seed=5)
    assert [(r["view"], r["input"]) for r in rows] == [
        ("exact", "network"), ("img0", "raw"), ("img0", "labels"), ("img1", "raw"), ("img1", "labels")]
    by = {(r["view"], r["input"]): r for r in rows}
    assert by["img1", "labels"]["n_cells"] < 0.6 * by["img0", "labels"]["n_cells"]
    assert by["img1", "raw"]["field"] == 0.35 and "field" not in by["img0", "raw"]
    # the labels row reads the rendered polygons almost exactly; the raw row through the segmentation
    assert abs(by["img0", "labels"]["mean_p"] - by["exact", "network"]["mean_p"]) < 0.01
