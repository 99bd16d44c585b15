"""Label image -> network: topology, sub-pixel vertices, border flags, degenerate inputs."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from synthetic_tissues import exact_voronoi_polygons, voronoi_tissue
from cvtinfer.errors import InputError
from cvtinfer.front.labels import fill_junctions, network_from_labels


def _shoelace(poly):
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)


def _perimeter(poly):
    return np.sum(np.hypot(*(np.roll(poly, -1, axis=0) - poly).T))


@pytest.fixture(scope="module")
def tissue():
    seeds, labels = voronoi_tissue(120, (300, 320), seed=4, lloyd=8)
    return seeds, labels, exact_voronoi_polygons(seeds, labels.shape, margin=2.0)


def _matched(net, exact):
    """Pairs (cell index in net, exact polygon) for the interior cells of the exact tissue."""
    lab = np.asarray(net.meta["label"])
    return [(c, exact[int(lab[c])]) for c in range(net.n_cells) if int(lab[c]) in exact]


def test_vertices_sit_on_exact_voronoi_vertices(tissue):
    seeds, labels, exact = tissue
    net = network_from_labels(labels, min_edge=0)
    corner = network_from_labels(labels, min_edge=0, subpixel=False)
    truth = np.unique(np.round(np.concatenate(list(exact.values())), 6), axis=0)
    d_sub, _ = cKDTree(net.vertices).query(truth)
    d_corner, _ = cKDTree(corner.vertices).query(truth)
    # pixel-corner vertices are off by ~0.4 px; the line intersections by far less
    assert np.median(d_corner) > 0.3
    assert np.median(d_sub) < 0.2
    assert np.median(d_sub) < 0.5 * np.median(d_corner)
    assert np.percentile(d_sub, 95) < 1.0


def test_cells_match_exact_polygons(tissue):
    seeds, labels, exact = tissue
    net = network_from_labels(labels, min_edge=0)
    pairs = _matched(net, exact)
    assert len(pairs) > 40
    area = net.cell_area()
    perim = net.cell_perimeter()
    ea = np.array([_shoelace(p) for _, p in pairs])
    ep = np.array([_perimeter(p) for _, p in pairs])
    idx = np.array([c for c, _ in pairs])
    # areas to ~1 %, perimeters to ~1 %, shape index mean to 0.01
    assert np.median(np.abs(area[idx] / ea - 1)) < 0.01
    assert np.median(np.abs(perim[idx] / ep - 1)) < 0.01
    assert abs(np.mean(perim[idx] / np.sqrt(area[idx])) - np.mean(ep / np.sqrt(ea))) < 0.01
    # no interior cell is flagged border
    assert not net.border[idx].any()


def test_sides_match_where_edges_are_resolvable(tissue):
    seeds, labels, exact = tissue
    net = network_from_labels(labels, min_edge=0.15)
    mean_a = np.mean(net.cell_area()[~net.border])
    thr = 0.15 * np.sqrt(mean_a)
    n_ok = 0
    for c, poly in _matched(net, exact):
        edges = np.hypot(*(np.roll(poly, -1, axis=0) - poly).T)
        # only count cells whose exact edges are all clearly longer or shorter than the threshold
        if np.all(np.abs(edges - thr) > 1.5):
            n_ok += 1
            assert net.cell_sides[c] == int(np.sum(edges > thr))
    assert n_ok > 20


def test_orientation_counter_clockwise(tissue):
    _, labels, _ = tissue
    net = network_from_labels(labels)
    assert np.all(net.cell_signed_area() > 0)


def test_translation_moves_vertices(tissue):
    _, labels, _ = tissue
    net = network_from_labels(labels[20:200, 30:250], min_edge=0)
    shifted = np.full((200, 260), labels.max() + 1, dtype=labels.dtype)
    shifted[7:187, 11:231] = labels[20:200, 30:250]
    # the shifted copy sits in one big extra cell; the interior cells just move
    net2 = network_from_labels(shifted, min_edge=0)
    lab1 = dict(zip(net.meta["label"], range(net.n_cells)))
    moved = 0
    for c2, lab in enumerate(net2.meta["label"]):
        c1 = lab1.get(lab)
        if c1 is None or net.border[c1] or net2.border[c2]:
            continue
        # vertices shared with border cells feel how the border was cut; compare the cells inside
        nb_idx, nb_off = net.cell_neighbours
        if net.border[nb_idx[nb_off[c1]:nb_off[c1 + 1]]].any():
            continue
        np.testing.assert_allclose(net2.cell_centroid()[c2] - [11, 7], net.cell_centroid()[c1], atol=1e-9)
        moved += 1
    assert moved >= 5


def test_square_grid_has_four_fold_vertices():
    lab = np.kron(np.arange(1, 26).reshape(5, 5), np.ones((10, 10), dtype=int))
    net = network_from_labels(lab)
    assert net.n_cells == 25
    inner = ~net.border
    assert inner.sum() == 9
    assert np.all(net.cell_sides[inner] == 4)
    # 16 interior 4-fold vertices, exactly on the pixel corners
    assert net.meta["n_4fold"] == 16
    np.testing.assert_allclose(net.cell_area()[inner], 100.0)
    np.testing.assert_allclose(net.cell_perimeter()[inner], 40.0)
    assert set(np.round(net.vertices[:, 0], 9)) <= {-0.5, 9.5, 19.5, 29.5, 39.5, 49.5}


def test_split_4fold_gives_three_fold_vertices():
    lab = np.kron(np.arange(1, 26).reshape(5, 5), np.ones((10, 10), dtype=int))
    net = network_from_labels(lab, split_4fold=True)
    assert net.meta["split_4fold"] == 16
    inner = ~net.border
    assert np.all(net.vertex_n_cells[net.cell_vertices[np.isin(net.cell_of_entry, np.flatnonzero(inner))]] <= 3)
    # splitting keeps the tiling: areas change only by the tiny split edges
    np.testing.assert_allclose(net.cell_area()[inner], 100.0, rtol=0.05)
    assert np.all((net.cell_sides[inner] >= 4) & (net.cell_sides[inner] <= 8))
    # each split adds one side to each of the two cells that become neighbours
    ref = network_from_labels(lab)
    assert np.sum(net.cell_sides) - np.sum(ref.cell_sides) == 2 * 16
    assert np.all(net.edge_length() > 0)


def test_brick_wall_three_fold():
    # bricks 8 x 16 with alternating offsets: every vertex is 3-fold, every inner cell a hexagon topologically
    h, w = 64, 128
    lab = np.zeros((h, w), dtype=int)
    n = 0
    for r in range(0, h, 8):
        off = 8 if (r // 8) % 2 else 0
        for c in range(-off, w, 16):
            n += 1
            lab[r:r + 8, max(c, 0):max(c + 16, 0)] = n
    net = network_from_labels(lab, min_edge=0)
    inner = ~net.border
    assert inner.sum() > 10
    assert np.all(net.cell_sides[inner] == 6)
    assert net.meta["n_4fold"] == 0
    np.testing.assert_allclose(net.cell_area()[inner], 128.0)


def test_one_pixel_boundaries_give_same_network_as_touching_labels(tissue):
    _, labels, exact = tissue
    gap = labels.copy()
    b = np.zeros(labels.shape, bool)
    b[:, 1:] |= labels[:, 1:] != labels[:, :-1]  # one pixel of every boundary set to 0
    b[1:, :] |= labels[1:, :] != labels[:-1, :]
    gap[b] = 0
    net = network_from_labels(gap, min_edge=0.15)
    ref = network_from_labels(labels, min_edge=0.15)
    m = ~net.border
    p = net.cell_perimeter()[m] / np.sqrt(net.cell_area()[m])
    pr = ref.cell_perimeter()[~ref.border] / np.sqrt(ref.cell_area()[~ref.border])
    # the 1-px lines sit half a pixel off the true boundary, so compare loosely
    assert abs(p.mean() - pr.mean()) < 0.03
    assert abs(np.mean(net.cell_sides[m] == 6) - np.mean(ref.cell_sides[~ref.border] == 6)) < 0.08
    assert net.meta["junction_radius"] == 2.0


def test_background_flags_border_cells():
    seeds, labels = voronoi_tissue(60, (200, 200), seed=1)
    lab = labels.copy()
    yy, xx = np.mgrid[0:200, 0:200]
    lab[(xx - 100) ** 2 + (yy - 100) ** 2 > 80**2] = 0  # tissue is a disc; outside is background
    net = network_from_labels(lab)
    cent = net.cell_centroid()
    r = np.hypot(cent[:, 0] - 100, cent[:, 1] - 100)
    assert np.all(net.border[r > 78])
    assert not np.all(net.border)
    # interior cells away from the rim are not border cells
    far = r < 50
    assert far.any() and not net.border[far].any()


def test_fill_junctions_keeps_far_background():
    lab = np.zeros((40, 40), np.int32)
    lab[:, :19] = 1
    lab[:, 20:30] = 2
    filled, src, r = fill_junctions(lab)
    assert np.all(filled[:, 19] > 0)  # the 1-px gap is filled
    assert np.all(filled[:, 35:] == 0)  # 10 px of background stay background
    assert src is not None and src.shape == (40, 40, 2)


def test_wide_gaps_inside_the_tissue_are_junctions_not_background(tissue):
    """Thick junctions meet in gaps wider than the junction radius (and cells of a few pixels
    vanish): such islands enclosed by cells are filled, only real background makes border cells."""
    _, labels, _ = tissue
    gap = labels.copy()
    b = np.zeros(labels.shape, bool)
    b[:, 1:] |= labels[:, 1:] != labels[:, :-1]
    b[1:, :] |= labels[1:, :] != labels[:-1, :]
    gap[b] = 0  # 1-px junctions: the median gap distance gives a junction radius of 2 px
    ref = network_from_labels(gap)
    # where three cells meet, widen the gap to a 5 x 5 island (up to 3.5 px from any cell)
    rows, cols = np.nonzero(b[2:-2, 2:-2])
    rng = np.random.default_rng(0)
    islands = np.zeros_like(b)
    for i in rng.choice(rows.size, 40, replace=False):
        r, c = rows[i] + 2, cols[i] + 2
        if len(np.unique(labels[r - 2:r + 3, c - 2:c + 3])) >= 3:
            islands[r - 2:r + 3, c - 2:c + 3] = True
    assert islands.any()
    holes = gap.copy()
    holes[islands] = 0
    net = network_from_labels(holes)
    assert net.border.sum() <= ref.border.sum() + 2
    # a hole the size of a few cells is background: its neighbours are border cells
    big = holes.copy()
    yy, xx = np.mgrid[0:big.shape[0], 0:big.shape[1]]
    cy, cx = big.shape[0] // 2, big.shape[1] // 2
    big[(yy - cy) ** 2 + (xx - cx) ** 2 < 20 ** 2] = 0
    assert network_from_labels(big).border.sum() > net.border.sum() + 3


@pytest.mark.parametrize("lloyd", [0, 10])
def test_label_images_read_the_same_geometry_whatever_the_junction_band(lloyd):
    """A rendered tissue's exact labels with 1-px and 3-px junction bands give the same network
    statistics: the gap filler must not turn wide gaps into background (all cells border) or
    bias shapes."""
    from cvtinfer.front.measurement import measure_image
    from cvtinfer.front.render import render_network, voronoi_network

    net = voronoi_network(120, seed=3, lloyd=lloyd)
    obs = {jw: measure_image(render_network(net, cell_diameter_px=16, junction_width_px=jw, seed=2).labels,
                             kind="labels").observables for jw in (1.0, 3.0)}
    thin, wide = obs[1.0], obs[3.0]
    assert wide["n_cells"] >= 0.9 * thin["n_cells"]
    assert abs(wide["mean_p"] - thin["mean_p"]) < 0.01
    assert abs(wide["p6"] - thin["p6"]) < 0.06
    assert abs(wide["delta_cvt"] - thin["delta_cvt"]) < 0.01


def test_short_edges_are_collapsed_and_counted():
    # four cells meeting at a slightly off 4-fold point: two 3-fold vertices 1 px apart
    lab = np.zeros((60, 60), dtype=int)
    lab[:30, :30] = 1
    lab[:30, 30:] = 2
    lab[30:, :33] = 3
    lab[30:, 33:] = 4
    keep = network_from_labels(lab, min_edge=0)
    merged = network_from_labels(lab, min_edge=0.15)
    assert merged.meta["merged_short_edges"] == 1
    assert merged.meta["n_4fold"] == 1
    assert keep.meta["merged_short_edges"] == 0
    assert keep.n_vertices == merged.n_vertices + 1


@pytest.mark.parametrize(
    "labels, match",
    [
        (np.zeros((20, 20), int), "no cells"),
        (np.ones((20, 20), int), "single label"),
        (np.ones((20, 20, 2), int), "2-D"),
        (np.ones((1, 1), int), "too small"),
        (np.full((20, 20), 0.5), "integers"),
    ],
)
def test_degenerate_labels_raise(labels, match):
    with pytest.raises(InputError, match=match):
        network_from_labels(labels, path="x.tif")


def test_two_cells_have_no_closed_polygons_error_names_file():
    lab = np.ones((20, 20), int)
    lab[:, 10:] = 2
    net = network_from_labels(lab)
    # two cells cut by the image edge are still polygons, but both are border cells
    assert net.n_cells == 2 and net.border.all()
    lab = np.zeros((60, 60), int)
    lab[10:50, 10:50] = 1
    lab[20:30, 20:30] = 2  # an island in a cell that floats on background: nowhere do three labels meet
    with pytest.raises(InputError, match="x.tif: no closed cells"):
        network_from_labels(lab, path="x.tif")


def test_polygon_far_from_pixel_area_is_flagged():
    # a C-shaped cell standing on the boundary between cells 1 and 2 meets junctions only at
    # its two feet: its polygon is a sliver along that boundary, far from its pixel area
    lab = np.ones((60, 80), int)
    lab[40:, :] = 2
    lab[:, 70:] = 3
    lab[10:13, 20:60] = 4
    lab[10:40, 20:23] = 4
    lab[10:40, 57:60] = 4
    net = network_from_labels(lab, min_edge=0)
    c = net.meta["label"].index(4)
    assert net.cell_area()[c] < 0.5 * np.sum(lab == 4)
    assert net.border[c]
    assert net.meta["area_mismatch"] == 1
    # the ordinary cells are not affected
    ok = network_from_labels(np.kron(np.arange(1, 10).reshape(3, 3), np.ones((12, 12), int)))
    assert ok.meta["area_mismatch"] == 0
