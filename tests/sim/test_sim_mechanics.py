"""Energy, forces and T1 transitions against independent references."""

import numpy as np
import pytest

import sim
from sim import _start

from simhelpers import check_invariants, quick, ref_energy


def _tissue(pos, cells, box):
    offs = np.r_[0, np.cumsum([len(c) for c in cells])].astype(np.int64)
    return sim.Tissue(np.asarray(pos, float), np.concatenate(cells).astype(np.int64), offs,
                      np.asarray(box, float), {})


def honeycomb_tissue(n=36):
    return _tissue(*_start.honeycomb(n))


def test_honeycomb_analytic():
    t = honeycomb_tissue(64)
    assert len(t.vertices) == 128 and t.n_cells == 64
    np.testing.assert_allclose(t.cell_areas(), 1.0, rtol=1e-12)
    np.testing.assert_allclose(t.shape_indices(), np.sqrt(8 * np.sqrt(3)), rtol=1e-12)
    np.testing.assert_allclose(np.prod(t.box), 64.0)
    assert abs(t.box[0] / t.box[1] - 2 / np.sqrt(3)) < 1e-12  # 8 x 8 hexagons
    check_invariants(t)


@pytest.mark.parametrize("n", [6, 30, 100])
def test_honeycomb_any_even_n(n):
    t = honeycomb_tissue(n)
    check_invariants(t)
    np.testing.assert_allclose(t.cell_areas(), 1.0, rtol=1e-12)


def test_honeycomb_odd_n_refused():
    with pytest.raises(sim.SceneError, match="voronoi"):
        _start.honeycomb(35)


def test_voronoi_start():
    t = _tissue(*_start.voronoi(50, np.random.default_rng(3)))
    check_invariants(t)
    assert np.prod(t.box) == pytest.approx(50.0)
    a = _tissue(*_start.voronoi(50, np.random.default_rng(3)))
    np.testing.assert_array_equal(a.vertices, t.vertices)


def _perturbed(seed=0, n=36, sigma=0.08):
    t = honeycomb_tissue(n)
    rng = np.random.default_rng(seed)
    v = np.mod(t.vertices + sigma * rng.standard_normal(t.vertices.shape), t.box)
    return sim.Tissue(v, t.cell_vertices, t.cell_offsets, t.box, {})


@pytest.mark.parametrize("p0", [3.5, 3.9, 4.4])
def test_energy_matches_numpy_reference(p0):
    t = _perturbed(1)
    e = sim.mechanics.energy(t, p0, ka=1.3, kp=0.7, a0=1.1)
    assert e == pytest.approx(ref_energy(t.vertices, t.cells(), t.box, p0, 1.3, 0.7, 1.1),
                              rel=1e-12)


def _fd_forces(t, p0, h=1e-6):
    F = np.zeros_like(t.vertices)
    for v in range(len(t.vertices)):
        for d in range(2):
            out = []
            for s in (h, -h):
                x = t.vertices.copy()
                x[v, d] += s
                out.append(ref_energy(x, t.cells(), t.box, p0))
            F[v, d] = -(out[0] - out[1]) / (2 * h)
    return F


@pytest.mark.parametrize("p0", [3.6, 4.2])
def test_forces_finite_differences_general_position(p0):
    t = _perturbed(2)
    F = sim.mechanics.forces(t, p0)
    np.testing.assert_allclose(F, _fd_forces(t, p0), atol=1e-6)


def test_forces_finite_differences_after_t1s():
    t = quick("none", p0=4.1, seed=3, n_cells=36, prep_motility_steps=1500, v0=1.0)
    t = sim.simulate(t)
    assert t.meta["n_t1"] > 0
    assert set(t.n_sides()) != {6}
    F = sim.mechanics.forces(t, 4.1)
    np.testing.assert_allclose(F, _fd_forces(t, 4.1), atol=1e-6)


def test_forces_translation_invariant_and_sum_zero():
    t = _perturbed(4)
    F = sim.mechanics.forces(t, 3.8)
    np.testing.assert_allclose(F.sum(axis=0), 0.0, atol=1e-10)
    shifted = sim.Tissue(np.mod(t.vertices + [0.37, -1.21], t.box), t.cell_vertices,
                         t.cell_offsets, t.box, {})
    np.testing.assert_allclose(sim.mechanics.forces(shifted, 3.8), F, atol=1e-10)


def test_single_t1_topology():
    t = honeycomb_tissue(36)
    sides_before = t.n_sides().copy()
    i, j = int(t.cells()[0][0]), int(t.cells()[0][1])
    cells_i = {c for c, idx in enumerate(t.cells()) if i in idx}
    cells_j = {c for c, idx in enumerate(t.cells()) if j in idx}
    A_B = cells_i & cells_j
    out = sim.mechanics.flip_edge(t, i, j)
    check_invariants(out)
    d = out.n_sides() - sides_before
    assert sorted(d[d != 0]) == [-1, -1, 1, 1]
    for c in A_B:
        assert d[c] == -1
    # the new edge has the requested length and is perpendicular-ish to the old one
    e_new = out.vertices[j] - out.vertices[i]
    e_new -= out.box * np.floor(e_new / out.box + 0.5)
    assert np.hypot(*e_new) == pytest.approx(0.02)
    np.testing.assert_allclose(out.cell_areas().sum(), np.prod(t.box))


def test_t1_refused_for_triangle():
    t = honeycomb_tissue(36)
    # shrink a hexagon to a triangle by three T1s on alternate edges of its neighbours... simply:
    # flip edges of cell 0 until it is a triangle, then a further flip of its edge is refused
    for _ in range(3):
        idx = t.cells()[0]
        t = sim.mechanics.flip_edge(t, int(idx[0]), int(idx[1]))
    assert t.n_sides()[0] == 3
    idx = t.cells()[0]
    with pytest.raises(ValueError, match="refused"):
        sim.mechanics.flip_edge(t, int(idx[0]), int(idx[1]))
    check_invariants(t)


def test_not_an_edge():
    t = honeycomb_tissue(36)
    with pytest.raises(ValueError, match="not joined"):
        sim.mechanics.flip_edge(t, 0, 0)


def test_burst_of_t1s_on_near_zero_edges():
    """Collapse many disjoint edges to ~1e-9 at once: one pass flips them all, cleanly."""
    t = honeycomb_tissue(64)
    v = t.vertices.copy()
    used = set()
    chosen = []
    for idx in t.cells():
        for a, b in zip(idx, np.roll(idx, -1)):
            a, b = int(a), int(b)
            if a < b and a not in used and b not in used:
                chosen.append((a, b))
                used.update((a, b))
    chosen = chosen[::3]
    for a, b in chosen:
        d = v[b] - v[a]
        d -= t.box * np.floor(d / t.box + 0.5)
        mid = v[a] + d / 2
        v[a] = np.mod(mid - 1e-9 * d, t.box)
        v[b] = np.mod(mid + 1e-9 * d, t.box)
    squashed = sim.Tissue(v, t.cell_vertices, t.cell_offsets, t.box, {})
    out, flipped, refused = sim.mechanics.flip_short_edges(squashed, 0.01)
    assert flipped == len(chosen) and refused == 0
    check_invariants(out)


def test_repair_inverted_edge():
    """An edge pushed through itself (a T1 that was skipped) is found and repaired."""
    t = honeycomb_tissue(36)
    idx = t.cells()[5]
    a, b = int(idx[0]), int(idx[1])
    v = t.vertices.copy()
    d = v[b] - v[a]
    d -= t.box * np.floor(d / t.box + 0.5)
    mid = v[a] + d / 2
    v[a] = np.mod(mid + 0.05 * d, t.box)   # a and b swap sides: the edge is inverted
    v[b] = np.mod(mid - 0.05 * d, t.box)
    bad = sim.Tissue(v, t.cell_vertices, t.cell_offsets, t.box, {})
    assert len(sim.mechanics.self_intersecting(bad)) >= 2
    fixed, n = sim.mechanics.repair(bad)
    assert n >= 1
    check_invariants(fixed)


def test_thousands_of_t1s_keep_invariants():
    s = quick("none", p0=4.4, seed=5, n_cells=64, prep_motility_steps=6000,
              prep_relax_steps=500, v0=1.0)
    t = sim.simulate(s)
    assert t.meta["n_t1"] > 1000
    check_invariants(t)


from hypothesis import given, settings, strategies as st  # noqa: E402


@settings(max_examples=25, deadline=None)
@given(st.lists(st.integers(min_value=0, max_value=10 ** 6), min_size=1, max_size=60))
def test_random_t1_sequences_keep_topology(picks):
    """Any sequence of (allowed) T1s keeps a consistent torus tiling."""
    t = honeycomb_tissue(36)
    for k in picks:
        idx = t.cells()[k % t.n_cells]
        m = (k // t.n_cells) % len(idx)
        try:
            t = sim.mechanics.flip_edge(t, int(idx[m]), int(idx[(m + 1) % len(idx)]))
        except ValueError:
            pass  # refused: a cell would drop below three sides
    counts = np.bincount(t.cell_vertices, minlength=len(t.vertices))
    assert np.all(counts == 3) and t.n_sides().min() >= 3
    directed = {(int(a), int(b)) for idx in t.cells() for a, b in zip(idx, np.roll(idx, -1))}
    assert all((b, a) in directed for a, b in directed)
    assert len(t.vertices) - len(directed) // 2 + t.n_cells == 0
    np.testing.assert_allclose(t.cell_areas().sum(), np.prod(t.box), rtol=1e-9)


def test_odd_cell_count_with_voronoi_start():
    t = sim.simulate(quick("none", p0=3.9, n_cells=35, start="voronoi"))
    check_invariants(t)
    assert t.n_cells == 35


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_crossing_kernel_matches_numpy_reference(seed):
    """The kernel's self-intersection test agrees with the NumPy one on tangled tissues."""
    from sim.engine import kernels as _kernels
    from sim.engine.run import Arrays

    t = _perturbed(seed, n=64, sigma=0.25)
    st = Arrays.from_tissue(t)
    X = np.empty(40)
    Y = np.empty(40)
    kernel = [c for c in range(t.n_cells)
              if _kernels.find_crossing(c, st.pos, st.cv, st.cn, st.box, X, Y)[0] >= 0]
    ref = sim.mechanics.self_intersecting(t)
    assert len(ref) > 0
    assert kernel == list(ref)
    fixed, n = sim.mechanics.repair(t)
    assert n > 0
    assert len(sim.mechanics.self_intersecting(fixed)) == 0
    assert np.all(fixed.cell_areas() > 0)


def test_polarity_rotation_matches_exact():
    from sim.engine.kernels import rotate_unit as _rotate

    rng = np.random.default_rng(0)
    x, y, total = 1.0, 0.0, 0.0
    for a in rng.normal(0.0, np.sqrt(2 * 1.0 * 0.01), 20000):
        x, y = _rotate(x, y, a)
        total += a
    assert abs(np.hypot(x, y) - 1.0) < 1e-12
    assert abs(np.angle(np.exp(1j * (np.arctan2(y, x) - total)))) < 1e-8
    for a in (0.29, 0.31, -1.2, 2.5):
        np.testing.assert_allclose(_rotate(1.0, 0.0, a), (np.cos(a), np.sin(a)), atol=1e-10)
