import dataclasses
import math

import pytest

import sim
from sim.scene import Phase, Scene


def test_builtin_names_and_phases():
    assert set(sim.scenes.NAMES) >= {"none", "static", "cyclic", "quench", "static_surrogate"}
    s = sim.scenes.static(p0=3.9, e=0.2, seed=1)
    assert [p.name for p in s.phases] == ["prep_motility", "prep_relax", "stretch"]
    assert [p.steps for p in s.phases] == [3000, 3000, 5000]
    assert s.phases[0].effect("motility") is not None
    assert s.phases[1].effects == ()
    assert s.phases[2].effect("static_stretch") == sim.StaticStretch(0.2, 1000)
    assert s.n_cells == 256 and s.start == "honeycomb" and s.dt == 0.01
    c = sim.scenes.get("cyclic", p0=4.2, e=0.3, seed=2)
    assert c.phases[-1].zeta == 100.0
    assert c.phases[-1].steps == 150_000 and c.phases[-1].effect("cyclic_stretch").period_steps == 50
    q = sim.scenes.quench(p0=4.0, e=0.25)
    assert q.phases[-1].effect("quench").p0_final == pytest.approx(3.2)
    n = sim.scenes.none(p0=3.8)
    assert len(n.phases) == 2


def test_surrogate_stretch():
    s = sim.scenes.static_surrogate(p0=4.5, e=0.2)
    assert s.e == 0.2
    eff = s.phases[-1].effect("cyclic_surrogate")
    assert eff.e == 0.2 and eff.static_e == pytest.approx(math.sqrt(1.2) - 1)
    # it means what cyclic stretch at e means
    assert s.meaning().e_eff == pytest.approx(sim.scenes.cyclic(p0=4.5, e=0.2, cycles=10).meaning().e_eff, abs=1e-15)
    assert not s.meaning().area_pins_e


def test_unknown_name_lists_valid():
    with pytest.raises(sim.SceneError, match="static") as info:
        sim.scenes.get("stretchy", p0=3.9)
    assert isinstance(info.value, ValueError)
    for name in sim.scenes.NAMES:
        assert name in str(info.value)


def test_unknown_override_lists_valid():
    with pytest.raises(sim.SceneError, match="t1_threshold"):
        sim.scenes.static(p0=3.9, bogus=1)


def test_overrides():
    s = sim.scenes.static(p0=3.9, e=0.1, n_cells=64, dt=0.005, zeta=2.0, steps=123,
                          start="voronoi", t1_threshold=0.02, t1_length=0.05, v0=0.3, dr=0.5,
                          noise=0.01)
    assert s.n_cells == 64 and s.dt == 0.005 and s.start == "voronoi"
    assert s.phases[-1].zeta == 2.0 and s.phases[-1].steps == 123
    assert s.phases[0].effect("motility") == sim.Motility(0.3, 0.5)
    assert all(p.effect("noise") == sim.Noise(0.01) for p in s.phases)


@pytest.mark.parametrize("bad", [dict(p0=-1), dict(n_cells=2), dict(start="square"),
                                 dict(dt=0.0), dict(t1_length=0.005), dict(seed=-3)])
def test_validation(bad):
    kw = dict(p0=3.9)
    kw.update(bad)
    p0 = kw.pop("p0")
    with pytest.raises(sim.SceneError):
        sim.scenes.static(p0=p0, **kw) if "seed" not in kw else sim.scenes.static(p0, 0.0, **kw)


def test_cyclic_must_end_on_whole_period():
    with pytest.raises(sim.SceneError, match="whole number of periods"):
        sim.scenes.cyclic(p0=3.9, e=0.1, steps=125)


def test_frozen_and_replace():
    s = sim.scenes.none(p0=3.9)
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.p0 = 4.0
    t = s.replace(seed=5)
    assert t.seed == 5 and s.seed == 0
    with pytest.raises(sim.SceneError):
        s.replace(nonsense=1)


def test_toml_round_trip(tmp_path):
    for name in sim.scenes.NAMES:
        s = sim.scenes.get(name, p0=4.1, e=0.15, seed=7, noise=0.001)
        path = tmp_path / f"{name}.toml"
        s.to_toml(path)
        back = Scene.from_toml(path)
        assert back == s
        assert back.hash() == s.hash()


def test_hash_stable_and_sensitive():
    a = sim.scenes.static(p0=3.9, e=0.2, seed=1)
    b = sim.scenes.static(p0=3.9, e=0.2, seed=1)
    assert a.hash() == b.hash() and len(a.hash()) == 64
    int(a.hash(), 16)
    assert a.hash() != sim.scenes.static(p0=3.9, e=0.2, seed=2).hash()
    assert a.hash() != sim.scenes.static(p0=3.9, e=0.21, seed=1).hash()


def test_bad_toml(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("name = 'x'\np0 = [1, \n")
    with pytest.raises(sim.SceneError, match="bad.toml"):
        Scene.from_toml(p)
    p.write_text("name = 'x'\np0 = 3.9\nwhatever = 1\n")
    with pytest.raises(sim.SceneError, match="whatever"):
        Scene.from_toml(p)
    p.write_text("name = 'x'\np0 = 3.9\n[[phases]]\nname='a'\nsteps=10\n"
                 "[[phases.effects]]\nkind='levitation'\n")
    with pytest.raises(sim.SceneError, match="levitation"):
        Scene.from_toml(p)


def test_shipped_scene_files_load():
    import importlib.resources as res

    files = [f for f in res.files("sim.scenes").iterdir() if f.name.endswith(".toml")]
    assert {f.name for f in files} >= {"static.toml", "cyclic.toml", "quench.toml", "none.toml"}
    for f in files:
        with res.as_file(f) as path:
            s = Scene.from_toml(path)
        assert s.phases


def test_custom_scene():
    s = Scene(name="mine", p0=4.0, n_cells=36, phases=(
        Phase("warm", 100, 1.0, (sim.Motility(0.2, 1.0), sim.Noise(0.001))),
        Phase("hold", 100, 1.0, (sim.StaticStretch(0.1, 50), sim.Quench(3.8, 50))),
    ))
    assert s.total_steps == 200
    with pytest.raises(sim.SceneError):
        Phase("x", 10, 1.0, (sim.StaticStretch(0.1), sim.CyclicStretch(0.1)))
    with pytest.raises(sim.SceneError):
        Phase("x", 10, -1.0)


def test_import_is_light():
    import subprocess
    import sys

    code = "import sys, sim; sim.scenes.static(p0=3.9); print('numba' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_retarget_updates_effects():
    s = sim.scenes.static(p0=3.9, e=0.2, seed=1, n_cells=64, steps=777)
    t = s.retarget(p0=4.3, e=0.35, seed=9)
    assert (t.p0, t.e, t.seed, t.n_cells) == (4.3, 0.35, 9, 64)
    assert t.phases[-1].effect("static_stretch").e == 0.35 and t.phases[-1].steps == 777
    assert t == sim.scenes.static(p0=4.3, e=0.35, seed=9, n_cells=64, steps=777)
    c = sim.scenes.cyclic(p0=4.0, e=0.1).retarget(e=0.4)
    assert c.phases[-1].effect("cyclic_stretch").e == 0.4
    q = sim.scenes.quench(p0=4.0, e=0.1).retarget(p0=4.4)
    assert q.phases[-1].effect("quench").p0_final == pytest.approx(4.0)
    h = sim.scenes.static_surrogate(p0=4.0, e=0.1).retarget(e=0.44)
    assert h == sim.scenes.static_surrogate(p0=4.0, e=0.44)
