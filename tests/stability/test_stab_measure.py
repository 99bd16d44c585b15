"""Measurement on degenerate networks: finite and right, or a clear one-line InputError.

Every network here is measured by :func:`cvtinfer.observables.summary.measure` and, independently,
by a brute-force NumPy reference (``stabhelpers``: unwrapped shoelace areas, perimeters,
pairwise segment tests, corner counts from an edge dictionary). The hard cases are those of
issue 3: 3- and 12-sided cells, non-convex, self-intersecting and near-zero-area cells,
duplicate and collinear centroids, one or two cells, 4-fold vertices, cells across the box.
"""

from __future__ import annotations

import numpy as np
import pytest

from cvtinfer.geometry.voronoi import voronoi_tessellation
from cvtinfer.errors import InputError, NetworkError
from cvtinfer.geometry.network import Network
from cvtinfer.observables.summary import cell_table, measure

from stabhelpers import cells_of, perimeter, self_intersects, shoelace, unwrapped


# ---------------------------------------------------------------------------- reference
def reference(net: Network) -> dict:
    """Independent per-cell geometry and the statistics measure() must reproduce."""
    cells = cells_of(net.cell_vertices, net.cell_offsets)
    box = None if net.box is None else np.asarray(net.box)
    side = {}
    for c, idx in enumerate(cells):
        for a, b in zip(idx.tolist(), np.roll(idx, -1).tolist()):
            side.setdefault((min(a, b), max(a, b)), []).append(c)
    area, perim, simple, border, nside = [], [], [], [], []
    for c, idx in enumerate(cells):
        xy = unwrapped(net.vertices, idx, box)
        # drop zero-length edges (a vertex repeated in place) before the simplicity test
        keep = np.linalg.norm(np.roll(xy, -1, axis=0) - xy, axis=1) > 1e-12 * np.ptp(xy, axis=0).max()
        xs = xy[keep]
        area.append(shoelace(xy))
        perim.append(perimeter(xy))
        simple.append(len(xs) >= 3 and len(set(idx.tolist())) == len(idx) and not self_intersects(xs))
        across = []
        for a, b in zip(idx.tolist(), np.roll(idx, -1).tolist()):
            others = [o for o in side[(min(a, b), max(a, b))] if o != c]
            across.append(others[0] if others else -1)
        border.append(bool(net.border[c]) or (box is None and -1 in across))
        corners = sum(across[k - 1] != across[k] for k in range(len(across)))
        nside.append(corners if corners else len(idx))
    area, perim = np.array(area), np.array(perim)
    simple, border, nside = np.array(simple), np.array(border), np.array(nside)
    used = simple & ~border & (area > 1e-14 * perim**2)
    p = perim[used] / np.sqrt(area[used])
    return dict(area=area, perim=perim, simple=simple, used=used, n_sides=nside,
                mean_p=p.mean() if p.size else np.nan, var_p=p.var() if p.size else np.nan,
                p6=np.mean(nside[used] == 6) if p.size else np.nan)


def measured_or_refused(net: Network, *, collapsed: int = 0) -> dict | None:
    """measure(net): finite and equal to the reference, or a one-line InputError (None)."""
    ref = reference(net)
    try:
        obs = measure(net, extended=False)
    except InputError as exc:
        msg = str(exc)
        assert msg and "\n" not in msg and len(msg) < 400, msg
        return None
    bad = {k: v for k, v in obs.items() if not np.isfinite(v)}
    assert not bad, bad
    n_used = int(ref["used"].sum())
    assert obs["n_cells"] == n_used - collapsed
    assert obs["n_self_intersecting"] == int((~ref["simple"]).sum())
    if not collapsed:
        assert obs["mean_p"] == pytest.approx(ref["mean_p"], rel=1e-9)
        assert obs["var_p"] == pytest.approx(ref["var_p"], rel=1e-6, abs=1e-12)
        assert obs["p6"] == pytest.approx(ref["p6"], abs=1e-12)
    # no upper bound: Δ_CVT normalises each cell by its own √A (supplement), so one tiny cell
    # next to normal ones has a per-cell value ~ (typical size / its size); see docs/robustness.md
    assert obs["delta_cvt"] >= 0 and obs["dcvt_q50"] >= 0
    table = cell_table(net)
    assert len(table) == net.n_cells
    np.testing.assert_array_equal(table["self_intersecting"].to_numpy(), ~ref["simple"])
    ok = ref["simple"]
    np.testing.assert_allclose(table["area"].to_numpy()[ok], ref["area"][ok], rtol=1e-9, atol=1e-15)
    np.testing.assert_array_equal(table["n_sides"].to_numpy(), ref["n_sides"])
    return obs


# ---------------------------------------------------------------------------- builders
def jittered_voronoi(n_side=8, jitter=0.3, seed=0, extra=None):
    rng = np.random.default_rng(seed)
    g = np.stack(np.meshgrid(np.arange(n_side) + 0.5, np.arange(n_side) + 0.5), -1).reshape(-1, 2)
    pts = g + rng.uniform(-jitter, jitter, g.shape)
    if extra is not None:
        pts = np.concatenate([pts, extra])
    return voronoi_tessellation(np.mod(pts, n_side), box=[n_side, n_side])


def insert_triangles(net: Network, vertices, t: float) -> Network:
    """Replace each given 3-fold vertex by a small triangle cell (a T2 run backwards)."""
    cells = [list(c) for c in cells_of(net.cell_vertices, net.cell_offsets)]
    pos = [np.asarray(net.vertices[i]) for i in range(net.n_vertices)]
    box = np.asarray(net.box)
    for v in vertices:
        new = {}

        def point(x):
            if x not in new:
                d = net.minimum_image(pos[x] - pos[v])
                pos.append(np.mod(pos[v] + t * d, box))
                new[x] = len(pos) - 1
            return new[x]

        for cell in cells:
            if v in cell:
                k = cell.index(v)
                p, n = cell[k - 1], cell[(k + 1) % len(cell)]
                cell[k:k + 1] = [point(p), point(n)]
        tri = list(new.values())
        cells.append(tri)
    offs = np.r_[0, np.cumsum([len(c) for c in cells])]
    return Network(np.array(pos), np.concatenate(cells), offs, box=box)  # orientation fixed on load


def merge_edge(net: Network, a: int, b: int) -> Network:
    """Collapse edge a-b into one vertex at its midpoint: a 4-fold vertex."""
    pos = net.vertices.copy()
    pos[a] = np.mod(pos[a] + net.minimum_image(pos[b] - pos[a]) / 2, net.box)
    cells = []
    for cell in cells_of(net.cell_vertices, net.cell_offsets):
        c = [a if v == b else int(v) for v in cell]
        c = [v for k, v in enumerate(c) if v != c[k - 1]]
        cells.append(c)
    keep = np.setdiff1d(np.arange(len(pos)), [b])
    remap = -np.ones(len(pos), int)
    remap[keep] = np.arange(len(keep))
    flat = remap[np.concatenate(cells)]
    return Network(pos[keep], flat, np.r_[0, np.cumsum([len(c) for c in cells])], box=net.box)


def moved(net: Network, v: int, d) -> Network:
    pos = net.vertices.copy()
    pos[v] = pos[v] + d
    if net.box is not None:
        pos[v] = np.mod(pos[v], net.box)
    return Network(pos, net.cell_vertices, net.cell_offsets, box=net.box, orient="fix")


# ---------------------------------------------------------------------------- cases
def test_twelve_sided_regular_cell_exact():
    r = 1.0
    ang = 2 * np.pi * np.arange(12) / 12
    ring = np.c_[5 + r * np.cos(ang), 5 + r * np.sin(ang)]
    rng = np.random.default_rng(4)
    far = rng.uniform(0, 10, (400, 2))
    far = far[np.hypot(*(far - 5).T) > 2.3 * r][:60]
    net = voronoi_tessellation(np.concatenate([[[5.0, 5.0]], ring, far]), box=[10, 10])
    obs = measured_or_refused(net)
    assert obs is not None and obs["pn_12"] > 0
    c = net.meta["generator"].index(0)
    table = cell_table(net)
    assert table.loc[c, "n_sides"] == 12
    p12 = 2 * np.sqrt(12 * np.tan(np.pi / 12))  # regular 12-gon
    assert table.loc[c, "shape_index"] == pytest.approx(p12, rel=1e-9)
    assert table.loc[c, "area"] == pytest.approx(12 * (r / 2) ** 2 * np.tan(np.pi / 12), rel=1e-9)


@pytest.mark.parametrize("t", [0.3, 1e-3, 1e-6])
def test_three_sided_cells_inserted_at_vertices(t):
    base = jittered_voronoi()
    net = insert_triangles(base, [0, 17, 40, 63], t)
    assert np.sum(net.cell_sides == 3) >= 4
    obs = measured_or_refused(net)
    assert obs is not None and obs["pn_3"] >= 4 / net.n_cells - 1e-12
    # Σ areas is still the box area: the triangles were carved out of their neighbours
    assert net.cell_area().sum() == pytest.approx(np.prod(net.box), rel=1e-12)


def test_non_convex_cell():
    net = jittered_voronoi(seed=1)
    cell = net.cell(10)
    xy = net.cell_coordinates(10)
    cen = xy.mean(axis=0)
    # pull one vertex 70 % of the way to the centre: its cell turns non-convex
    bent = moved(net, int(cell[0]), 0.7 * (cen - xy[0]))
    ref = reference(bent)
    assert ref["simple"].all()
    measured_or_refused(bent)


def test_self_intersecting_cells_are_flagged_and_left_out():
    net = jittered_voronoi(seed=2)
    xy = net.cell_coordinates(20)
    v = int(net.cell(20)[0])
    # push a vertex far through the opposite side of its cell: bow-ties
    bad = moved(net, v, 1.8 * (xy[len(xy) // 2] - xy[0]))
    ref = reference(bad)
    assert (~ref["simple"]).sum() >= 1
    obs = measured_or_refused(bad)
    assert obs is not None and obs["n_self_intersecting"] == int((~ref["simple"]).sum())


def test_pinched_cell_visiting_a_vertex_twice_is_not_simple():
    # open network: a figure-eight through vertex 2 inside a frame of squares
    polys = [[[0, 0], [2, 0], [2, 2], [0, 2]]]
    net = Network.from_polygons(polys)
    fig8 = Network(np.array([[0, 0], [1, 1], [2, 0], [2, 2], [1, 1.0], [0, 2]]),
                   [0, 1, 2, 3, 4, 5], [0, 6])
    ref = reference(fig8)
    assert not ref["simple"][0]
    with pytest.raises(InputError, match="no cell is usable"):
        measure(fig8)
    assert measured_or_refused(net) is None  # one square, all border: refused in one line


def test_four_fold_vertices_from_collapsed_edges():
    net = jittered_voronoi(seed=3)
    ev = net.edge_vertices
    chosen, used = [], set()
    for a, b in ev:
        if a not in used and b not in used:
            chosen.append((int(a), int(b)))
            used.update((int(a), int(b)))
        if len(chosen) == 1:
            break
    m = merge_edge(net, *chosen[0])
    assert (m.vertex_n_cells == 4).sum() == 1
    obs = measured_or_refused(m)
    assert obs is not None
    assert obs["frac_4fold"] == pytest.approx(1 / m.n_vertices)


def test_square_lattice_all_four_fold():
    g = np.stack(np.meshgrid(np.arange(6) + 0.5, np.arange(6) + 0.5), -1).reshape(-1, 2)
    net = voronoi_tessellation(g, box=[6, 6])
    obs = measured_or_refused(net)
    assert obs["frac_4fold"] == 1.0 and obs["mean_p"] == pytest.approx(4.0, rel=1e-12)
    assert obs["delta_cvt"] < 1e-12


def test_triangular_tiling_six_fold_vertices():
    """Every square split into two triangles: 3-sided cells, 6-fold vertices everywhere."""
    L = 6
    polys = []
    for i in range(L):
        for j in range(L):
            polys += [[[i, j], [i + 1, j], [i + 1, j + 1]], [[i, j], [i + 1, j + 1], [i, j + 1]]]
    net = Network.from_polygons(polys, box=[L, L])
    obs = measured_or_refused(net)
    if obs is not None:
        assert obs["pn_3"] == 1.0
        assert obs["mean_p"] == pytest.approx((2 + np.sqrt(2)) / np.sqrt(0.5), rel=1e-12)


def test_zero_length_edges_and_straight_angles_change_nothing():
    net = jittered_voronoi(seed=5)
    # rebuild every cell with a duplicated vertex position (zero-length edge) in cell 3 and a
    # midpoint (180° vertex) on every edge of cell 8: sides and shape index must not change
    base = measure(net, extended=False)
    pos = list(net.vertices)
    cells = [list(c) for c in cells_of(net.cell_vertices, net.cell_offsets)]
    a, b = cells[8][0], cells[8][1]
    pos.append(np.mod(pos[a] + net.minimum_image(pos[b] - pos[a]) / 2, net.box))
    mid = len(pos) - 1
    for c in cells:
        for k in range(len(c)):
            if {c[k], c[(k + 1) % len(c)]} == {a, b}:
                c.insert(k + 1, mid)
                break
    traced = Network(np.array(pos), np.concatenate(cells), np.r_[0, np.cumsum([len(c) for c in cells])],
                     box=net.box)
    obs = measured_or_refused(traced)
    for k in ("mean_p", "var_p", "p6", "mean_n", "eq"):
        assert obs[k] == pytest.approx(base[k], rel=1e-9, abs=1e-15), k


def test_near_zero_area_sliver_cell():
    """A cell squashed to a sliver (area 1e-13 of its neighbours'): flagged or measured, finite."""
    polys = []
    L = 4
    for i in range(L):
        for j in range(L):
            polys.append([[i, j], [i + 1, j], [i + 1, j + 1], [i, j + 1]])
    net = Network.from_polygons(polys, box=[L, L])
    # move the top edge of the cell at (1, 1) down to 1e-13 above its bottom edge
    v = net.vertices.copy()
    top = np.isclose(v[:, 1], 2.0)
    # squash a whole row instead, so the tiling stays a tiling
    v[top, 1] = 1.0 + 1e-13
    sl = Network(v, net.cell_vertices, net.cell_offsets, box=[L, L])
    obs = measured_or_refused(sl)
    if obs is not None:
        assert obs["n_cells"] + obs["n_degenerate"] + obs["n_self_intersecting"] == sl.n_cells


def test_duplicate_cells_do_not_crash():
    """The same polygon listed twice (duplicate centroids, an edge in three cells)."""
    net = jittered_voronoi(seed=6)
    cells = cells_of(net.cell_vertices, net.cell_offsets)
    dup = cells + [cells[5]]
    try:
        bad = Network(net.vertices, np.concatenate(dup), np.r_[0, np.cumsum([len(c) for c in dup])], box=net.box)
        measured_or_refused(bad)
    except NetworkError as exc:
        assert "more than two cells" in str(exc)


def test_collinear_centroids_open_row_refused_clearly():
    polys = [[[i, 0], [i + 1, 0], [i + 1, 1], [i, 1]] for i in range(6)]
    assert measured_or_refused(Network.from_polygons(polys)) is None


def test_one_and_two_cell_networks_refused_clearly():
    one = Network.from_polygons([[[0, 0], [1, 0], [1, 1], [0, 1]]])
    two = Network.from_polygons([[[0, 0], [1, 0], [1, 1], [0, 1]], [[1, 0], [2, 0], [2, 1], [1, 1]]])
    for net in (one, two):
        with pytest.raises(InputError):
            measure(net)


def _periodic_honeycomb(nx: int, ny: int) -> Network:
    """nx x 2*ny pointy-top hexagons of unit edge on a torus of nx*sqrt(3) x 3*ny."""
    h = np.sqrt(3)
    hexagon = np.array([[np.cos(a), np.sin(a)] for a in np.pi / 6 + np.pi / 3 * np.arange(6)])
    centres = [np.array([h / 2 + i * h, 0.5 + 3 * j]) for i in range(nx) for j in range(ny)]
    centres += [np.array([i * h, 2.0 + 3 * j]) for i in range(nx) for j in range(ny)]
    return Network.from_polygons([c + hexagon for c in centres], box=np.array([nx * h, 3.0 * ny]))


def test_two_periodic_cells_are_refused_and_four_are_exact():
    """The smallest honeycomb tori. With 2 cells (box sqrt(3) x 3) every slanted edge spans exactly
    half the box, so minimum-image edges cannot tell a cell from its image: the cells collapse and
    are refused in one line. With 4 cells (2 sqrt(3) x 3) every edge is shorter than half the box
    and the exact honeycomb values come out."""
    with pytest.raises(InputError, match="does not close|2 of zero area") as info:  # refused, whichever step sees it
        two = _periodic_honeycomb(1, 1)
        assert two.n_cells == 2 and two.n_vertices == 4
        measure(two, extended=False)
    assert "\n" not in str(info.value)
    four = _periodic_honeycomb(2, 1)
    assert four.n_cells == 4 and four.n_vertices == 8
    np.testing.assert_allclose(four.cell_area(), 1.5 * np.sqrt(3), rtol=1e-12)
    obs = measured_or_refused(four)
    assert obs is not None
    assert obs["mean_p"] == pytest.approx(np.sqrt(8 * np.sqrt(3)), rel=1e-12)
    assert obs["p6"] == 1.0 and obs["var_p"] == pytest.approx(0.0, abs=1e-20)
    assert obs["delta_cvt"] == pytest.approx(0.0, abs=1e-9)  # a honeycomb is its own CVT


@pytest.mark.parametrize("shift", [(0.0, 0.0), (0.37, 0.91), (3.99999999, 7.5), (1e-13, -1e-13)])
def test_cells_across_the_box_edges(shift):
    net = jittered_voronoi(seed=7)
    moved_net = Network(np.mod(net.vertices + shift, net.box), net.cell_vertices, net.cell_offsets, box=net.box)
    a, b = measure(net, extended=False), measured_or_refused(moved_net)
    for k in ("mean_p", "var_p", "p6", "delta_cvt", "eq", "eq_curvature"):
        assert b[k] == pytest.approx(a[k], rel=1e-8, abs=1e-12), k


@pytest.mark.parametrize("scale,offset", [(1e-8, 0.0), (1e8, 0.0), (1.0, 1e7), (1e-4, 1e4)])
def test_extreme_scale_and_offset_open_network(scale, offset):
    net = voronoi_tessellation(np.random.default_rng(8).uniform(0, 10, (150, 2)))
    big = Network(net.vertices * scale + offset, net.cell_vertices, net.cell_offsets, border=net.border)
    a = measure(net, extended=False)
    b = measured_or_refused(big)
    for k in ("mean_p", "var_p", "p6", "delta_cvt", "eq"):
        assert b[k] == pytest.approx(a[k], rel=1e-6, abs=1e-9), k


def test_non_finite_vertices_refused_at_construction():
    with pytest.raises(NetworkError, match="not finite"):
        Network([[0, 0], [1, np.nan], [0, 1]], [0, 1, 2], [0, 3])
    with pytest.raises(NetworkError, match="not finite"):
        Network([[0, 0], [1, np.inf], [0, 1]], [0, 1, 2], [0, 3])
