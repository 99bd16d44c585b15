"""Anisotropic stretch and simple shear: exact affine maps, a valid box under any shear, the meaning
of ``e`` and ``e_aniso``, forces in a tilted box against finite differences, nothing paid when absent."""

import dataclasses
import math

import numpy as np
import pytest

import sim
from sim.effects import AnisoCyclicStretch, AnisoStaticStretch, SimpleShear, StaticStretch
from sim.effects.affine import image_deformation, principal_stretches
from sim.engine.run import Arrays

from simhelpers import quick


def _relaxed(n=36, p0=3.6, seed=1):
    return sim.simulate(quick("none", p0=p0, seed=seed, n_cells=n))


def _edge_vectors(t):
    """Every cell's edge vectors (minimum image in the tissue's own box), concatenated."""
    box = t.space
    out = []
    for idx in t.cells():
        out.append(box.minimum_image(t.vertices[np.roll(idx, -1)] - t.vertices[idx]))
    return np.concatenate(out)


def _apply_hook(tissue, hook, record, t=0):
    st = Arrays.from_tissue(tissue)
    C = len(tissue.cell_offsets) - 1
    s = st.kernel_state(np.ones(C), np.full(C, 3.6))
    hook(t, s, record, np.random.default_rng(0))
    return st.tissue({})


def test_the_anisotropic_ramp_is_the_affine_map_diag_fx_fy():
    from sim.effects.aniso_static_stretch import axis_ramp_deform

    before = _relaxed()
    eff = AnisoStaticStretch(0.1, 0.2, ramp_steps=1)
    fx, fy = eff.factors
    assert (fx, fy) == pytest.approx((1.1 * 1.2, 1.1 / 1.2), abs=1e-15)
    after = _apply_hook(before, axis_ramp_deform, eff.record(None))
    np.testing.assert_allclose(_edge_vectors(after), _edge_vectors(before) * [fx, fy], atol=1e-12)
    np.testing.assert_allclose(after.box[:2], np.asarray(before.box)[:2] * [fx, fy], rtol=1e-14)
    np.testing.assert_allclose(after.cell_areas(), before.cell_areas() * fx * fy, rtol=1e-12)


@pytest.mark.parametrize("gamma", [0.3, -0.8, 2.7])
def test_simple_shear_is_exact_and_keeps_the_box_reduced(gamma):
    from sim.effects.simple_shear import shear_ramp_deform

    before = _relaxed()
    after = _apply_hook(before, shear_ramp_deform, SimpleShear(gamma, ramp_steps=1).record(None))
    F = np.array([[1.0, gamma], [0.0, 1.0]])
    np.testing.assert_allclose(_edge_vectors(after), _edge_vectors(before) @ F.T, atol=1e-12)
    lx, ly, xy = after.box
    assert (lx, ly) == pytest.approx(tuple(before.box[:2]), rel=1e-15)
    assert abs(xy) <= lx / 2 + 1e-12
    # the reduced tilt spans the sheared lattice: it differs from gamma * ly by whole lx
    k = (gamma * ly - xy) / lx
    assert k == pytest.approx(round(k), abs=1e-12)
    np.testing.assert_allclose(after.cell_areas(), before.cell_areas(), rtol=1e-12)


def test_a_long_shear_ramp_leaves_a_valid_tissue():
    """γ = 3 over 400 steps: the tilt is reduced again and again, every cell stays simple and
    positive, the areas fill the box, every edge is short (its minimum image is the true one)."""
    base = quick("none", p0=3.6, seed=2, n_cells=36)
    scene = base.replace(phases=base.phases + (sim.Phase("shear", 500, 1.0, (SimpleShear(3.0, 400),)),))
    t = sim.simulate(scene)
    lx, ly, xy = t.box
    assert abs(xy) <= lx / 2 + 1e-12 and lx * ly == pytest.approx(36.0, rel=1e-12)
    areas = t.cell_areas()
    assert np.all(areas > 0) and areas.sum() == pytest.approx(lx * ly, rel=1e-10)
    assert len(sim.mechanics.self_intersecting(t)) == 0
    assert np.abs(_edge_vectors(t)).max() < 0.25 * min(lx, ly)
    e1, e2, theta = principal_stretches(image_deformation(scene))
    assert (1 + e1) * (1 + e2) == pytest.approx(1.0, abs=1e-12)  # simple shear keeps areas
    assert 1 + e1 == pytest.approx((3 + math.sqrt(13)) / 2, rel=1e-12)  # (γ + sqrt(γ² + 4)) / 2
    assert theta == pytest.approx(math.degrees(0.5 * math.atan2(2 * 3.0, 3.0 ** 2)), abs=1e-9)


def test_forces_in_a_sheared_box_are_minus_the_energy_gradient():
    """Finite differences of the simulator's energy in the tilted box of a sheared tissue."""
    base = quick("none", p0=3.7, seed=3, n_cells=36)
    scene = base.replace(phases=base.phases + (sim.Phase("shear", 50, 1.0, (SimpleShear(0.7, 50),)),))
    t = sim.simulate(scene)
    assert t.box.shape == (3,) and t.box[2] != 0
    F = sim.mechanics.forces(t, 3.7)
    rng = np.random.default_rng(0)
    h = 1e-6
    for v in rng.choice(len(t.vertices), 8, replace=False):
        for k in range(2):
            plus, minus = t.vertices.copy(), t.vertices.copy()
            plus[v, k] += h
            minus[v, k] -= h
            num = -(sim.mechanics.energy(dataclasses.replace(t, vertices=plus), 3.7)
                    - sim.mechanics.energy(dataclasses.replace(t, vertices=minus), 3.7)) / (2 * h)
            assert F[v, k] == pytest.approx(num, rel=1e-5, abs=1e-7)


def test_aniso_static_scene_final_box_areas_and_meaning():
    e, a = 0.15, 0.1
    s = quick("aniso_static", p0=3.6, e=e, e_aniso=a, n_cells=36)
    t = sim.simulate(s)
    fx, fy = (1 + e) * (1 + a), (1 + e) / (1 + a)
    h = sim.simulate(quick("none", p0=3.6, n_cells=36))
    np.testing.assert_allclose(t.box[:2], np.asarray(h.box)[:2] * [fx, fy], rtol=1e-12)
    assert t.cell_areas().mean() == pytest.approx((1 + e) ** 2, rel=1e-12)
    m = s.meaning()
    assert m.e_eff == pytest.approx(e, abs=1e-14) and m.p0_eff == pytest.approx(3.6 / (1 + e))
    assert m.area_pins_e and m.drivers == ("aniso_static_stretch",)
    e1, e2, theta = principal_stretches(image_deformation(s))
    assert (e1, e2, theta) == pytest.approx((fx - 1, fy - 1, 0.0), abs=1e-12)
    # the mirror anisotropy 1 / (1 + a) - 1 stretches y as much as a stretched x: e1 along y
    mirror = quick("aniso_static", p0=3.6, e=e, e_aniso=1 / (1 + a) - 1, n_cells=36)
    assert principal_stretches(image_deformation(mirror)) == pytest.approx((fx - 1, fy - 1, 90.0), abs=1e-12)


def test_e_aniso_zero_is_the_isotropic_static_stretch():
    iso = quick("static", p0=3.7, e=0.2, n_cells=36)
    an = quick("aniso_static", p0=3.7, e=0.2, e_aniso=0.0, n_cells=36)
    a, b = sim.simulate(iso), sim.simulate(an)
    np.testing.assert_allclose(b.vertices, a.vertices, atol=1e-9)
    np.testing.assert_allclose(b.box, a.box, rtol=1e-14)
    assert an.meaning().e_eff == pytest.approx(iso.meaning().e_eff, abs=1e-15)


def test_the_grid_moves_e_and_leaves_e_aniso_and_the_protocol():
    s = sim.scenes.aniso_static(p0=3.8, e=0.1, e_aniso=0.2)
    r = s.retarget(p0=4.0, e=0.3)
    eff = r.phases[-1].effect("aniso_static_stretch")
    assert (eff.e, eff.e_aniso) == (0.3, 0.2)
    assert r.protocol_hash() == s.protocol_hash() == sim.scenes.aniso_static(p0=3.8, e=0.0).protocol_hash()
    assert eff.with_anisotropy(0.05).e_aniso == 0.05
    assert AnisoStaticStretch(0.0, 0.0).active is False and AnisoStaticStretch(0.0, 0.1).active


def test_from_axes_round_trips():
    eff = AnisoStaticStretch.from_axes(0.39, 0.0)
    assert eff.factors == pytest.approx((1.39, 1.0), abs=1e-14)
    assert eff.e == pytest.approx(math.sqrt(1.39) - 1) and eff.e_aniso == pytest.approx(math.sqrt(1.39) - 1)


def test_cyclic_anisotropic_stretch_ends_unstretched_and_peaks_half_way():
    s = quick("aniso_cyclic", p0=3.9, e=0.2, e_aniso=0.15, n_cells=36, cycles=4)
    prep = s.phases[0].steps + s.phases[1].steps
    frames = sim.trajectory(s.replace(phases=s.phases[:2] + (s.phases[2].replace(steps=50),)), every=25)
    at = {f.meta["step"]: np.asarray(f.box) for f in frames}
    fx, fy = 1.2 * 1.15, 1.2 / 1.15
    np.testing.assert_allclose(at[prep + 25][:2], at[prep][:2] * [fx, fy], rtol=1e-12)
    np.testing.assert_allclose(at[prep + 50], at[prep], rtol=1e-12)
    m = s.meaning()
    cyc = quick("cyclic", p0=3.9, e=0.2, n_cells=36, cycles=4).meaning()
    assert m.e_eff == pytest.approx(cyc.e_eff, abs=1e-15) and not m.area_pins_e and m.image_stretch == 1.0
    assert principal_stretches(image_deformation(s))[:2] == pytest.approx((0.0, 0.0), abs=1e-12)
    assert AnisoCyclicStretch(0.2, 0.15).felt_factors() == pytest.approx((math.sqrt(fx), math.sqrt(fy)))


def test_whole_periods_are_required():
    with pytest.raises(sim.SceneError, match="whole number of periods"):
        sim.scenes.aniso_cyclic(p0=3.9, e=0.1, e_aniso=0.1, steps=125)


@pytest.mark.parametrize("bad", [dict(e=-1.0), dict(e_aniso=-1.5), dict(e=float("nan")), dict(ramp_steps=0),
                                 dict(ramp_steps=2.5), dict(e_aniso="x")])
def test_validation(bad):
    kw = {"e": 0.1, "e_aniso": 0.1, **bad}
    with pytest.raises(sim.SceneError):
        AnisoStaticStretch(**kw)


def test_one_deformation_per_phase():
    with pytest.raises(sim.SceneError, match="cannot be combined"):
        sim.Phase("x", 10, 1.0, (StaticStretch(0.1), SimpleShear(0.2)))
    with pytest.raises(sim.SceneError, match="cannot be combined"):
        sim.Phase("x", 10, 1.0, (AnisoStaticStretch(0.1, 0.1), SimpleShear(0.2)))


def test_scene_files_round_trip(tmp_path):
    import importlib.resources as res

    for name in ("aniso_static", "aniso_cyclic"):
        s = sim.scenes.get(name, p0=4.1, e=0.15, seed=7, e_aniso=0.12, cycles=10)
        s.to_toml(tmp_path / f"{name}.toml")
        assert sim.Scene.from_toml(tmp_path / f"{name}.toml") == s
        with res.as_file(res.files("sim.scenes") / f"{name}.toml") as path:
            shipped = sim.Scene.from_toml(path)
        assert shipped.phases[-1].effects[0].kind == f"{name}_stretch"
    shear = sim.Scene(name="sheared", p0=3.7, n_cells=16, phases=(sim.Phase("s", 10, 1.0, (SimpleShear(0.4, 5),)),))
    shear.to_toml(tmp_path / "s.toml")
    assert sim.Scene.from_toml(tmp_path / "s.toml") == shear


def test_an_absent_anisotropy_adds_no_code_to_the_step_loop():
    from sim.engine.compose import source

    plain = quick("static", p0=3.8, e=0.1, n_cells=36)
    inactive = plain.replace(phases=plain.phases[:2] + (plain.phases[2].replace(effects=(AnisoStaticStretch(0.0, 0.0),)),))
    from sim.engine.run import _active

    assert _active(inactive.phases[2].effects) == ()
    assert "axis_ramp_deform" not in source(()) and "shear_ramp_deform" not in source(())
    assert "axis_ramp_deform" in source((AnisoStaticStretch,))
