"""Hard corners: strong stretch in the fluid, deep solid, too-large dt, long runs."""

import numpy as np
import pytest

import sim

from simhelpers import check_invariants, quick


def test_too_large_dt_raises_with_step_phase_scene(tmp_path):
    s = quick("static", p0=3.9, e=0.2, dt=0.9)  # allowed (dt / zeta <= 1), but far too large
    with pytest.raises(sim.SimulationError) as info:
        sim.simulate(s)
    msg = str(info.value)
    assert "scene 'static'" in msg and "phase 'prep_motility'" in msg and "step" in msg
    assert "dt" in msg
    assert isinstance(info.value, RuntimeError)
    assert info.value.phase == "prep_motility" and info.value.step is not None


def test_fluid_strong_stretch_no_self_intersections():
    t = sim.simulate(quick("static", p0=4.5, e=0.5, n_cells=64, prep_motility_steps=2000,
                           prep_relax_steps=1000, steps=1500, ramp_steps=1000))
    check_invariants(t)
    np.testing.assert_allclose(np.prod(t.box), 64 * 1.5 ** 2)


@pytest.mark.parametrize("p0", [4.2, 4.5, 4.6])
def test_fluid_preparation_never_self_intersecting(p0):
    t = sim.simulate(quick("none", p0=p0, seed=3, n_cells=64, prep_motility_steps=3000,
                           prep_relax_steps=1000))
    check_invariants(t)
    assert t.meta["n_crossing_repairs"] >= 0


def test_deep_solid_voronoi():
    t = sim.simulate(quick("none", p0=3.5, start="voronoi", n_cells=64))
    check_invariants(t)
    assert t.shape_indices().mean() > np.sqrt(8 * np.sqrt(3))


@pytest.mark.slow
def test_long_cyclic_run():
    t = sim.simulate(sim.scenes.cyclic(p0=4.2, e=0.3, seed=1, n_cells=64, cycles=2000))
    check_invariants(t)
    assert t.meta["steps"] == 6000 + 100_000


@pytest.mark.slow
@pytest.mark.parametrize("p0", [4.2, 4.5, 4.6])
@pytest.mark.parametrize("start", ["honeycomb", "voronoi"])
def test_full_size_fluid_preparations(p0, start):
    for seed in range(3):
        t = sim.simulate(sim.scenes.static(p0=p0, e=0.5, seed=seed, start=start))
        check_invariants(t)
