"""Hard cases: odd polygons, broken cells, tiny cells, four-fold vertices, traced outlines."""

import numpy as np
import pytest
from test_cvt import circumcentre, poly_moments
from test_observables import HEX_P, flower, honeycomb, polygon_centroid

from cvtinfer.observables.cvt import delta_cvt
from cvtinfer.geometry.network import Network
from cvtinfer.observables.summary import cell_table, measure


def finite(obs):
    return all(np.isfinite(v) for v in obs.values())


def brute_force_simple(v):
    """Independent self-intersection check: every pair of non-adjacent edges, by parametric solve."""
    k = len(v)
    for i in range(k):
        for j in range(i + 2, k):
            if i == 0 and j == k - 1:
                continue
            p, r = v[i], v[(i + 1) % k] - v[i]
            q, s = v[j], v[(j + 1) % k] - v[j]
            den = r[0] * s[1] - r[1] * s[0]
            if abs(den) < 1e-15:
                continue
            t = ((q - p)[0] * s[1] - (q - p)[1] * s[0]) / den
            u = ((q - p)[0] * r[1] - (q - p)[1] * r[0]) / den
            if 0 <= t <= 1 and 0 <= u <= 1:
                return False
    return True


@pytest.mark.parametrize("n", [3, 4, 5, 12])
def test_centre_of_a_flower_has_exact_p_and_dcvt(n):
    net = flower(n)
    t = cell_table(net)
    assert t.n_sides[0] == n
    assert t.shape_index[0] == pytest.approx(np.sqrt(4 * n * np.tan(np.pi / n)), rel=1e-12)
    obs = measure(net)
    assert obs["n_cells"] == n + 1 and finite(obs)
    assert obs[f"pn_{n}"] == pytest.approx((1 + (n == 4) * n) / (n + 1))
    # independent Δ of the centre: each vertex against the circumcentre of its three cells' centroids
    polys = [net.cell_coordinates(c) for c in range(net.n_cells)]
    cen = np.array([polygon_centroid(v) for v in polys])
    centre = polys[0]
    tot = 0.0
    for r in centre:
        around = [k for k, q in enumerate(polys) if np.min(np.hypot(*(q - r).T)) < 1e-9]
        assert len(around) == 3
        tot += np.hypot(*(r - circumcentre(cen[around])))
    expect = tot / (n * np.sqrt(poly_moments(centre, centre[0])[0]))
    assert t.delta_cvt[0] == pytest.approx(expect, rel=1e-9)
    assert obs["delta_cvt"] == pytest.approx(expect, rel=1e-9)


def test_non_convex_cell_is_measured_exactly():
    k = 5
    ang = 2 * np.pi * np.arange(2 * k) / (2 * k)
    rad = np.where(np.arange(2 * k) % 2 == 0, 1.0, 0.55)
    star = np.stack([rad * np.cos(ang), rad * np.sin(ang)], 1)
    net = flower(2 * k, inner=star, dr=0.8)
    t = cell_table(net)
    assert not t.self_intersecting[0] and t.used[0]
    x, y = star[:, 0], star[:, 1]
    area = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    perim = np.sum(np.hypot(*(np.roll(star, -1, axis=0) - star).T))
    assert t.area[0] == pytest.approx(area, rel=1e-12)
    assert t.shape_index[0] == pytest.approx(perim / np.sqrt(area), rel=1e-12)
    assert finite(measure(net))


def test_self_intersecting_cells_are_flagged_and_excluded():
    net = honeycomb(6, 6)
    v = np.array(net.vertices)
    k = int(net.cell(14)[0])
    centre = np.asarray(net.cell_centroid())[14]
    v[k] = centre + 1.6 * (centre - v[k])  # push a vertex right through the cell and beyond
    broken = Network(v, net.cell_vertices, net.cell_offsets, box=net.box)
    t = cell_table(broken)
    flagged = set(np.flatnonzero(t.self_intersecting))
    expected = {c for c in range(broken.n_cells) if not brute_force_simple(broken.cell_coordinates(c))}
    assert flagged == expected and len(flagged) >= 1
    assert not t.used[list(flagged)].any() and t.area[list(flagged)].isna().all()
    obs = measure(broken)
    assert obs["n_self_intersecting"] == len(flagged)
    assert obs["n_cells"] == 36 - len(flagged) and finite(obs)
    # neighbours of a broken cell are not Δ_CVT-eligible
    assert obs["n_dcvt_cells"] < obs["n_cells"]


@pytest.mark.parametrize("f", [1e-6, 0.0])
def test_shrinking_cell_stays_finite(f):
    net = honeycomb(6, 6)
    v = np.array(net.vertices)
    c = 20
    centre = np.asarray(net.cell_centroid())[c]
    ring = net.cell(c)
    v[ring] = centre + f * net.minimum_image(v[ring] - centre)
    tiny = Network(v, net.cell_vertices, net.cell_offsets, box=net.box)
    t = cell_table(tiny)
    obs = measure(tiny)
    assert finite(obs)
    if f > 0:  # a tiny regular hexagon is still a regular hexagon
        assert t.area[c] == pytest.approx(f**2, rel=1e-6)
        assert t.shape_index[c] == pytest.approx(HEX_P, rel=1e-6)
        assert obs["n_cells"] == 36 and obs["n_degenerate"] == 0
        assert t.dcvt_eligible[c] and np.isfinite(t.delta_cvt[c])
    else:  # collapsed to a point: degenerate, left out; its neighbours keep a zero-length edge
        assert obs["n_degenerate"] == 1 and obs["n_self_intersecting"] == 0 and obs["n_cells"] == 35
        assert t.degenerate[c] and not t.used[c] and t.used.sum() == 35


def test_open_square_grid_fourfold_vertices():
    n = 8
    polys = [[[i, j], [i + 1, j], [i + 1, j + 1], [i, j + 1]] for i in range(n) for j in range(n)]
    obs = measure(Network.from_polygons(polys))
    assert obs["n_cells"] == (n - 2) ** 2 and obs["n_dcvt_cells"] == (n - 4) ** 2
    assert obs["frac_4fold"] == 1.0 and obs["pn_4"] == 1.0
    assert obs["delta_cvt"] <= 1e-12 and obs["mean_p"] == pytest.approx(4.0)


def test_traced_outlines_with_two_cell_vertices_give_the_same_observables():
    # the same square grid, each junction split by a shared midpoint (as a traced outline would be)
    n = 7

    def square(i, j, split):
        corners = [(i, j), (i + 1, j), (i + 1, j + 1), (i, j + 1)]
        if not split:
            return corners
        out = []
        for a, b in zip(corners, corners[1:] + corners[:1]):
            out += [a, ((a[0] + b[0]) / 2, (a[1] + b[1]) / 2)]
        return out

    rng = np.random.default_rng(0)
    obs = []
    for split in (False, True):
        net = Network.from_polygons([square(i, j, split) for i in range(n) for j in range(n)])
        v = np.array(net.vertices)
        jig = Network(v + 0.0 * rng.normal(size=v.shape), net.cell_vertices, net.cell_offsets)
        obs.append(measure(jig, extended=False))
    for k in obs[0]:
        if k not in ("frac_4fold",):
            assert obs[1][k] == pytest.approx(obs[0][k], rel=1e-9, abs=1e-12), k


def test_dcvt_cells_need_complete_neighbours():
    net = flower(6, rings=3)
    res = delta_cvt(net, used=~np.asarray(cell_table(net).border))
    # centre and ring 1 are eligible; ring 2 touches the outer (border) ring
    assert res.eligible.tolist() == [True] * 7 + [False] * 12
