"""Voronoi of centroids, Δ_CVT convention and quantizer energies, each against an independent computation."""

import numpy as np
import pytest
from scipy.spatial import Voronoi
from test_observables import honeycomb, honeycomb_polygons, polygon_centroid, scipy_periodic_voronoi

from cvtinfer.errors import InputError
from cvtinfer.geometry.network import Network
from cvtinfer.geometry.voronoi import voronoi_of_centroids, voronoi_tessellation
from cvtinfer.observables.cvt import delta_cvt
from cvtinfer.observables.quantizer import eq_steepness, quantizer_energy, voronoi_quantizer_energy
from cvtinfer.observables.summary import cell_table, measure


def poly_moments(v, about):
    """Area and ∫|x - about|² of a convex polygon, by a fan of triangles from ``about``."""
    A = J = 0.0
    for k in range(len(v)):
        a, b = v[k] - about, v[(k + 1) % len(v)] - about
        ar = 0.5 * (a[0] * b[1] - a[1] * b[0])
        A += ar
        J += ar * (a @ a + a @ b + b @ b) / 6
    return A, J


def circumcentre(p):
    """Point equidistant from three points: solve 2 (p_k - p_0) · x = |p_k|² - |p_0|²."""
    M = 2 * (p[1:] - p[0])
    rhs = (p[1:] ** 2).sum(1) - (p[0] ** 2).sum()
    return np.linalg.solve(M, rhs)


# ----------------------------------------------------------------------------- Voronoi regions
def test_periodic_region_moments_match_scipy():
    rng = np.random.default_rng(0)
    L = 7.0
    pts = rng.uniform(0, L, (49, 2))
    area, cen, polar = voronoi_of_centroids(pts, box=[L, L]).region_moments()
    ref = [poly_moments(v, p) for v, p in zip(scipy_periodic_voronoi(pts, np.array([L, L])), pts)]
    np.testing.assert_allclose(area, [r[0] for r in ref], rtol=1e-10)
    np.testing.assert_allclose(polar, [r[1] for r in ref], rtol=1e-10)
    assert area.sum() == pytest.approx(L * L, rel=1e-12)  # the regions tile the torus
    polys = scipy_periodic_voronoi(pts, np.array([L, L]))
    np.testing.assert_allclose(cen, [polygon_centroid(v) for v in polys], atol=1e-9)


def test_open_region_moments_match_scipy_and_hull_regions_are_unbounded():
    rng = np.random.default_rng(1)
    pts = rng.uniform(0, 10, (80, 2))
    vor = voronoi_of_centroids(pts)
    area, _, polar = vor.region_moments()
    sv = Voronoi(pts)
    for i in range(len(pts)):
        reg = sv.regions[sv.point_region[i]]
        if -1 in reg:
            assert vor.unbounded[i] and np.isnan(area[i])
            continue
        v = sv.vertices[reg]
        v = v[np.argsort(np.arctan2(*(v - v.mean(0))[:, ::-1].T))]
        A, J = poly_moments(v, pts[i])
        assert area[i] == pytest.approx(A, rel=1e-9) and polar[i] == pytest.approx(J, rel=1e-9)


def test_voronoi_tessellation_reproduces_scipy_polygons():
    rng = np.random.default_rng(2)
    L = 6.0
    pts = rng.uniform(0, L, (36, 2))
    net = voronoi_tessellation(pts, box=[L, L])
    ref = scipy_periodic_voronoi(pts, np.array([L, L]))
    np.testing.assert_allclose(net.cell_area(), [poly_moments(v, v[0])[0] for v in ref], rtol=1e-10)
    assert net.n_vertices - net.n_edges + net.n_cells == 0  # a torus


def test_certified_tiling_on_thin_and_tiny_boxes():
    rng = np.random.default_rng(3)
    for box, n in (([40.0, 1.5], 60), ([2.0, 2.0], 4), ([1.0, 1.0], 1)):
        pts = rng.uniform(0, 1, (n, 2)) * box
        area, _, _ = voronoi_of_centroids(pts, box=box).region_moments()
        assert area.sum() == pytest.approx(np.prod(box), rel=1e-10)


def test_qhull_degeneracies_become_input_errors():
    with pytest.raises(InputError, match="at least three"):
        voronoi_of_centroids([[0, 0], [1, 1]])
    with pytest.raises(InputError, match="collinear or coincident"):
        voronoi_of_centroids([[0, 0], [1, 1], [2, 2], [3, 3]])
    vor = voronoi_of_centroids([[0, 0], [1, 0], [0, 1], [1, 1], [0.5, 0.5], [0.5, 0.5]])
    assert vor.missing.sum() == 1  # an exact duplicate is dropped by Qhull, and reported


# ----------------------------------------------------------------------------- Δ_CVT convention
def swapped_honeycomb(ell=0.15, offset=(0.04, 0.03)):
    """A 6 x 6 periodic honeycomb with one vertical edge turned by a T1 into a short horizontal one.

    Returns the network and the four cells (a, b, c, d): a|b shared the edge, c and d gain it.
    """
    polys, box = honeycomb_polygons(6, 6)
    a_s = np.sqrt(2 / (3 * np.sqrt(3)))
    nx = 6
    ia = 2 * nx + 2  # row 2, column 2
    ib = ia + 1  # right neighbour
    ic = 3 * nx + 2  # row 3 (odd, shifted right): upper-right neighbour of a
    id_ = 1 * nx + 2  # row 1 (odd): lower-right neighbour of a
    ca = polys[ia].mean(axis=0)
    m = ca + np.array([np.sqrt(3) * a_s / 2, 0.0])
    top, bot = m + [0, a_s / 2], m - [0, a_s / 2]
    pl, pr = m - [ell / 2, 0] + offset, m + [ell / 2, 0] + offset  # off-centre: no symmetry

    def replace(poly, old, new):
        k = int(np.argmin(np.hypot(*(poly - old).T)))
        assert np.hypot(*(poly[k] - old)) < 1e-9
        return np.concatenate([poly[:k], np.atleast_2d(new), poly[k + 1 :]])

    pa = replace(replace(polys[ia], top, pl), bot, np.empty((0, 2)))
    pb = replace(replace(polys[ib], top, pr), bot, np.empty((0, 2)))
    pc = replace(polys[ic], top, [pl, pr])  # c's bottom vertex becomes the new edge, ccw: left, right
    pd = replace(polys[id_], bot, [pr, pl])  # d's top vertex: ccw from the right
    polys = list(polys)
    polys[ia], polys[ib], polys[ic], polys[id_] = pa, pb, pc, pd
    return Network.from_polygons(polys, box=box), polys, (ia, ib, ic, id_), (pl, pr)


def test_hand_built_swap_follows_the_midpoint_convention():
    net, polys, (a, b, c, d), (pl, pr) = swapped_honeycomb()
    cen = np.array([polygon_centroid(v) for v in polys])
    # The centroids' Voronoi diagram still has the edge a|b (a and b are close, c and d far):
    # Voronoi vertices (a, b, c) and (a, b, d) replace the network vertices (a, c, d), (b, c, d).
    vab_c = circumcentre(cen[[a, b, c]])
    vab_d = circumcentre(cen[[a, b, d]])
    swap = np.hypot(*((pl + pr) / 2 - (vab_c + vab_d) / 2))
    res = delta_cvt(net)
    assert res.n_swapped == 6  # two vertices x three cells
    assert res.n_fallback == 0

    def expected(cell):
        v = polys[cell]
        tot = 0.0
        for r in v:
            if min(np.hypot(*(r - pl)), np.hypot(*(r - pr))) < 1e-9:
                tot += swap
                continue
            around = [k for k, q in enumerate(polys) if np.min(np.hypot(*(q - r).T)) < 1e-9]
            assert len(around) == 3
            tot += np.hypot(*(r - circumcentre(cen[around])))
        area = poly_moments(v, v[0])[0]
        return tot / (len(v) * np.sqrt(area))

    for cell in (a, b, c, d):
        assert res.per_cell[cell] == pytest.approx(expected(cell), rel=1e-9)
    assert swap > 0.01 and np.all(np.isfinite(res.per_cell))
    # far from the defect the honeycomb is untouched
    assert res.per_cell[0] < 1e-12


def test_fallback_and_fourfold_rules_stay_finite():
    # square lattice, one 4-fold vertex pushed off-centre: Voronoi has two vertices there
    n = 6
    polys = [np.array([[i, j], [i + 1, j], [i + 1, j + 1], [i, j + 1]], float) for i in range(n) for j in range(n)]
    net = Network.from_polygons(polys, box=[n, n])
    v = np.array(net.vertices)
    k = int(np.argmin(np.hypot(*(v - [3, 3]).T)))
    v[k] += [0.12, 0.05]
    moved = Network(v, net.cell_vertices, net.cell_offsets, box=net.box)
    res = delta_cvt(moved)
    assert np.isfinite(res.value) and res.value > 0
    assert res.n_matched + res.n_swapped + res.n_fallback == 4 * n * n
    t = cell_table(moved)
    assert t.delta_cvt.notna().all() and (t.delta_cvt[t.delta_cvt > 1e-12].size >= 4)


def test_duplicate_centroids_drop_out_of_dcvt_but_not_the_rest():
    net = honeycomb(6, 6)
    cen = np.array(net.cell_centroid())
    cen[7] = cen[8]  # pretend two cells share a centroid (Qhull drops one)
    res = delta_cvt(net, centroids=cen)
    assert np.isfinite(res.value)
    assert res.eligible.sum() < 36 and not res.eligible[7] and not res.eligible[8]


# ----------------------------------------------------------------------------- quantizer energy
def test_quantizer_energy_is_dimensionless_and_analytic():
    net = honeycomb(4, 4)
    assert quantizer_energy(net) == pytest.approx(5 / (18 * np.sqrt(3)), rel=1e-12)
    assert quantizer_energy(net, normalize=False) == pytest.approx(16 * 5 / (18 * np.sqrt(3)), rel=1e-12)
    scaled = Network(np.asarray(net.vertices) * 3.7, net.cell_vertices, net.cell_offsets, box=net.box * 3.7)
    assert quantizer_energy(scaled) == pytest.approx(quantizer_energy(net), rel=1e-12)


def test_hessian_trace_matches_finite_differences():
    rng = np.random.default_rng(4)
    L = 5.0
    pts = rng.uniform(0, L, (25, 2))
    vor = voronoi_of_centroids(pts, box=[L, L])
    tr = vor.hessian_trace()
    h = 1e-4
    energy = lambda q: voronoi_quantizer_energy(q, box=[L, L], normalize=False)  # noqa: E731
    e0 = energy(pts)
    for i in (0, 7, 19):
        fd = 0.0
        for ax in (0, 1):
            d = np.zeros_like(pts)
            d[i, ax] = h
            fd += (energy(pts + d) - 2 * e0 + energy(pts - d)) / h**2
        assert tr[i] == pytest.approx(fd, rel=1e-4)


def test_steepness_analytic_limits_and_monte_carlo():
    # square lattice: tr H = 4 - 2 * 4 * (1/3) = 4/3 per site, E0 = N/6, so curvature = 4
    g = np.stack(np.meshgrid(np.arange(6) + 0.5, np.arange(6) + 0.5), -1).reshape(-1, 2)
    steep, curv, eq0 = eq_steepness(g, box=[6, 6], sigma=0.01, pairs=30)
    assert curv == pytest.approx(4.0, rel=1e-12) and eq0 == pytest.approx(1 / 6, rel=1e-12)
    assert steep / 0.01**2 == pytest.approx(curv, rel=0.05)
    # honeycomb: apothem h, side s; each edge gives ∫|x|²/d = (s h² + s³/12) / (2h)
    net = honeycomb(8, 8)
    s = np.sqrt(2 / (3 * np.sqrt(3)))
    hh = s * np.sqrt(3) / 2
    tr = 4 - 2 * 6 * (s * hh**2 + s**3 / 12) / (2 * hh)
    obs = measure(net)
    assert obs["eq_curvature"] == pytest.approx(tr / (2 * 5 / (18 * np.sqrt(3))), rel=1e-10)
    assert obs["eq_steepness"] == pytest.approx(0.05**2 * obs["eq_curvature"], rel=0.05)
    # deterministic for a given seed, different for another
    again = eq_steepness(np.asarray(net.cell_centroid()), box=net.box, seed=0)
    assert again[0] == pytest.approx(obs["eq_steepness"], rel=1e-12)
    assert eq_steepness(np.asarray(net.cell_centroid()), box=net.box, seed=1)[0] != obs["eq_steepness"]


def test_fourfold_rule_against_an_independent_implementation():
    # open 7 x 7 square grid, two interior 4-fold vertices moved: every vertex is 4-fold or on the edge
    from scipy.spatial import Delaunay

    n = 7
    polys = [np.array([[i, j], [i + 1, j], [i + 1, j + 1], [i, j + 1]], float) for i in range(n) for j in range(n)]
    for target, shift in (((3, 3), (0.13, 0.06)), ((4, 3), (-0.05, 0.1))):
        for p in polys:
            p[np.all(p == target, axis=1)] += shift
    net = Network.from_polygons(polys)
    res = delta_cvt(net)
    cen = np.array([polygon_centroid(p) for p in polys])
    tri = Delaunay(cen)
    tris = {tuple(sorted(t)) for t in tri.simplices}
    cc = {tuple(sorted(t)): circumcentre(cen[list(t)]) for t in tri.simplices}
    assert res.eligible.sum() == (n - 4) ** 2
    for c in np.flatnonzero(res.eligible):
        tot = 0.0
        for r in polys[c]:
            S = [k for k, q in enumerate(polys) if np.min(np.hypot(*(q - r).T)) < 1e-9]
            assert len(S) == 4
            inside = [t for t in tris if c in t and set(t) <= set(S)]
            if inside:
                tot += np.hypot(*(r - np.mean([cc[t] for t in inside], axis=0)))
            else:  # nearest vertex of the cell's own Voronoi region
                tot += min(np.hypot(*(r - cc[t])) for t in tris if c in t)
        expect = tot / (len(polys[c]) * np.sqrt(poly_moments(polys[c], polys[c][0])[0]))
        assert res.per_cell[c] == pytest.approx(expect, rel=1e-9, abs=1e-14), c
    assert res.value > 0.01


def reference_delta_cvt(net):
    """Plain-Python reimplementation of the three rules for an open network (all vertices ≤ 4-fold)."""
    from scipy.spatial import Delaunay

    C = net.n_cells
    loops = [list(net.cell(c)) for c in range(C)]
    polys = [np.asarray(net.vertices)[lp] for lp in loops]
    cen = np.array([polygon_centroid(p) for p in polys])
    tri = Delaunay(cen)
    tris = {tuple(sorted(int(x) for x in t)) for t in tri.simplices}
    cc = {t: circumcentre(cen[list(t)]) for t in tris}
    cells_at = {}
    for c, lp in enumerate(loops):
        for v in lp:
            cells_at.setdefault(v, set()).add(c)
    edge_cells = {}
    for c, lp in enumerate(loops):
        for u, w in zip(lp, lp[1:] + lp[:1]):
            edge_cells.setdefault(frozenset((u, w)), set()).add(c)
    complete = [all(len(edge_cells[frozenset((u, w))]) == 2 for u, w in zip(lp, lp[1:] + lp[:1])) for lp in loops]
    nbrs = [set().union(*(edge_cells[frozenset((u, w))] for u, w in zip(lp, lp[1:] + lp[:1]))) - {c}
            for c, lp in enumerate(loops)]
    eligible = [complete[c] and all(complete[b] for b in nbrs[c]) for c in range(C)]
    r = np.asarray(net.vertices)

    def matched(v):
        S = cells_at[v]
        return len(S) == 3 and tuple(sorted(S)) in tris

    def swap_value(v):
        vals = []
        for e, cs in edge_cells.items():
            if v not in e or len(cs) != 2:
                continue
            (w,) = e - {v}
            if len(cells_at[v]) != 3 or len(cells_at[w]) != 3 or matched(v) or matched(w):
                continue
            a, b = sorted(cs)
            (c,) = cells_at[v] - cs
            (d,) = cells_at[w] - cs
            t1, t2 = tuple(sorted((a, c, d))), tuple(sorted((b, c, d)))
            if c != d and t1 in tris and t2 in tris:
                vals.append(np.hypot(*((r[v] + r[w]) / 2 - (cc[t1] + cc[t2]) / 2)))
        return np.mean(vals) if vals else None

    out = np.full(C, np.nan)
    for c in range(C):
        if not eligible[c]:
            continue
        tot, n = 0.0, 0
        for v in loops[c]:
            S = cells_at[v]
            if len(S) < 3:
                continue
            n += 1
            inside = [t for t in tris if c in t and set(t) <= S]
            if inside:
                tot += np.hypot(*(r[v] - np.mean([cc[t] for t in inside], axis=0)))
                continue
            sv = swap_value(v) if len(S) == 3 else None
            if sv is not None:
                tot += sv
                continue
            tot += min(np.hypot(*(r[v] - cc[t])) for t in tris if c in t)
        out[c] = tot / (n * np.sqrt(poly_moments(polys[c], polys[c][0])[0]))
    return out


@pytest.mark.parametrize("seed", [11, 23, 37])
def test_all_three_rules_against_the_reference_on_a_poisson_voronoi_window(seed):
    rng = np.random.default_rng(seed)
    net = voronoi_tessellation(rng.uniform(0, 12, (144, 2)))  # far from a CVT: swaps and fallbacks occur
    res = delta_cvt(net, used=~np.asarray(cell_table(net).border))
    assert res.n_swapped > 0 and res.n_fallback > 0
    ref = reference_delta_cvt(net)
    np.testing.assert_array_equal(res.eligible, np.isfinite(ref))
    np.testing.assert_allclose(res.per_cell[res.eligible], ref[res.eligible], rtol=1e-9)


def test_moving_the_tiling_with_its_generators_equals_a_fresh_diagram():
    from cvtinfer.geometry.voronoi import perturbed_polar
    from cvtinfer.observables.quantizer import auto_pairs

    rng = np.random.default_rng(8)
    L = 8.0
    pts = rng.uniform(0, L, (64, 2))
    vor = voronoi_of_centroids(pts, box=[L, L])
    for s in (0.01, 0.3):
        d = rng.normal(scale=s, size=pts.shape)
        fresh = voronoi_of_centroids(pts + d, box=[L, L]).region_moments()[2]
        np.testing.assert_allclose(perturbed_polar(vor, d), fresh, rtol=1e-10)
    assert [auto_pairs(n) for n in (10, 64, 256, 300, 10_000)] == [16, 16, 4, 4, 1]
