"""A scene means what its effects mean: renamed scenes calibrate identically, mixed effects compose."""

import importlib.resources as res
import json

import pytest

import sim
from cvtinfer.calibration.build import calibrate
from cvtinfer.calibration.views import View
from cvtinfer.inference.card import card_path

SMALL = dict(n_cells=36)


def _shipped(name):
    with res.as_file(res.files("sim.scenes") / f"{name}.toml") as path:
        return sim.Scene.from_toml(path)


def _small_cyclic(name):
    s = _shipped("cyclic")
    phases = (s.phases[0].replace(steps=200), s.phases[1].replace(steps=200), s.phases[2].replace(steps=500))
    return s.replace(name=name, phases=phases, **SMALL)


def test_a_renamed_cyclic_scene_builds_byte_identical_rows_and_the_same_card_semantics(tmp_path):
    out = {}
    for name in ("cyclic", "my_heartbeat"):
        path = tmp_path / f"{name}.toml"
        _small_cyclic(name).to_toml(path)
        lib = calibrate(path, tmp_path / f"{name}.csv", p0="3.9:4.1:0.2", e="0.1:0.3:0.2", seeds=2,
                        views=[View("exact")], workers=1, progress=False)
        out[name] = (lib.read_bytes(), json.loads(card_path(lib).read_text()))
    (rows_a, card_a), (rows_b, card_b) = out["cyclic"], out["my_heartbeat"]
    assert rows_a == rows_b
    for key in ("protocol_hash", "area_pins_e", "measured_phase", "grid_drivers", "grid"):
        assert card_a[key] == card_b[key], key
    assert card_a["area_pins_e"] is False and card_a["grid_drivers"] == ["cyclic_stretch"]


def test_a_cyclic_stretch_under_any_name_means_cyclic_stretch():
    s = _small_cyclic("static")  # the name of another scene changes nothing
    m = s.retarget(e=0.44).meaning()
    assert m.e_eff == pytest.approx(0.2, abs=1e-12) and not m.area_pins_e
    assert s.hash() == _small_cyclic("anything").hash()
    assert s.protocol_hash() == _small_cyclic("anything").protocol_hash()


@pytest.mark.parametrize("builder,e,e_eff,pins", [
    ("none", 0.3, 0.0, False),
    ("static", 0.3, 0.3, True),
    ("cyclic", 0.44, 0.2, False),
    ("static_surrogate", 0.44, 0.2, False),
    ("quench", 0.25, 0.25, False),
])
def test_meaning_of_the_built_in_scenes(builder, e, e_eff, pins):
    m = sim.scenes.get(builder, p0=4.0, e=e, cycles=10).meaning() if builder == "cyclic" else \
        sim.scenes.get(builder, p0=4.0, e=e).meaning()
    assert m.e_eff == pytest.approx(e_eff, abs=1e-12)
    assert m.p0_eff == pytest.approx(4.0 / (1 + e_eff), abs=1e-12)
    assert m.area_pins_e is pins


def test_a_scene_mixing_a_stretch_and_a_quench_composes_them():
    """Documented rule (docs/scenes.md): every effect that follows the grid takes the same e;
    stretches multiply the felt stretch, a quench sets the target shape index."""
    base = sim.scenes.static(p0=4.2, e=0.2)
    mixed = base.replace(phases=base.phases + (sim.Phase("quench", 2000, 1.0, (sim.Quench(4.2 / 1.2, 1000),)),))
    m = mixed.meaning()
    assert m.drivers == ("static_stretch", "quench")
    assert m.p0_eff == pytest.approx(4.2 / 1.2 / 1.2)
    assert m.e_eff == pytest.approx(1.2 * 1.2 - 1)
    assert m.area_pins_e  # the image is still taken stretched by 1 + e
    again = mixed.retarget(e=0.1).meaning()
    assert again.p0_eff == pytest.approx(4.2 / 1.1 / 1.1)


def test_a_partial_ramp_is_measured_where_it_stopped():
    s = sim.scenes.static(p0=4.0, e=0.4, steps=500, ramp_steps=1000)
    assert s.meaning().image_stretch == pytest.approx(1.2)
    q = sim.scenes.quench(p0=4.0, e=0.25, steps=500, ramp_steps=1000)
    assert q.meaning().p0_eff == pytest.approx(4.0 - 0.5 * (4.0 - 3.2))


def test_a_card_without_area_pins_e_takes_it_from_its_scene_template_never_from_its_name():
    from cvtinfer.inference.library import Library
    from test_inference import synthetic_table

    table = synthetic_table(seeds=2)
    static_tpl = sim.scenes.static(p0=4.0, e=0.1).to_dict()
    cyclic_tpl = sim.scenes.cyclic(p0=4.0, e=0.1, cycles=10).to_dict()
    assert Library(table, {"scene": "cyclic", "scene_template": static_tpl}).area_pins_e is True
    assert Library(table, {"scene": "static", "scene_template": cyclic_tpl}).area_pins_e is False
    assert Library(table, {"scene": "static"}).area_pins_e is False  # no knowledge: no pinning
