"""Dynamics, protocols, physics and determinism of sim.simulate."""

import json

import numpy as np
import pytest

import sim
from sim.engine.run import Arrays, run
from sim.scene import Phase, Scene

from simhelpers import check_invariants, quick

HONEYCOMB_P = np.sqrt(8 * np.sqrt(3))


def test_simulate_returns_valid_tissue():
    t = sim.simulate(quick("static", p0=3.9, e=0.2))
    check_invariants(t)
    m = t.meta
    for key in ("scene", "p0", "e", "seed", "n_cells", "start", "scene_hash", "sim_version",
                "n_t1", "n_crossing_repairs", "energy", "steps"):
        assert key in m
    assert m["scene"] == "static" and m["start"] == "honeycomb" and m["n_cells"] == 36
    json.dumps(m, allow_nan=False)
    assert t.vertices.dtype == np.float64 and t.cell_vertices.dtype == np.int64
    assert t.cell_offsets.dtype == np.int64 and t.box.shape == (2,)


def test_type_error_for_non_scene():
    with pytest.raises(TypeError, match="sim.Scene"):
        sim.simulate("static")


def test_energy_never_rises_in_noise_free_relaxation():
    s = Scene(name="relax", p0=3.7, n_cells=36, start="voronoi", dt=0.002, seed=4,
              phases=(Phase("relax", 1, 1.0),))
    t = sim.simulate(s)
    energies = [sim.mechanics.energy(t, 3.7)]
    for _ in range(40):
        t = _relax(t, 25)
        energies.append(sim.mechanics.energy(t, 3.7))
    assert np.all(np.diff(energies) <= 1e-12)
    assert energies[-1] < energies[0]


def _relax(t, steps, p0=3.7, dt=0.002):
    scene = Scene(name="relax", p0=p0, n_cells=t.n_cells, dt=dt, phases=(Phase("relax", steps, 1.0),))
    st, _ = run(scene, state=Arrays.from_tissue(t))
    return st.tissue({})


@pytest.mark.parametrize("p0", [3.95, 4.2])
def test_fluid_relaxes_to_p0(p0):
    t = sim.simulate(quick("none", p0=p0, seed=2, n_cells=64, prep_motility_steps=1500,
                           prep_relax_steps=3000))
    p = t.shape_indices()
    assert abs(p.mean() - p0) < 0.01
    assert t.meta["energy"] / t.n_cells < 1e-3
    check_invariants(t)


def test_deep_solid_stays_above_honeycomb():
    t = sim.simulate(quick("none", p0=3.5, seed=1, n_cells=64))
    p = t.shape_indices()
    assert p.min() >= HONEYCOMB_P - 1e-6
    assert p.mean() == pytest.approx(HONEYCOMB_P, abs=0.01)
    check_invariants(t)


def test_static_stretch_is_affine_at_the_moment_of_stretch():
    e = 0.3
    base = quick("none", p0=3.5, seed=1, n_cells=36)
    before = sim.simulate(base)
    # the stretch part of one step of a one-step ramp (the hook alone): coordinates and box scale by 1 + e
    from sim.effects.static_stretch import RampParams, ramp_deform

    st = Arrays.from_tissue(before)
    s = st.kernel_state(np.ones(36), np.full(36, 3.5))
    ramp_deform(0, s, RampParams(e=e, ramp=1), np.random.default_rng(0))
    after = st.tissue({})
    f = 1 + e
    np.testing.assert_allclose(after.cell_areas(), before.cell_areas() * f ** 2, rtol=1e-10)
    np.testing.assert_allclose(after.box, before.box * f)


def test_static_scene_final_box_and_areas():
    e = 0.2
    t = sim.simulate(quick("static", p0=3.6, e=e, n_cells=36))
    np.testing.assert_allclose(np.prod(t.box), 36 * (1 + e) ** 2)
    np.testing.assert_allclose(t.cell_areas().mean(), (1 + e) ** 2)
    check_invariants(t)


def test_cyclic_ends_unstretched():
    s = quick("cyclic", p0=3.9, e=0.3, n_cells=36, cycles=10)
    t = sim.simulate(s)
    h = sim.simulate(quick("none", p0=3.9, n_cells=36))
    np.testing.assert_allclose(t.box, h.box, rtol=1e-12)
    # half-way through a cycle the box is stretched by 1 + e, at its end by 1
    frames = sim.trajectory(s.replace(phases=s.phases[:2] + (s.phases[2].replace(steps=50),)), every=25)
    prep = s.phases[0].steps + s.phases[1].steps
    at = {f.meta["step"]: f.box for f in frames}
    np.testing.assert_allclose(at[prep + 25], at[prep] * 1.3, rtol=1e-12)
    np.testing.assert_allclose(frames[-1].box, at[prep], rtol=1e-12)
    check_invariants(t)


def test_quench_lowers_p0():
    t = sim.simulate(quick("quench", p0=4.2, e=0.1, n_cells=36))
    assert t.meta["p0_final"] == pytest.approx(4.2 / 1.1)
    check_invariants(t)


def test_same_seed_byte_identical_file(tmp_path):
    s = quick("static", p0=4.0, e=0.1, seed=11)
    a, b = tmp_path / "a.npz", tmp_path / "b.npz"
    sim.simulate(s).save(a)
    sim.simulate(s).save(b)
    assert a.read_bytes() == b.read_bytes()
    c = tmp_path / "c.npz"
    sim.simulate(s.replace(seed=12)).save(c)
    assert c.read_bytes() != a.read_bytes()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.npz", "b.npz", "c.npz"]


def test_saved_file_format(tmp_path):
    t = sim.simulate(quick("none", p0=3.9, start="voronoi", n_cells=40))
    path = tmp_path / "net.npz"
    t.save(path)
    with np.load(path, allow_pickle=False) as z:
        assert set(z.files) == {"vertices", "cell_vertices", "cell_offsets", "box", "meta"}
        meta = json.loads(str(z["meta"]))
        assert meta["start"] == "voronoi"
        assert z["vertices"].dtype == np.float64 and z["cell_vertices"].dtype == np.int64
    back = sim.Tissue.load(path)
    np.testing.assert_array_equal(back.vertices, t.vertices)
    check_invariants(back)


def test_elastic_phases_draw_no_random_numbers():
    """Without motility or noise (and from a honeycomb, which draws nothing) the seed cannot matter:
    no random number is drawn; with motility it does."""
    s = quick("static", p0=3.9, e=0.1, prep_motility_steps=0)
    a, b = sim.simulate(s), sim.simulate(s.replace(seed=s.seed + 1))
    np.testing.assert_array_equal(a.vertices, b.vertices)
    m = quick("static", p0=3.9, e=0.1)
    assert not np.array_equal(sim.simulate(m).vertices, sim.simulate(m.replace(seed=m.seed + 1)).vertices)


def test_an_inactive_effect_is_left_out_of_the_step_loop():
    from sim.engine.compose import source

    text = source(())
    assert "rng.standard_normal" not in text and "h0_" not in text
    s = quick("static", p0=3.9, e=0.1, v0=0.0)   # motility with v0 = 0 is inactive
    a = sim.simulate(s)
    b = sim.simulate(quick("static", p0=3.9, e=0.1, prep_motility_steps=0).replace(
        phases=s.phases))  # same phases, nothing drawn either way
    np.testing.assert_array_equal(a.vertices, b.vertices)


def test_progress_callback():
    seen = []
    s = quick("none", p0=3.9)
    sim.simulate(s, progress=lambda done, total, phase: seen.append((done, total, phase)))
    assert seen[-1][0] == seen[-1][1] == s.total_steps
    assert [x[2] for x in seen] == ["prep_motility", "prep_relax"]


def test_noise_effect_runs_and_is_deterministic():
    s = Scene(name="noisy", p0=3.8, n_cells=36, seed=3,
              phases=(Phase("warm", 300, 1.0, (sim.Noise(0.002),)),))
    a, b = sim.simulate(s), sim.simulate(s)
    np.testing.assert_array_equal(a.vertices, b.vertices)
    check_invariants(a)
