"""Rigidity (sim.rigidity): shear modulus against closed forms, finite differences and the Hessian.

Independent references used here: the honeycomb's closed-form modulus, a NumPy energy on the
box of :mod:`sim.box` (finite differences of it for the virial stress and the affine modulus), and
the linear-response formula ``G = G_affine - Xi^T H^+ Xi / V`` with the Hessian ``H`` and the
mixed derivative ``Xi`` taken by finite differences of the forces (not by FIRE).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import sim
from sim.box import Box
from sim.rigidity import (FLUID_G, P_HONEYCOMB, felt_state, honeycomb_shear_modulus, library_columns,
                          shear_modulus, t1_rate, unstretched_state)


def honeycomb(n=16, p0=3.5):
    return sim.simulate(sim.scenes.none(p0=p0, n_cells=n, prep_motility_steps=0, prep_relax_steps=0))


def disordered(p0=3.6, n=36, seed=3):
    """A random Voronoi tissue (relaxed gently by the simulator's start), not yet minimised."""
    return sim.simulate(sim.scenes.none(p0=p0, n_cells=n, start="voronoi", seed=seed,
                                        prep_motility_steps=0, prep_relax_steps=0))


def np_energy(pos, cells, box: Box, ka, kp, a0, P0):
    """NumPy vertex-model energy on a (possibly tilted) box, per-cell targets."""
    e = 0.0
    for c, idx in enumerate(cells):
        d = box.minimum_image(np.diff(pos[np.r_[idx, idx[:1]]], axis=0))
        xy = np.concatenate([[[0.0, 0.0]], np.cumsum(d[:-1], 0)])
        A = 0.5 * (np.dot(xy[:, 0], np.roll(xy[:, 1], -1)) - np.dot(np.roll(xy[:, 0], -1), xy[:, 1]))
        P = np.linalg.norm(d, axis=1).sum()
        e += ka * (A - a0[c]) ** 2 + kp * (P - P0[c]) ** 2
    return e


def deformed_energy(t, F, ka, kp, a0, P0):
    """Energy after the homogeneous deformation F (upper triangular) of box and vertices."""
    box = t.space
    return np_energy(t.vertices @ np.asarray(F).T, t.cells(), box.deformed(F), ka, kp, a0, P0)


# ------------------------------------------------------------------------------ closed forms
@pytest.mark.parametrize("p0", [3.0, 3.5, 3.7])
@pytest.mark.parametrize("n", [16, 64])
def test_honeycomb_matches_closed_form(p0, n):
    r = shear_modulus(honeycomb(n, p0), p0)
    expected = honeycomb_shear_modulus(p0)
    assert expected == pytest.approx(P_HONEYCOMB * (P_HONEYCOMB - p0) / 2, rel=1e-15)
    assert r.G == pytest.approx(expected, rel=5e-5)
    assert r.G_energy == pytest.approx(expected, rel=5e-5)
    assert r.stress_xy == pytest.approx(0.0, abs=1e-9)   # isotropic: no prestress in shear
    assert r.n_t1 == 0 and r.n_t1_sheared == 0
    assert r.G_affine > r.G  # relaxation (the sublattice shift) softens


def test_honeycomb_closed_form_from_fermat_point():
    """Independent of the simulator: the sheared honeycomb's relaxed perimeter is twice the
    Fermat-point length of the triangle of its three bond ends (scipy), so
    G = 2 kp (P - P0) P'' / A0 with P'' from a finite difference."""
    from scipy.optimize import minimize

    l = math.sqrt(2.0 / (3.0 * math.sqrt(3.0)))  # side of the unit-area hexagon
    ends = l * np.array([[math.cos(a), math.sin(a)] for a in (np.pi / 2, np.pi / 2 + 2 * np.pi / 3,
                                                               np.pi / 2 + 4 * np.pi / 3)])

    def perimeter(g):
        F = np.array([[1.0, g], [0.0, 1.0]])
        b = ends @ F.T
        res = minimize(lambda u: np.linalg.norm(b - u, axis=1).sum(), np.zeros(2), method="Nelder-Mead",
                       options={"xatol": 1e-13, "fatol": 1e-15, "maxiter": 20000})
        return 2.0 * res.fun

    h = 1e-3
    P = perimeter(0.0)
    assert P == pytest.approx(P_HONEYCOMB, rel=1e-10)
    d2 = (perimeter(h) + perimeter(-h) - 2 * P) / h ** 2
    assert d2 == pytest.approx(P_HONEYCOMB / 4, rel=1e-4)  # P(γ) = P_hex (1 + γ²/8)
    for p0 in (3.2, 3.6):
        assert honeycomb_shear_modulus(p0) == pytest.approx(2 * (P - p0) * d2, rel=1e-4)


def test_honeycomb_is_floppy_above_p_hex():
    assert honeycomb_shear_modulus(3.9) == 0.0
    # the perfect honeycomb is a stationary point (a saddle) at p0 > P_hex: the shear finds the
    # way down, and the modulus is that of the minimum below it
    t = honeycomb(16, 3.9)
    r = shear_modulus(t, 3.9)
    assert r.energy < 1e-12  # cells reach their targets
    assert abs(r.G) < 1e-6 and r.G_energy > -1e-6
    rng = np.random.default_rng(0)
    jiggled = sim.Tissue(t.space.wrap(t.vertices + rng.normal(0, 0.01, t.vertices.shape)), t.cell_vertices,
                         t.cell_offsets, t.box, {})
    r = shear_modulus(jiggled, 3.9)
    assert r.energy < 1e-12 and abs(r.G) < 1e-6


# ------------------------------------------------------------------------------ stress kernel
@pytest.mark.parametrize("tilt", [0.0, 1.3])
def test_virial_stress_and_affine_modulus_match_energy_derivatives(tilt):
    from sim.engine import minimize as M
    from sim.engine.run import Arrays

    t = disordered(3.7, n=36, seed=5)
    if tilt:  # the same network on a tilted box (simple shear of everything)
        F = np.array([[1.0, tilt / t.space.ly], [0.0, 1.0]])
        box = t.space.deformed(F)
        t = sim.Tissue(box.wrap(t.vertices @ F.T), t.cell_vertices, t.cell_offsets, box.to_array(), {})
    C = t.n_cells
    rng = np.random.default_rng(0)
    ka, kp = 1.3, 0.7
    a0 = rng.uniform(0.8, 1.2, C)
    P0 = rng.uniform(3.5, 3.9, C) * np.sqrt(a0)
    st = Arrays.from_tissue(t)
    out = np.zeros(4)
    M.stress(st.pos, st.cv, st.cn, st.box, ka, kp, a0, P0, out)
    h = 1e-5
    e = {}
    for name, F in {"xx": [[1 + h, 0], [0, 1]], "-xx": [[1 - h, 0], [0, 1]],
                    "yy": [[1, 0], [0, 1 + h]], "-yy": [[1, 0], [0, 1 - h]],
                    "g": [[1, h], [0, 1]], "-g": [[1, -h], [0, 1]], "0": np.eye(2)}.items():
        e[name] = deformed_energy(t, F, ka, kp, a0, P0)
    assert out[0] == pytest.approx((e["xx"] - e["-xx"]) / (2 * h), rel=1e-6)
    assert out[1] == pytest.approx((e["yy"] - e["-yy"]) / (2 * h), rel=1e-6)
    assert out[2] == pytest.approx((e["g"] - e["-g"]) / (2 * h), rel=1e-5, abs=1e-6)
    H = 1e-3
    d2 = (deformed_energy(t, [[1, H], [0, 1]], ka, kp, a0, P0) + deformed_energy(t, [[1, -H], [0, 1]], ka, kp, a0, P0)
          - 2 * e["0"]) / H ** 2
    assert out[3] == pytest.approx(d2, rel=1e-5)


def test_affine_shear_kernel_maps_edges_and_keeps_areas():
    from sim.engine import minimize as M
    from sim.engine.run import Arrays

    t = disordered(3.7, n=36, seed=2)
    st = Arrays.from_tissue(t)
    g = 0.07
    M.affine_shear(st.pos, st.box, g)
    out = st.tissue({})
    assert out.box[2] == pytest.approx(g * t.box[1])
    np.testing.assert_allclose(out.cell_areas(), t.cell_areas(), rtol=1e-12)
    F = np.array([[1.0, g], [0.0, 1.0]])
    for a, b in zip(t.cell_polygons()[:5], out.cell_polygons()[:5]):
        np.testing.assert_allclose(np.diff(b, axis=0), np.diff(a, axis=0) @ F.T, atol=1e-12)
    assert np.all(out.vertices >= 0) and np.all(out.vertices < out.box[:2])


# ------------------------------------------------------------------------------ linear response
def _hessian_modulus(t, ka, kp, a0, P0):
    """G from the Hessian (finite differences of the kernel forces): G_aff - Xi H^+ Xi / V."""
    from sim.engine import kernels as K
    from sim.engine.run import Arrays

    st = Arrays.from_tissue(t)
    C, V = len(st.cn), len(st.pos)

    def forces(pos, box):
        F = np.zeros((V, 2))
        K.geometry_forces(pos, st.cv, st.cn, box, ka, kp, a0, P0, F, np.zeros(C), np.zeros(C),
                          np.zeros(C, dtype=np.uint8), 0.0)
        return F.ravel()

    x0 = st.pos.copy()
    box = st.box.copy()
    h = 1e-6
    H = np.zeros((2 * V, 2 * V))
    for j in range(2 * V):
        xp = x0.copy().ravel()
        xm = x0.copy().ravel()
        xp[j] += h
        xm[j] -= h
        H[:, j] = -(forces(xp.reshape(V, 2), box) - forces(xm.reshape(V, 2), box)) / (2 * h)
    H = 0.5 * (H + H.T)

    def sheared(g):
        p = x0.copy()
        p[:, 0] += g * p[:, 1]
        return p, np.array([box[0], box[1], box[2] + g * box[1]])

    xi = (forces(*sheared(h)) - forces(*sheared(-h))) / (2 * h)
    w, U = np.linalg.eigh(H)
    keep = w > 1e-7 * w.max()
    response = float(np.sum((U[:, keep].T @ xi) ** 2 / w[keep]))
    area = box[0] * box[1]
    cells = t.cells()
    HH = 1e-4
    e0 = np_energy(x0, cells, t.space, ka, kp, a0, P0)
    ep = np_energy(sheared(HH)[0], cells, Box(*sheared(HH)[1]), ka, kp, a0, P0)
    em = np_energy(sheared(-HH)[0], cells, Box(*sheared(-HH)[1]), ka, kp, a0, P0)
    g_aff = (ep + em - 2 * e0) / HH ** 2 / area
    return g_aff - response / area, g_aff


@pytest.mark.parametrize("heterogeneous", [False, True])
def test_relaxed_modulus_matches_hessian_linear_response(heterogeneous):
    t = disordered(3.65, n=36, seed=7)
    C = t.n_cells
    rng = np.random.default_rng(1)
    ka, kp = (1.0, 1.0) if not heterogeneous else (2.0, 0.6)
    a0 = np.ones(C) if not heterogeneous else rng.uniform(0.85, 1.15, C)
    p0 = np.full(C, 3.65) if not heterogeneous else rng.uniform(3.55, 3.75, C)
    a0 = a0 * C / a0.sum() if heterogeneous else a0   # keep the box area = sum of targets
    r = shear_modulus(t, p0, ka=ka, kp=kp, a0=a0, ftol=1e-11)
    g_hess, g_aff = _hessian_modulus(r.tissue, ka, kp, a0, p0 * np.sqrt(a0))
    unit = ka * a0.mean()
    assert g_hess / unit > 0.05  # a genuinely rigid, disordered tissue
    assert r.G == pytest.approx(g_hess / unit, rel=1e-3)
    assert r.G_energy == pytest.approx(r.G, rel=1e-3)
    assert r.n_t1_sheared == 0
    assert r.G_affine == pytest.approx(g_aff / unit, rel=1e-5)
    assert r.G < r.G_affine


def test_scalar_and_per_cell_targets_agree():
    t = disordered(3.7, n=36, seed=4)
    a = shear_modulus(t, 3.7, a0=1.0)
    b = shear_modulus(t, np.full(t.n_cells, 3.7), a0=np.ones(t.n_cells))
    assert a.G == b.G and a.energy == b.energy


def test_disordered_solid_is_rigid_and_fluid_is_not():
    # random Voronoi tissues minimised with T1s (the Bi et al. 2015 protocol): rigid deep in
    # the solid, floppy well above the transition
    g_solid = [shear_modulus(disordered(3.6, n=64, seed=s), 3.6).G for s in range(2)]
    g_fluid = [shear_modulus(disordered(4.1, n=64, seed=s), 4.1).G for s in range(2)]
    assert min(g_solid) > 0.3
    assert max(abs(g) for g in g_fluid) < 1e-5


# ------------------------------------------------------------------------------ T1 rate
def test_t1_rate_zero_in_solid_positive_in_fluid():
    solid_scene = sim.scenes.none(p0=3.5, n_cells=36, prep_motility_steps=0, prep_relax_steps=0)
    solid = t1_rate(sim.simulate(solid_scene), solid_scene, steps=500)
    assert solid.rate == 0.0 and solid.n_t1 == 0
    fluid_scene = sim.scenes.none(p0=4.4, n_cells=36, seed=2, prep_motility_steps=300, prep_relax_steps=300)
    fluid = t1_rate(sim.simulate(fluid_scene), fluid_scene, steps=1000, v0=0.3)
    assert fluid.rate > 0
    assert fluid.rate == pytest.approx((fluid.n_t1 + fluid.n_repairs) / (36 * 1000 * fluid_scene.dt))
    assert fluid.time == pytest.approx(10.0)
    # no motility: a relaxed tissue does not rearrange at all
    assert t1_rate(sim.simulate(solid_scene), solid_scene, v0=0.0, steps=200).n_t1 == 0


def test_t1_rate_is_reproducible_and_seeded():
    sc = sim.scenes.none(p0=4.3, n_cells=36, seed=2, prep_motility_steps=300, prep_relax_steps=300)
    t = sim.simulate(sc)
    a = t1_rate(t, sc, steps=500, v0=0.3)
    assert t1_rate(t, sc, steps=500, v0=0.3) == a
    assert t1_rate(t, sc, steps=500, v0=0.3, seed=99).n_t1 != a.n_t1 or a.n_t1 == 0


# ------------------------------------------------------------------------------ states, library
def _tiny(name, p0, e, **kw):
    opts = dict(n_cells=16, prep_motility_steps=0, prep_relax_steps=200)
    if name == "cyclic":
        opts.update(cycles=4)
    else:
        opts.update(steps=300, ramp_steps=100)
    opts.update(kw)
    return sim.scenes.get(name, p0=p0, e=e, **opts)


def test_felt_state_per_scene():
    e = 0.3
    st = _tiny("static", 3.6, e)
    t = sim.simulate(st)
    felt, a0, p0 = felt_state(t, st)
    assert felt is t and np.all(p0 == 3.6) and np.all(a0 == 1.0)
    un, _, _ = unstretched_state(t, st)
    assert un.space.area == pytest.approx(16.0)
    cy = _tiny("cyclic", 3.6, e)
    t = sim.simulate(cy)
    assert t.space.area == pytest.approx(16.0)   # a cyclic run ends unstretched
    felt, _, _ = felt_state(t, cy)
    assert felt.space.area == pytest.approx(16.0 * (1 + e))  # felt as sqrt(1 + e) in length
    sur = _tiny("static_surrogate", 3.6, e)
    t = sim.simulate(sur)
    assert felt_state(t, sur)[0] is t        # already at the felt stretch
    qu = _tiny("quench", 4.0, e)
    t = sim.simulate(qu)
    felt, _, p0 = felt_state(t, qu)
    assert felt is t and p0 == pytest.approx(np.full(16, 4.0 / 1.3))
    assert np.all(unstretched_state(t, qu)[2] == 4.0)


def test_library_columns():
    sc = _tiny("static", 3.6, 0.2)
    t = sim.simulate(sc)
    cols = library_columns(t, sc)
    assert set(cols) >= {"shear_modulus", "shear_modulus_rel", "t1_rate"}
    assert cols["rigidity_error"] == ""
    assert all(isinstance(cols[k], float) for k in ("shear_modulus", "shear_modulus_rel", "t1_rate"))
    from sim.rigidity import LIBRARY_FTOL

    g0 = shear_modulus(unstretched_state(t, sc)[0], 3.6, ftol=LIBRARY_FTOL).G
    assert cols["shear_modulus_unstretched"] == pytest.approx(g0)
    assert cols["shear_modulus"] == pytest.approx(shear_modulus(t, 3.6, ftol=LIBRARY_FTOL).G)
    assert cols["shear_modulus"] == pytest.approx(shear_modulus(t, 3.6).G, abs=1e-4)  # the tighter default
    assert cols["shear_modulus"] > g0 > FLUID_G        # stretch stiffens
    assert cols["shear_modulus_rel"] == pytest.approx(cols["shear_modulus"] / g0)
    assert cols["t1_rate"] == 0.0
    fl = _tiny("none", 4.3, 0.0, prep_motility_steps=300)
    cols = library_columns(sim.simulate(fl), fl)
    assert abs(cols["shear_modulus"]) < FLUID_G and math.isnan(cols["shear_modulus_rel"])


# ------------------------------------------------------------------------------ bad input
def test_bad_input():
    t = honeycomb(16, 3.5)
    with pytest.raises(ValueError, match="strain"):
        shear_modulus(t, 3.5, strain=0.2)
    with pytest.raises(ValueError, match="ka"):
        shear_modulus(t, 3.5, ka=0.0)
    with pytest.raises(ValueError, match="one value per cell"):
        shear_modulus(t, np.full(5, 3.5))
    with pytest.raises(ValueError, match="positive"):
        shear_modulus(t, 3.5, a0=-1.0)
    with pytest.raises(TypeError, match="Tissue"):
        shear_modulus("tissue.npz", 3.5)
    sc = sim.scenes.none(p0=3.5, n_cells=16)
    with pytest.raises(ValueError, match="steps"):
        t1_rate(t, sc, steps=0)
    with pytest.raises(ValueError, match="state"):
        t1_rate(t, sc, state="stretched")


def test_non_convergence_is_an_error():
    t = disordered(3.8, n=36, seed=1)
    with pytest.raises(sim.SimulationError, match="did not converge"):
        shear_modulus(t, 3.8, max_iter=10)


def test_targets_of_a_heterogeneous_scene_are_those_simulated():
    # the simulator's own final energy, recomputed with the targets felt_state derives
    sc = _tiny("quench", 4.0, 0.2, n_cells=36).replace(
        tissue=(sim.ShapeDispersion(spread=0.05), sim.AreaPolydispersity(cv=0.3)))
    t = sim.simulate(sc)
    felt, a0, p0 = felt_state(t, sc)
    assert np.std(a0) > 0.1 and np.std(p0) > 0.05
    assert sim.mechanics.energy(felt, p0, a0=a0) == pytest.approx(t.meta["energy"], rel=1e-12)
    r = shear_modulus(felt, p0, a0=a0)
    assert math.isfinite(r.G) and r.G >= -1e-6
    _, a0u, p0u = unstretched_state(t, sc)
    np.testing.assert_allclose(a0u, a0)
    np.testing.assert_allclose(p0u / p0, 1.2)   # the quench lowered every cell's target by 1 + e


def test_relax_reaches_a_force_free_state_that_shear_modulus_starts_from():
    t = disordered(3.7, n=36, seed=6)
    from sim.rigidity import relax

    r, e, f = relax(t, 3.7)
    assert f < 1e-9
    assert np.abs(sim.mechanics.forces(r, 3.7)).max() < 1e-9
    assert e == pytest.approx(sim.mechanics.energy(r, 3.7), rel=1e-12)
    assert e < sim.mechanics.energy(t, 3.7)
    assert shear_modulus(t, 3.7).energy * t.n_cells == pytest.approx(e, rel=1e-9)


def test_library_columns_reuse_g_only_when_nothing_is_undone():
    sc = _tiny("none", 3.6, 0.0)
    cols = library_columns(sim.simulate(sc), sc)
    assert cols["shear_modulus_unstretched"] == cols["shear_modulus"] and cols["shear_modulus_rel"] == 1.0
    cy = _tiny("cyclic", 3.5, 0.3)      # ends unstretched, but is felt stretched: two measurements
    cols = library_columns(sim.simulate(cy), cy)
    assert cols["shear_modulus"] > cols["shear_modulus_unstretched"] > FLUID_G


def test_a_flickering_fluid_is_finished_at_fixed_topology():
    # a fluid whose relaxation with T1s does not settle (edges wander through the threshold)
    # ends at fixed topology with every cell at its targets: floppy, G = 0
    from sim.engine import minimize as M
    from sim.engine.run import Arrays

    t = sim.simulate(sim.scenes.static(p0=4.9, e=0.0, seed=1))
    st = Arrays.from_tissue(t)
    out, C = np.zeros(4), t.n_cells
    M.fire(st.kernel_state(np.ones(C), np.full(C, 4.9)), 1.0, 1.0, 1e-9, 6000, 0.02, 0.2, 0.005,
           0.01, 0.02, 1e-14 * C, out)
    assert out[3] == 1 and st.counters[0] > C // 2   # with T1s: flickers, does not converge
    r = shear_modulus(t, 4.9, max_iter=6000)
    assert abs(r.G) < 1e-6 and r.energy < 1e-12 and r.n_t1 > C // 2
