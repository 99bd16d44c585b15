"""Biological variability as effects: per-cell targets, tension fluctuations (issue 11, item 1)."""

import numpy as np
import pytest

import sim
from sim.engine.run import Arrays, PhaseContext

from simhelpers import check_invariants, quick


def _perturbed(seed=0, n=36, sigma=0.08):
    t = sim.simulate(sim.scenes.none(p0=3.6, n_cells=n, prep_motility_steps=0, prep_relax_steps=0))
    rng = np.random.default_rng(seed)
    v = np.mod(t.vertices + sigma * rng.standard_normal(t.vertices.shape), t.box)
    return sim.Tissue(v, t.cell_vertices, t.cell_offsets, t.box, {})


def _fd(fun, t, h=1e-6):
    """Central finite differences of fun(tissue) with respect to every vertex coordinate."""
    F = np.zeros_like(t.vertices)
    for v in range(len(t.vertices)):
        for d in range(2):
            vals = []
            for sgn in (1, -1):
                x = t.vertices.copy()
                x[v, d] += sgn * h
                vals.append(fun(sim.Tissue(x, t.cell_vertices, t.cell_offsets, t.box, {})))
            F[v, d] = -(vals[0] - vals[1]) / (2 * h)
    return F


def test_forces_with_per_cell_targets_match_finite_differences():
    t = _perturbed(3)
    rng = np.random.default_rng(1)
    a0 = rng.uniform(0.6, 1.5, t.n_cells)
    p0 = rng.uniform(3.5, 4.3, t.n_cells)
    F = sim.mechanics.forces(t, p0, a0=a0, ka=1.2, kp=0.8)
    ref = _fd(lambda x: sim.mechanics.energy(x, p0, a0=a0, ka=1.2, kp=0.8), t)
    np.testing.assert_allclose(F, ref, atol=1e-6)


def test_per_cell_energy_is_the_sum_over_cells():
    t = _perturbed(4)
    a0 = np.linspace(0.7, 1.3, t.n_cells)
    p0 = np.linspace(3.6, 4.0, t.n_cells)
    A, P = t.cell_areas(), t.cell_perimeters()
    ref = np.sum((A - a0) ** 2 + (P - p0 * np.sqrt(a0)) ** 2)
    assert sim.mechanics.energy(t, p0, a0=a0) == pytest.approx(ref, rel=1e-12)


def _ctx(scene):
    C = scene.n_cells
    return PhaseContext(scene=scene, rng=np.random.default_rng(scene.seed), a0=np.full(C, scene.a0),
                        p0=np.full(C, scene.p0), p0_nominal=scene.p0)


@pytest.mark.parametrize("cv", [0.15, 0.3, 0.45])
def test_area_polydispersity_targets(cv):
    scene = sim.Scene(name="x", p0=3.9, n_cells=400, seed=5, tissue=(sim.AreaPolydispersity(cv),))
    ctx = _ctx(scene)
    scene.tissue[0].initial_targets(ctx)
    assert ctx.a0.mean() == pytest.approx(1.0, rel=1e-12)  # the box is at the mean target
    assert ctx.a0.std() / ctx.a0.mean() == pytest.approx(cv, rel=0.15)
    assert np.all(ctx.a0 > 0)
    assert np.all(ctx.p0 == 3.9)


@pytest.mark.parametrize("spread", [0.02, 0.06])
def test_shape_dispersion_targets(spread):
    scene = sim.Scene(name="x", p0=4.0, n_cells=256, seed=2, tissue=(sim.ShapeDispersion(spread),))
    ctx = _ctx(scene)
    scene.tissue[0].initial_targets(ctx)
    assert ctx.p0.mean() == pytest.approx(4.0, rel=1e-12)
    assert ctx.p0.std() / 4.0 == pytest.approx(spread, rel=0.02)


def test_zero_spread_reproduces_the_homogeneous_model_bit_for_bit():
    base = quick("static", p0=3.9, e=0.1, seed=3)
    ref = sim.simulate(base)
    ph = base.phases
    for variant in (base.replace(tissue=(sim.AreaPolydispersity(0.0), sim.ShapeDispersion(0.0))),
                    base.replace(phases=(ph[0].replace(effects=ph[0].effects + (sim.TensionFluctuations(0.0),)),)
                                 + ph[1:])):
        np.testing.assert_array_equal(sim.simulate(variant).vertices, ref.vertices)


def test_tissue_properties_do_not_shift_the_scenes_random_stream():
    """Drawing per-cell targets uses a stream of its own: the motility draws are unchanged, so a
    tiny spread gives nearly the same tissue (not a different random realisation)."""
    base = quick("none", p0=4.2, seed=8, n_cells=64)
    a = sim.simulate(base)
    b = sim.simulate(base.replace(tissue=(sim.ShapeDispersion(1e-9),)))
    assert np.max(np.abs(a.vertices - b.vertices)) < 1e-5


def test_a_polydisperse_fluid_relaxes_to_its_targets():
    s = quick("none", p0=4.2, seed=4, n_cells=100, prep_motility_steps=1000, prep_relax_steps=4000)
    s = s.replace(tissue=(sim.AreaPolydispersity(0.35),))
    t = sim.simulate(s)
    check_invariants(t)
    ctx = _ctx(s)
    s.tissue[0].initial_targets(ctx)
    A = t.cell_areas()
    assert np.corrcoef(A, ctx.a0)[0, 1] > 0.95
    assert A.std() / A.mean() == pytest.approx(ctx.a0.std() / ctx.a0.mean(), rel=0.1)


def test_shape_dispersion_survives_a_quench_with_the_same_factor():
    s = quick("quench", p0=4.2, e=0.2, seed=2).replace(tissue=(sim.ShapeDispersion(0.05),))
    ctx = _ctx(s)
    s.tissue[0].initial_targets(ctx)
    before = ctx.p0.copy()
    ctx.phase = s.phases[-1]
    q = s.phases[-1].effect("quench")
    q.end_phase(ctx)
    np.testing.assert_allclose(ctx.p0, before / 1.2, rtol=1e-12)
    check_invariants(sim.simulate(s))


# -- tension fluctuations ------------------------------------------------------------------------

def _tension_state(t, sigma=0.3, tau=1.0, dt=0.01):
    from sim.effects.tension_fluctuations import TensionParams
    from sim.engine.kernels import Core

    st = Arrays.from_tissue(t)
    C = st.n_cells
    s = st.kernel_state(np.ones(C), np.full(C, 3.8))
    eff = sim.TensionFluctuations(sigma, tau)
    ctx = _ctx(sim.Scene(name="x", p0=3.8, n_cells=C))
    ctx.core = Core(dt=dt, zeta=1.0, ka=1, kp=1, t1_threshold=0.01, t1_length=0.02, max_disp=0.5, e_limit=1e9,
                    max_repairs=10)
    eff.setup(ctx)
    return st, s, eff.record(ctx), TensionParams


def _junction_tensions(r, C):
    """{(a, b): λ} for every junction seen in the last step (from the smaller cell's table)."""
    out = {}
    for a in range(C):
        for m in range(r.used[a]):
            b = r.nb[a, m]
            if b > a and r.seen[a, m] == r.clock[0]:
                out[(a, int(b))] = r.lam[a, m]
    return out


def _line_energy(tissue, lam):
    """Σ λ_ab ℓ_ab over junctions, in NumPy (the junction of cells a, b is their shared edge)."""
    cells = tissue.cells()
    owner = {}
    for c, idx in enumerate(cells):
        for u, w in zip(idx, np.roll(idx, -1)):
            owner[(int(u), int(w))] = c
    space = tissue.space
    e = 0.0
    for (u, w), a in owner.items():
        b = owner[(w, u)]
        if a < b:
            d = space.minimum_image(tissue.vertices[w] - tissue.vertices[u])
            e += lam[(a, b)] * np.hypot(*d)
    return e


def test_tension_forces_match_finite_differences_of_the_line_energy():
    from sim.effects.tension_fluctuations import tension_forces

    t = _perturbed(5)
    st, s, r, P = _tension_state(t)
    rng = np.random.default_rng(0)
    tension_forces(0, s, r, rng)                       # draws every junction's tension
    lam = _junction_tensions(r, st.n_cells)
    assert len(lam) == 3 * t.n_cells                   # E = 3C junctions of a hexagonal-like tissue
    frozen = r._replace(decay=1.0, kick=0.0)           # keep the tensions for the force check
    s.force[:] = 0.0
    tension_forces(1, s, frozen, rng)
    assert _junction_tensions(frozen, st.n_cells) == lam
    np.testing.assert_allclose(s.force, _fd(lambda x: _line_energy(x, lam), t), atol=1e-6)


def test_tension_fluctuations_are_an_ornstein_uhlenbeck_process():
    from sim.effects.tension_fluctuations import tension_forces

    t = _perturbed(6)
    sigma, tau, dt = 0.2, 0.5, 0.01
    st, s, r, _ = _tension_state(t, sigma, tau, dt)
    rng = np.random.default_rng(3)
    series = []
    for step in range(6000):
        tension_forces(step, s, r, rng)
        if step >= 500 and step % 5 == 0:
            series.append(list(_junction_tensions(r, st.n_cells).values()))
    x = np.array(series)                               # (time, junction), the tissue is not moving
    assert x.std() == pytest.approx(sigma, rel=0.05)
    lag = int(round(tau / dt / 5))                     # one correlation time, in samples
    acf = np.mean([np.corrcoef(x[:-lag, j], x[lag:, j])[0, 1] for j in range(x.shape[1])])
    assert acf == pytest.approx(np.exp(-1.0), abs=0.05)


def test_a_tissue_with_tension_fluctuations_stays_valid_and_rearranges_more():
    base = quick("none", p0=3.75, seed=2, n_cells=64, prep_motility_steps=0, prep_relax_steps=3000)
    calm = sim.simulate(base)
    ph = base.phases
    noisy = base.replace(phases=(ph[1].replace(effects=(sim.TensionFluctuations(0.4, 1.0),)),))
    t = sim.simulate(noisy)
    check_invariants(t)
    assert t.meta["n_t1"] > calm.meta["n_t1"]
