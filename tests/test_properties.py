"""Property tests (Hypothesis) for geometry, topology and observable invariants.

Complementary to ``tests/test_observables_properties.py`` (translation, rotation, scale,
relabelling): here polygon moments and simplicity against independent algorithms, tiling
invariants of periodic networks (Σ A = box area, V - E + F = 0, ⟨n⟩ = 6), per-cell loop
re-starts and orientation flips, 2-fold vertices on edges, bounds every observable obeys,
lossless network files, and T1 transitions that keep the counts and the covered area.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import sim
from cvtinfer.geometry.voronoi import voronoi_tessellation
from cvtinfer.errors import NetworkError
from cvtinfer.geometry.network import Network
from cvtinfer.observables.summary import cell_table, measure
from cvtinfer.geometry.polygon import polygon_is_simple, polygon_moments

SETTINGS = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
FEW = settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])


# ---------------------------------------------------------------------------- independent references
def fan_moments(xy):
    """Area, centroid and polar moment about the centroid by a triangle fan from vertex 0.

    Each triangle (a, b, c): area from the cross product, centroid (a+b+c)/3, polar moment
    about its own centroid A (|ab|² + |bc|² + |ca|²) / 36, combined by the parallel-axis theorem.
    A different algorithm from Green's-theorem sums (signed triangles handle non-convex cells).
    """
    a = xy[0]
    A_tot, M, J0 = 0.0, np.zeros(2), 0.0
    parts = []
    for k in range(1, len(xy) - 1):
        b, c = xy[k], xy[k + 1]
        A = 0.5 * ((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))
        g = (a + b + c) / 3
        J = A / 36 * (np.sum((a - b) ** 2) + np.sum((b - c) ** 2) + np.sum((c - a) ** 2))
        parts.append((A, g, J))
        A_tot += A
        M += A * g
    cen = M / A_tot
    for A, g, J in parts:
        J0 += J + A * np.sum((g - cen) ** 2)
    return A_tot, cen, J0


def brute_simple(xy):
    """Simple polygon: no two non-adjacent edges share a point (exact-ish orientation tests)."""
    n = len(xy)

    def orient(p, q, r):
        return np.sign((q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0]))

    def on(p, q, r):
        return min(p[0], q[0]) <= r[0] <= max(p[0], q[0]) and min(p[1], q[1]) <= r[1] <= max(p[1], q[1])

    for i in range(n):
        for j in range(i + 1, n):
            if j == i + 1 or (i == 0 and j == n - 1):
                continue
            p1, p2, q1, q2 = xy[i], xy[(i + 1) % n], xy[j], xy[(j + 1) % n]
            o1, o2, o3, o4 = orient(p1, p2, q1), orient(p1, p2, q2), orient(q1, q2, p1), orient(q1, q2, p2)
            if o1 != o2 and o3 != o4:
                return False
            if (o1 == 0 and on(p1, p2, q1)) or (o2 == 0 and on(p1, p2, q2)) \
                    or (o3 == 0 and on(q1, q2, p1)) or (o4 == 0 and on(q1, q2, p2)):
                return False
    return True


# ---------------------------------------------------------------------------- strategies
@st.composite
def star_polygons(draw, max_n=14):
    """Star-shaped (hence simple), often non-convex polygons, counter-clockwise, any offset/scale."""
    n = draw(st.integers(3, max_n))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    ang = np.sort(rng.uniform(0, 2 * np.pi, n))
    gaps = np.diff(np.r_[ang, ang[0] + 2 * np.pi])
    assume(gaps.min() > 1e-3 and gaps.max() < np.pi - 1e-3)  # the centre inside: star-shaped, CCW
    r = rng.uniform(0.2, 1.0, n)
    scale = draw(st.sampled_from([1e-6, 1e-2, 1.0, 37.0, 1e5]))
    offset = draw(st.sampled_from([0.0, 1.0, 1e3, -2e4]))
    return offset + scale * np.c_[r * np.cos(ang), r * np.sin(ang)]


def periodic_tissue(seed, n, lloyd=1):
    rng = np.random.default_rng(seed)
    L = np.sqrt(n)
    pts = rng.uniform(0, L, (n, 2))
    net = voronoi_tessellation(pts, box=[L, L])
    for _ in range(lloyd):
        net = voronoi_tessellation(np.asarray(net.cell_centroid()), box=[L, L])
    return net


# ---------------------------------------------------------------------------- polygons
@SETTINGS
@given(poly=star_polygons())
def test_polygon_moments_match_a_triangle_fan(poly):
    area, cen, polar = polygon_moments(poly, np.array([0, len(poly)]))
    A, c, J = fan_moments(poly - poly[0])
    c = c + poly[0]
    scale = np.ptp(poly, axis=0).max()
    assert area[0] == pytest.approx(A, rel=1e-9)
    np.testing.assert_allclose(cen[0], c, rtol=0, atol=1e-9 * scale + 1e-12 * np.abs(poly).max())
    assert polar[0] == pytest.approx(J, rel=1e-7)
    # the polar moment of any shape is at least that of the disk of the same area
    assert polar[0] >= area[0] ** 2 / (2 * np.pi) * (1 - 1e-9)


@SETTINGS
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(4, 9), grid=st.booleans())
def test_polygon_simplicity_matches_brute_force(seed, n, grid):
    rng = np.random.default_rng(seed)
    # on a coarse integer grid, touching and collinear cases are common
    xy = rng.integers(0, 4, (n, 2)).astype(float) if grid else rng.uniform(0, 1, (n, 2))
    steps = np.roll(xy, -1, axis=0) - xy
    assume(np.all(np.abs(steps).sum(axis=1) > 0))  # zero-length edges are a documented special case
    turn = steps[:, 0] * np.roll(steps, 1, axis=0)[:, 1] - steps[:, 1] * np.roll(steps, 1, axis=0)[:, 0]
    back = (steps * np.roll(steps, 1, axis=0)).sum(axis=1) < 0
    assume(not np.any((turn == 0) & back))  # spikes (edge folding back) also documented separately
    got = bool(polygon_is_simple(xy, np.array([0, n]))[0])
    assert got == brute_simple(xy)


# ---------------------------------------------------------------------------- tilings
@SETTINGS
@given(seed=st.integers(0, 10**6), n=st.integers(9, 80))
def test_periodic_tiling_invariants(seed, n):
    try:
        net = periodic_tissue(seed, n)
    except NetworkError as exc:
        # few random generators on a small torus: some region spans more than half the box,
        # which minimum-image edges cannot represent (26 % of 9-cell, 0 % of 25-cell draws)
        assert "half the box" in str(exc) and n < 25
        return
    C, V, E = net.n_cells, net.n_vertices, net.n_edges
    assert V - E + C == 0  # torus
    assert np.all(net.cell_area() > 0)
    assert net.cell_area().sum() == pytest.approx(np.prod(net.box), rel=1e-10)
    assert np.all(net.edge_cells >= 0) and np.all(net.edge_cells[:, 0] != net.edge_cells[:, 1])
    assert np.all(net.vertex_n_cells == 3)  # generic Voronoi
    idx, off = net.cell_neighbours
    pairs = {(c, int(d)) for c in range(C) for d in idx[off[c]:off[c + 1]]}
    assert all((d, c) in pairs for c, d in pairs)
    cen = np.asarray(net.cell_centroid())
    assert np.all((cen >= 0) & (cen < net.box))
    # network geometry and the observables' polygon module are two implementations: they agree
    t = cell_table(net)
    np.testing.assert_allclose(t["area"], net.cell_area(), rtol=1e-10)
    np.testing.assert_allclose(t["perimeter"], net.cell_perimeter(), rtol=1e-10)
    d = net.minimum_image(t[["centroid_x", "centroid_y"]].to_numpy() - cen)
    assert np.abs(d).max() < 1e-9 * np.sqrt(np.prod(net.box))
    # Euler with 3-fold vertices: the mean number of sides of a torus tiling is exactly 6
    obs = measure(net, extended=False)
    assert obs["mean_n"] == pytest.approx(6.0, abs=1e-12)


@SETTINGS
@given(seed=st.integers(0, 10**6), n=st.integers(25, 80), periodic=st.booleans())
def test_observable_bounds(seed, n, periodic):
    net = periodic_tissue(seed, n)
    if not periodic:
        net = Network(net.vertices, net.cell_vertices, net.cell_offsets)  # same cells, open
    try:
        obs = measure(net, extended=False)
    except Exception as exc:  # an open patch this small may have no Δ_CVT-eligible cell
        assert type(exc).__name__ == "InputError", exc
        return
    assert all(np.isfinite(v) for v in obs.values())
    pn = [obs[f"pn_{k}"] for k in range(3, 13)]
    assert sum(pn) == pytest.approx(1.0, abs=1e-12) and min(pn) >= 0
    assert 0 <= obs["p6"] <= 1 and obs["p6"] == obs["pn_6"]
    assert obs["mean_p"] >= 2 * np.sqrt(np.pi) and obs["var_p"] >= 0 and obs["mu2"] >= 0
    assert obs["p_q10"] <= obs["p_q50"] <= obs["p_q90"]
    assert obs["eq"] >= 1 / (2 * np.pi) - 1e-12  # disk bound, and mean(A²) >= mean(A)²
    assert obs["delta_cvt"] >= 0 and obs["area_cv"] >= 0
    assert -1 - 1e-12 <= obs["p_nn_corr"] <= 1 + 1e-12
    assert obs["n_cells"] + obs["n_border"] <= obs["n_cells_total"]


@FEW
@given(seed=st.integers(0, 10**6), n=st.integers(25, 64), shift_seed=st.integers(0, 10**6))
def test_loop_start_and_orientation_do_not_matter(seed, n, shift_seed):
    """Start every cell's loop at another vertex and list some clockwise: nothing changes."""
    net = periodic_tissue(seed, n)
    rng = np.random.default_rng(shift_seed)
    cells = []
    for c in range(net.n_cells):
        loop = np.roll(net.cell(c), int(rng.integers(0, net.cell_sides[c])))
        cells.append(loop[::-1] if rng.random() < 0.5 else loop)  # clockwise: fixed on construction
    again = Network(net.vertices, np.concatenate(cells), net.cell_offsets, box=net.box)
    a, b = measure(net, extended=False), measure(again, extended=False)
    for k in a:
        assert b[k] == pytest.approx(a[k], rel=1e-9, abs=1e-12), k


@FEW
@given(seed=st.integers(0, 10**6), n=st.integers(25, 64), frac=st.floats(0.1, 1.0), t=st.floats(0.05, 0.95))
def test_two_fold_vertices_on_edges_change_nothing(seed, n, frac, t):
    """Traced outlines put extra vertices inside junctions: sides, p, areas and P(n) stay."""
    net = periodic_tissue(seed, n)
    rng = np.random.default_rng(seed + 1)
    pos = list(net.vertices)
    cells = [list(map(int, net.cell(c))) for c in range(net.n_cells)]
    for a, b in net.edge_vertices[rng.random(net.n_edges) < frac]:
        a, b = int(a), int(b)
        pos.append(np.mod(pos[a] + t * net.minimum_image(pos[b] - pos[a]), net.box))
        m = len(pos) - 1
        for c in net.edge_cells[(net.edge_vertices == [a, b]).all(axis=1)][0]:
            loop = cells[c]
            for k in range(len(loop)):
                if {loop[k], loop[(k + 1) % len(loop)]} == {a, b}:
                    loop.insert(k + 1, m)
                    break
    traced = Network(np.array(pos), np.concatenate(cells), np.r_[0, np.cumsum([len(c) for c in cells])],
                     box=net.box)
    a, b = measure(net, extended=False), measure(traced, extended=False)
    for k in ("n_cells", "mean_p", "var_p", "p6", "mean_n", "mu2", "area_cv", "eq", *(f"pn_{j}" for j in range(3, 13))):
        assert b[k] == pytest.approx(a[k], rel=1e-9, abs=1e-12), k


@FEW
@given(seed=st.integers(0, 10**6), n=st.integers(25, 49),
       meta=st.dictionaries(st.text(min_size=1, max_size=8),
                            st.one_of(st.integers(-10**12, 10**12), st.floats(allow_nan=False, allow_infinity=False),
                                      st.text(max_size=20), st.booleans(), st.none(),
                                      st.lists(st.integers(-5, 5), max_size=4)), max_size=5))
def test_network_file_round_trip_is_lossless(tmp_path_factory, seed, n, meta):
    net = periodic_tissue(seed, n, lloyd=0)
    net = Network(net.vertices, net.cell_vertices, net.cell_offsets, box=net.box,
                  border=np.random.default_rng(seed).random(net.n_cells) < 0.2, meta=meta)
    p = tmp_path_factory.mktemp("rt") / "net.npz"
    net.save(p)
    back = Network.load(p)
    for name in ("vertices", "cell_vertices", "cell_offsets", "box", "border"):
        np.testing.assert_array_equal(getattr(back, name), getattr(net, name))
    assert json.dumps(back.meta, sort_keys=True) == json.dumps(net.meta, sort_keys=True)
    assert sorted(x.name for x in p.parent.iterdir()) == ["net.npz"]  # no temporary left behind


@pytest.fixture(scope="module")
def relaxed():
    return sim.simulate(sim.scenes.none(p0=3.9, seed=5, n_cells=36, prep_motility_steps=300, prep_relax_steps=300))


@FEW
@given(k=st.integers(0, 10**6))
def test_t1_keeps_counts_area_and_validity(relaxed, k):
    t = relaxed
    cells = t.cells()
    c = k % len(cells)
    loop = cells[c]
    i, j = int(loop[k % len(loop)]), int(loop[(k + 1) % len(loop)])
    try:
        out = sim.mechanics.flip_edge(t, i, j)
    except ValueError as exc:  # refused: a neighbour would drop below three sides
        assert "refused" in str(exc)
        return
    a, b = Network.from_tissue(t), Network.from_tissue(out)
    assert (b.n_cells, b.n_vertices, b.n_edges) == (a.n_cells, a.n_vertices, a.n_edges)
    assert b.cell_area().sum() == pytest.approx(a.cell_area().sum(), rel=1e-12)
    assert np.all(b.cell_area() > 0) and np.all(b.vertex_n_cells == 3)
    assert b.cell_sides.sum() == a.cell_sides.sum()  # two cells lose a side, two gain one
    changed = np.flatnonzero(b.cell_sides != a.cell_sides)
    assert sorted(b.cell_sides[changed] - a.cell_sides[changed]) == [-1, -1, 1, 1]
