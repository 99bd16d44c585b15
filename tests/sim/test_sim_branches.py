"""Shared preparations (sim.prepare / start=, sim.simulate_branches) and early stops (stop=, every=):
a branch is byte for byte the straight run, a stopped run is the shorter scene."""

import numpy as np
import pytest

import sim

SHORT = dict(n_cells=36, prep_motility_steps=300, prep_relax_steps=200)


def _same(a: sim.Tissue, b: sim.Tissue) -> None:
    np.testing.assert_array_equal(a.vertices, b.vertices)
    np.testing.assert_array_equal(a.cell_vertices, b.cell_vertices)
    np.testing.assert_array_equal(a.cell_offsets, b.cell_offsets)
    np.testing.assert_array_equal(a.box, b.box)
    for key in ("n_t1", "n_crossing_repairs", "energy", "steps", "scene_hash"):
        assert a.meta[key] == b.meta[key], key


def _busy(p0=4.3, e=0.0, seed=3):
    """Every kind of randomness and state an effect keeps: motility in the preparation, noise and
    tension fluctuations in every phase, per-cell target areas."""
    base = sim.scenes.static(p0=p0, e=e, seed=seed, noise=0.002, steps=300, ramp_steps=100, **SHORT)
    phases = tuple(ph.replace(effects=ph.effects + (sim.TensionFluctuations(0.05, 0.5),)) for ph in base.phases)
    return base.replace(phases=phases, tissue=(sim.AreaPolydispersity(0.2),))


@pytest.mark.parametrize("make", [
    lambda e: sim.scenes.static(p0=4.0, e=e, seed=1, steps=300, ramp_steps=100, **SHORT),
    lambda e: sim.scenes.cyclic(p0=4.4, e=e, seed=2, cycles=6, **SHORT),
    lambda e: sim.scenes.quench(p0=4.4, e=e, seed=4, steps=300, ramp_steps=100, **SHORT),
    lambda e: _busy(e=e),
    lambda e: sim.scenes.static(p0=4.0, e=e, seed=5, start="voronoi", n_cells=30, prep_motility_steps=300,
                                prep_relax_steps=200, steps=300, ramp_steps=100),
], ids=["static", "cyclic", "quench", "busy", "voronoi"])
def test_a_branch_is_the_straight_run(make):
    template = make(0.0)
    prep = sim.prepare(template)
    assert prep.phase == len(template.phases) - 1 and prep.done == template.total_steps - template.phases[-1].steps
    for e in (0.1, 0.3):
        scene = template.retarget(e=e)
        _same(sim.simulate(scene, start=prep), sim.simulate(scene))


def test_a_checkpoint_serves_many_branches_unchanged():
    template = sim.scenes.static(p0=4.3, e=0.0, seed=7, steps=300, ramp_steps=100, **SHORT)
    prep = sim.prepare(template)
    pos = prep.arrays["pos"].copy()
    first = sim.simulate(template.retarget(e=0.2), start=prep)
    sim.simulate(template.retarget(e=0.4), start=prep)
    np.testing.assert_array_equal(prep.arrays["pos"], pos)
    _same(sim.simulate(template.retarget(e=0.2), start=prep), first)


def test_prepare_any_number_of_phases():
    scene = sim.scenes.static(p0=4.0, e=0.2, seed=1, steps=300, ramp_steps=100, **SHORT)
    straight = sim.simulate(scene)
    for k in (0, 1, 2, 3):
        _same(sim.simulate(scene, start=sim.prepare(scene, k)), straight)
    with pytest.raises(ValueError, match="between 0 and 3"):
        sim.prepare(scene, 4)


@pytest.mark.parametrize("change, why", [
    (dict(p0=4.1), "p0"),
    (dict(seed=2), "seed"),
    (dict(n_cells=64), "n_cells"),
    (dict(prep_relax_steps=250), "phase"),
    (dict(v0=0.7), "phase"),
])
def test_an_incompatible_scene_is_refused(change, why):
    base = dict(p0=4.0, e=0.0, seed=1, steps=300, ramp_steps=100, **SHORT)
    prep = sim.prepare(sim.scenes.static(**base))
    other = sim.scenes.static(**{**base, **change, "e": 0.2})
    with pytest.raises(ValueError, match=why):
        sim.simulate(other, start=prep)


def test_a_setup_effect_that_differs_is_refused():
    """Motility draws the polarities at the start of the run from the instance of the last phase
    that has it: a branch with other motility in its main phase cannot share the start."""
    base = sim.scenes.static(p0=4.0, e=0.0, seed=1, steps=300, ramp_steps=100, **SHORT)
    main = base.phases[-1]
    a = base.replace(phases=base.phases[:-1] + (main.replace(effects=main.effects + (sim.Motility(0.1, 1.0),)),))
    b = base.replace(phases=base.phases[:-1] + (main.replace(effects=main.effects + (sim.Motility(0.2, 1.0),)),))
    with pytest.raises(ValueError, match="set up at the start"):
        sim.simulate(b, start=sim.prepare(a))


def test_simulate_branches():
    template = sim.scenes.static(p0=4.2, e=0.0, seed=9, steps=300, ramp_steps=100, **SHORT)
    scenes = [template.retarget(e=e) for e in (0.0, 0.15, 0.3)]
    for got, scene in zip(sim.simulate_branches(scenes), scenes):
        _same(got, sim.simulate(scene))
    with pytest.raises(ValueError, match="share no start"):
        sim.simulate_branches([scenes[0], scenes[1].retarget(seed=10)])
    assert sim.simulate_branches([]) == []


def test_a_stopped_run_is_the_shorter_scene():
    """Stopping the cyclic phase after 10 of 40 cycles gives the scene of 10 cycles, byte for byte."""
    long = sim.scenes.cyclic(p0=4.4, e=0.2, seed=2, cycles=40, **SHORT)
    asked = []

    def stop(frame):
        asked.append((frame.meta["step"], frame.meta["phase_step"]))
        return frame.meta["phase_step"] >= 500

    got = sim.simulate(long, stop=stop, every=100)
    assert asked == [(500 + 100 * k, 100 * k) for k in range(1, 6)]
    assert got.meta["stopped_early"] and got.meta["steps"] == 1000 and got.meta["steps_planned"] == 2500
    short = sim.simulate(sim.scenes.cyclic(p0=4.4, e=0.2, seed=2, cycles=10, **SHORT))
    np.testing.assert_array_equal(got.vertices, short.vertices)
    np.testing.assert_array_equal(got.cell_vertices, short.cell_vertices)
    never = sim.simulate(long, stop=lambda frame: False, every=500)
    assert not never.meta["stopped_early"] and never.meta["steps"] == 2500


def test_stop_intervals_must_fall_on_whole_cycles():
    scene = sim.scenes.cyclic(p0=4.4, e=0.2, seed=2, cycles=20, **SHORT)
    with pytest.raises(ValueError, match="periods"):
        sim.simulate(scene, stop=lambda f: True, every=125)
    odd = scene.replace(phases=(scene.phases[0].replace(steps=337),) + scene.phases[1:])
    got = sim.simulate(odd, stop=lambda f: f.meta["phase_step"] >= 150, every=150)  # frames count from the phase
    assert got.meta["steps"] == 337 + 200 + 150
    with pytest.raises(ValueError, match="positive whole number"):
        sim.simulate(scene, stop=lambda f: True, every=0)
    with pytest.raises(ValueError, match="give stop too"):
        sim.simulate(scene, every=100)


def test_stopped_branches():
    template = sim.scenes.cyclic(p0=4.4, e=0.0, seed=2, cycles=40, **SHORT)
    scenes = [template.retarget(e=e) for e in (0.1, 0.2)]
    got = sim.simulate_branches(scenes, make_stop=lambda sc: (lambda f: f.meta["phase_step"] >= 250 * (1 + 10 * sc.e)),
                                every=50)
    assert [t.meta["steps"] - 500 for t in got] == [500, 750]
    for t, sc in zip(got, scenes):
        _same(t, sim.simulate(sc, stop=lambda f, sc=sc: f.meta["phase_step"] >= 250 * (1 + 10 * sc.e), every=50))
