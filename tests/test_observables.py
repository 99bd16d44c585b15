"""Tissue observables against analytic tilings and an independent plain-numpy computation.

The builders here (honeycomb, flower, scipy Voronoi tilings) are shared by the other
``test_observables_*`` / ``test_cvt*`` modules.
"""

import json

import numpy as np
import pytest
from scipy.spatial import Voronoi

from cvtinfer.errors import InputError
from cvtinfer.geometry.network import Network
from cvtinfer.observables.summary import OBSERVABLES, cell_table, edge_table, measure, vertex_table

HEX_P = np.sqrt(8 * np.sqrt(3))  # 3.72242
HEX_EQ = 5 / (18 * np.sqrt(3))  # J / A² of a regular hexagon


# ----------------------------------------------------------------------------- builders
def honeycomb_polygons(nx, ny, shift=(0.0, 0.0)):
    """Unit-area pointy-top hexagons, ``ny`` even, and the periodic box they tile."""
    a = np.sqrt(2 / (3 * np.sqrt(3)))
    ang = np.pi / 6 + np.pi / 3 * np.arange(6)
    polys = []
    for j in range(ny):
        for i in range(nx):
            cx = np.sqrt(3) * a * (i + 0.5 * (j % 2)) + shift[0]
            cy = 1.5 * a * j + shift[1]
            polys.append(np.stack([cx + a * np.cos(ang), cy + a * np.sin(ang)], 1))
    return polys, np.array([nx * np.sqrt(3) * a, ny * 1.5 * a])


def honeycomb(nx=8, ny=8, shift=(0.0, 0.0)):
    polys, box = honeycomb_polygons(nx, ny, shift)
    return Network.from_polygons(polys, box=box)


def scipy_periodic_voronoi(points, box):
    """Voronoi regions of points in a periodic box with scipy (3 x 3 tiling): list of polygons."""
    n = len(points)
    shifts = np.array([(i, j) for i in (0, -1, 1) for j in (0, -1, 1)])
    tiled = np.concatenate([points + s * box for s in shifts])
    vor = Voronoi(tiled)
    polys = []
    for k in range(n):
        reg = vor.regions[vor.point_region[k]]
        assert -1 not in reg
        v = vor.vertices[reg]
        c = v.mean(axis=0)
        polys.append(v[np.argsort(np.arctan2(v[:, 1] - c[1], v[:, 0] - c[0]))])
    return polys


def polygon_centroid(v):
    x, y = v[:, 0], v[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cr = x * yn - xn * y
    a = cr.sum() / 2
    return np.array([((x + xn) * cr).sum(), ((y + yn) * cr).sum()]) / (6 * a)


def lloyd(n, iterations, seed=0):
    """Periodic Lloyd iterations with scipy's Voronoi; returns (polygons, box)."""
    rng = np.random.default_rng(seed)
    L = np.sqrt(n)
    box = np.array([L, L])
    pts = rng.uniform(0, L, (n, 2))
    for _ in range(iterations):
        polys = scipy_periodic_voronoi(pts, box)
        pts = np.mod([polygon_centroid(p) for p in polys], L)
    return scipy_periodic_voronoi(pts, box), box


def plain_stats(polys):
    """Independent reference on unwrapped polygons: p, n per cell (plain numpy)."""
    p, n = [], []
    for v in polys:
        x, y = v[:, 0], v[:, 1]
        area = 0.5 * abs(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))
        perim = np.sum(np.hypot(np.diff(x, append=x[0]), np.diff(y, append=y[0])))
        p.append(perim / np.sqrt(area))
        n.append(len(v))
    return np.array(p), np.array(n)


def flower(n, rings=2, r0=1.0, dr=1.0, inner=None):
    """An open network: a central polygon (regular n-gon or ``inner``), ``rings`` rings of quads.

    The outermost ring has edges facing the outside (border cells).
    """
    t = 2 * np.pi * np.arange(n) / n + 0.1
    centre = np.stack([r0 * np.cos(t), r0 * np.sin(t)], 1) if inner is None else np.asarray(inner, float)
    dirs = centre / np.linalg.norm(centre, axis=1, keepdims=True)
    polys = [centre]
    prev = centre
    for k in range(1, rings + 1):
        ring = centre + dirs * dr * k * (1 + 0.1 * k)
        for i in range(n):
            j = (i + 1) % n
            polys.append(np.array([prev[i], ring[i], ring[j], prev[j]])[::-1])
        prev = ring
    return Network.from_polygons(polys)


# ----------------------------------------------------------------------------- analytic tilings
def test_honeycomb_hits_the_analytic_numbers():
    obs = measure(honeycomb(16, 16, shift=(0.3, 0.1)))  # cells straddle the box edges
    assert obs["n_cells"] == 256
    assert obs["delta_cvt"] <= 1e-12
    assert obs["dcvt_q75"] <= 1e-12
    assert obs["p6"] == 1.0 and obs["pn_6"] == 1.0 and obs["mu2"] == 0.0
    assert obs["mean_p"] == pytest.approx(HEX_P, abs=1e-12)
    assert round(obs["mean_p"], 5) == 3.72242
    assert obs["var_p"] == pytest.approx(0.0, abs=1e-20)
    assert obs["eq"] == pytest.approx(HEX_EQ, rel=1e-12)
    assert obs["eq_voronoi"] == pytest.approx(HEX_EQ, rel=1e-12)  # a honeycomb is its own Voronoi
    assert obs["area_cv"] < 1e-12 and obs["frac_4fold"] == 0.0
    assert obs["dcvt_frac_swapped"] == 0.0 and obs["dcvt_frac_fallback"] == 0.0


def test_smallest_periodic_honeycomb():
    obs = measure(honeycomb(2, 2))
    assert obs["n_cells"] == 4 and obs["n_dcvt_cells"] == 4
    assert obs["delta_cvt"] <= 1e-12 and obs["p6"] == 1.0
    assert obs["mean_p"] == pytest.approx(HEX_P, abs=1e-12)


def test_periodic_square_lattice_has_fourfold_vertices_and_zero_dcvt():
    n = 6
    polys = [np.array([[i, j], [i + 1, j], [i + 1, j + 1], [i, j + 1]], float) for i in range(n) for j in range(n)]
    obs = measure(Network.from_polygons(polys, box=[n, n]))
    assert obs["frac_4fold"] == 1.0 and obs["pn_4"] == 1.0
    assert obs["mean_p"] == pytest.approx(4.0, abs=1e-12)
    assert obs["eq"] == pytest.approx(1 / 6, rel=1e-12)
    assert obs["delta_cvt"] <= 1e-12


def test_lloyd_converged_cvt_has_vanishing_dcvt():
    values = []
    for it in (0, 10, 80):
        polys, box = lloyd(64, it, seed=3)
        values.append(measure(Network.from_polygons(polys, box=box), extended=False)["delta_cvt"])
    assert values[0] > 0.01  # a Poisson-Voronoi tiling is far from a CVT
    assert values[0] > values[1] > values[2]
    assert values[2] < 2e-3


@pytest.mark.parametrize("iterations", [0, 20])
def test_statistics_match_plain_numpy_on_unwrapped_polygons(iterations):
    polys, box = lloyd(100, iterations, seed=5)
    obs = measure(Network.from_polygons(polys, box=box), extended=False)
    p, n = plain_stats(polys)
    assert obs["n_cells"] == len(polys)
    assert obs["mean_p"] == pytest.approx(p.mean(), abs=1e-9)
    assert obs["var_p"] == pytest.approx(p.var(), abs=1e-9)
    assert obs["p6"] == pytest.approx(np.mean(n == 6), abs=1e-12)
    assert obs["mu2"] == pytest.approx(n.var(), abs=1e-12)
    for q in (10, 50, 90):
        assert obs[f"p_q{q}"] == pytest.approx(np.percentile(p, q), abs=1e-9)
    assert sum(obs[f"pn_{k}"] for k in range(3, 13)) == pytest.approx(1.0)


def test_eq_matches_an_independent_triangle_fan():
    polys, box = lloyd(49, 3, seed=2)
    obs = measure(Network.from_polygons(polys, box=box), extended=False)
    J, A = [], []
    for v in polys:
        c = polygon_centroid(v)
        area = jj = 0.0
        for k in range(len(v)):
            a, b = v[k] - c, v[(k + 1) % len(v)] - c
            ar = 0.5 * (a[0] * b[1] - a[1] * b[0])
            area += ar
            jj += ar * (a @ a + a @ b + b @ b) / 6
        J.append(jj)
        A.append(area)
    assert obs["eq"] == pytest.approx(np.sum(J) / (len(A) * np.mean(A) ** 2), rel=1e-10)


# ----------------------------------------------------------------------------- open networks
def test_flower_uses_interior_cells_and_measures_the_centre_exactly():
    net = flower(12)
    table = cell_table(net)
    assert table.border.tolist() == [False] * 13 + [True] * 12
    assert table.used.sum() == 13 and table.dcvt_eligible.tolist() == [True] + [False] * 24
    assert table.n_sides[0] == 12 and (table.n_sides[1:] == 4).all()
    assert table.shape_index[0] == pytest.approx(np.sqrt(4 * 12 * np.tan(np.pi / 12)), rel=1e-12)
    obs = measure(net)
    assert obs["n_cells"] == 13 and obs["n_border"] == 12 and obs["n_dcvt_cells"] == 1
    assert obs["pn_12"] == pytest.approx(1 / 13) and obs["pn_4"] == pytest.approx(12 / 13)


def test_design_cell_table_columns():
    table = cell_table(honeycomb(4, 4))
    expected = ["cell", "n_sides", "area", "perimeter", "shape_index", "centroid_x", "centroid_y", "delta_cvt", "border"]
    assert list(table.columns[: len(expected)]) == expected
    assert len(table) == 16 and table.cell.tolist() == list(range(16))
    np.testing.assert_allclose(table.area, 1.0, rtol=1e-12)


def test_measure_keys_are_ordered_plain_and_json_able():
    obs = measure(honeycomb(4, 4))
    assert list(obs) == list(OBSERVABLES)
    assert all(type(v) in (int, float) for v in obs.values())
    assert json.loads(json.dumps(obs)) == obs
    for k in ("n_cells", "mean_p", "var_p", "p6", "delta_cvt", "eq"):  # the design's block
        assert k in obs
    short = measure(honeycomb(4, 4), extended=False)
    assert "eq_steepness" not in short and list(short) == [k for k in OBSERVABLES if k != "eq_steepness"]


def test_measure_accepts_a_path_and_a_tissue_like_object(tmp_path):
    net = honeycomb(4, 4)
    path = net.save(tmp_path / "h.npz")
    assert measure(path, extended=False) == measure(net, extended=False)

    class Tissue:  # what sim.Tissue offers
        vertices, cell_vertices, cell_offsets, box, meta = net.vertices, net.cell_vertices, net.cell_offsets, net.box, {}

    assert measure(Tissue(), extended=False) == measure(net, extended=False)
    with pytest.raises(TypeError, match="expected a Network"):
        measure(42)


def test_too_few_cells_raise_a_clear_error():
    empty = Network(np.zeros((0, 2)), np.zeros(0, int), np.array([0]))
    for fn in (measure, cell_table):
        with pytest.raises(InputError, match="no cells"):
            fn(empty)
    one = Network.from_polygons([[[0, 0], [1, 0], [1, 1], [0, 1]]])
    with pytest.raises(InputError, match="no cell is usable.*1 are border"):
        measure(one)
    two = Network.from_polygons([[[0, 0], [1, 0], [1, 1], [0, 1]], [[1, 0], [2, 0], [2, 1], [1, 1]]])
    with pytest.raises(InputError, match="no cell is usable"):
        measure(two)
    # a single complete cell that nothing surrounds has no Δ_CVT
    with pytest.raises(InputError, match="eligible for Δ_CVT"):
        measure(flower(6, rings=1).with_border([False] * 7))


def test_vertex_and_edge_tables_join_on_cells():
    net = flower(6)
    vt, et = vertex_table(net), edge_table(net)
    assert list(vt.columns) == ["vertex", "x", "y", "n_cells_meeting"]
    assert list(et.columns) == ["edge", "vertex_a", "vertex_b", "cell_a", "cell_b", "length"]
    assert len(vt) == net.n_vertices and len(et) == net.n_edges
    assert vt.n_cells_meeting.sum() == len(net.cell_vertices)
    # the outline's edges face nothing; perimeters are sums of edge lengths
    assert (et.cell_b == -1).sum() == 6
    per = np.zeros(net.n_cells)
    for row in et.itertuples():
        per[row.cell_a] += row.length
        if row.cell_b >= 0:
            per[row.cell_b] += row.length
    np.testing.assert_allclose(per, cell_table(net).perimeter, rtol=1e-12)


@pytest.mark.slow
@pytest.mark.parametrize("p0, e", [(3.7, 0.0), (3.9, 0.2), (4.3, 0.0)])
def test_measure_on_simulated_tissues(p0, e):
    import sim

    scene = sim.scenes.static(
        p0=p0, e=e, seed=2, n_cells=64, prep_motility_steps=500, prep_relax_steps=500, steps=500, ramp_steps=200
    )
    tissue = sim.simulate(scene)
    obs = measure(tissue)
    assert obs["n_cells"] == 64 and obs["n_self_intersecting"] == 0 and obs["n_degenerate"] == 0
    assert all(np.isfinite(v) for v in obs.values())
    assert 3.72 < obs["mean_p"] < 4.4 and 0 < obs["delta_cvt"] < 0.5
    assert obs["dcvt_frac_fallback"] < 0.05
