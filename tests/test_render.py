"""The ground-truth renderer: exact labels, border flags, seamless tiling, image model."""

import math

import numpy as np
import pytest
from matplotlib.path import Path as MplPath
from scipy import ndimage

from cvtinfer.front import _render_kernels as K
from cvtinfer.geometry.network import Network
from cvtinfer.front.render import render_network, voronoi_network


@pytest.fixture(scope="module")
def tissue():
    return voronoi_network(100, seed=4, lloyd=8)


@pytest.fixture(scope="module")
def rendered(tissue):
    return render_network(tissue, cell_diameter_px=24, seed=7)


def clean(net, **kw):
    """A noise-free, evenly lit rendering with equal junctions."""
    return render_network(net, snr=None, illumination=0.0, intensity_cv=0.0, **kw)


def far_from_junctions(labels, d):
    """Pixels farther than ``d`` from any junction pixel and from the image edge."""
    padded = np.pad(labels > 0, 1, constant_values=False)
    return ndimage.distance_transform_edt(padded)[1:-1, 1:-1] > d


def test_one_label_per_cell_with_the_expected_area(rendered):
    net, labels = rendered.network, rendered.labels
    assert labels.dtype == np.int32 and rendered.image.dtype == np.float32
    assert labels.max() == net.n_cells
    counts = np.bincount(labels.ravel(), minlength=net.n_cells + 1)[1:]
    assert np.all(counts > 0)
    # Every label is one 4-connected piece.
    for k in range(1, net.n_cells + 1):
        assert ndimage.label(labels == k)[1] == 1
    inner = ~net.border
    assert inner.sum() > 40
    # Cell area less the junction band (half a junction width along the perimeter).
    expected = net.cell_area() - 0.5 * 1.5 * net.cell_perimeter()
    ratio = counts[inner] / expected[inner]
    assert abs(ratio.mean() - 1) < 0.01
    assert np.all(np.abs(ratio - 1) < 0.06)


def test_labels_lie_inside_their_polygons(rendered):
    net, labels = rendered.network, rendered.labels
    rows, cols = np.nonzero(labels)
    lab = labels[rows, cols] - 1
    for c in range(0, net.n_cells, 7):
        sel = lab == c
        path = MplPath(net.cell_coordinates(c))
        assert path.contains_points(np.stack([cols[sel], rows[sel]], axis=1)).all()


def test_labels_touching_the_edge_are_border_cells(rendered):
    net, labels = rendered.network, rendered.labels
    edge = np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]])
    touching = np.unique(edge[edge > 0]) - 1
    assert touching.size > 10
    assert net.border[touching].all()
    # A border cell either reaches past the image, touches its edge, or lacks a neighbour.
    h, w = labels.shape
    for c in np.flatnonzero(net.border):
        xy = net.cell_coordinates(c)
        outside = (xy[:, 0] < -0.5) | (xy[:, 0] > w - 0.5) | (xy[:, 1] < -0.5) | (xy[:, 1] > h - 0.5)
        free = np.any((net.edge_cells[:, 0] == c) & (net.edge_cells[:, 1] < 0))
        assert outside.any() or c in touching or free
    # Interior cells are complete copies of source cells, only scaled.
    src = np.asarray(net.meta["source_cell"])
    tissue_area = rendered.meta["scale"] ** 2
    inner = ~net.border
    source = voronoi_network(100, seed=4, lloyd=8)
    np.testing.assert_allclose(net.cell_area()[inner], tissue_area * source.cell_area()[src[inner]], rtol=1e-10)


def test_cell_diameter_sets_the_scale(tissue):
    r = clean(tissue, cell_diameter_px=30)
    assert r.scale == pytest.approx(30 / (2 * math.sqrt(1 / math.pi)))
    side = math.sqrt(tissue.n_cells) * r.scale
    assert r.image.shape == (round(side), round(side))
    mean_area = r.network.cell_area()[~r.network.border].mean()
    assert 2 * math.sqrt(mean_area / math.pi) == pytest.approx(30, rel=0.1)


def test_same_seed_same_image(tissue):
    a = render_network(tissue, cell_diameter_px=16, seed=3)
    b = render_network(tissue, cell_diameter_px=16, seed=3)
    c = render_network(tissue, cell_diameter_px=16, seed=4)
    np.testing.assert_array_equal(a.image, b.image)
    np.testing.assert_array_equal(a.labels, c.labels)  # geometry does not depend on the seed
    assert not np.array_equal(a.image, c.image)
    g = render_network(tissue, cell_diameter_px=16, seed=np.random.default_rng(3))
    np.testing.assert_array_equal(a.image, g.image)


def test_periodic_rendering_is_seamless(tissue):
    # 16 px per unit length: the box (10 x 10) spans exactly 160 px.
    d = 16 * 2 / math.sqrt(math.pi)
    lx = tissue.box[0]
    two = clean(tissue, cell_diameter_px=d, window=(0, 0, 2 * lx, lx))
    assert two.image.shape == (160, 320)
    np.testing.assert_allclose(two.image[:, :160], two.image[:, 160:], atol=1e-6)
    same = (two.labels[:, :160] > 0) == (two.labels[:, 160:] > 0)
    assert same.all()
    # A window straddling the box edge is the same tiling, shifted.
    shifted = clean(tissue, cell_diameter_px=d, window=(lx / 2, 0, lx / 2 + lx, lx))
    np.testing.assert_allclose(shifted.image, two.image[:, 80:240], atol=1e-6)


def test_image_model_peak_background_and_snr(tissue):
    kw = dict(cell_diameter_px=20, illumination=0.0, intensity_cv=0.0, background=0.2, seed=1)
    ref = render_network(tissue, snr=None, **kw)
    assert ref.image.max() <= 1.0 + 1e-6
    assert np.quantile(ref.image, 0.999) > 0.97  # pixel centres on a junction reach the peak
    far = far_from_junctions(ref.labels, 6)
    np.testing.assert_allclose(ref.image[far], 0.2, atol=1e-5)
    noisy = render_network(tissue, snr=4.0, **kw)
    sd = float(np.std(noisy.image - ref.image))
    assert sd == pytest.approx((1 - 0.2) / 4.0, rel=0.03)
    shot = render_network(tissue, snr=4.0, noise="poisson", **kw)
    resid = shot.image - ref.image
    assert np.std(resid[far]) == pytest.approx((1 - 0.2) / 4.0 * math.sqrt(0.2 / 1.0), rel=0.05)


def test_illumination_and_brightness_vary(tissue):
    kw = dict(cell_diameter_px=20, snr=None, intensity_cv=0.0, seed=2)
    flat = render_network(tissue, illumination=0.0, **kw)
    lit = render_network(tissue, illumination=0.5, **kw)
    field = lit.image.astype(float) / flat.image  # the illumination field L
    assert field.min() >= 0.5 - 1e-5 and field.max() <= 1.5 + 1e-5
    assert np.abs(field - 1).max() > 0.49  # max |u| = 1 somewhere in the image
    assert np.abs(np.diff(field, axis=0)).max() < 0.05  # smooth: at most a period per side
    assert np.abs(np.diff(field, axis=1)).max() < 0.05
    b = render_network(tissue, cell_diameter_px=20, snr=None, intensity_cv=0.5, illumination=0.0, seed=2)
    peaks = ndimage.maximum(b.image, b.labels, np.arange(1, 1 + b.network.n_cells))
    assert b.image.max() > 1.3  # some junctions brighter than average
    assert np.quantile(b.image[b.labels == 0], 0.99) < b.image.max()
    assert np.all(np.asarray(peaks) < b.image.max())


def test_skeleton_closes_every_cell(rendered):
    net, skel = rendered.network, rendered.skeleton
    assert skel.dtype == bool
    assert skel.mean() < 0.15
    comp, n = ndimage.label(~skel)  # 4-connectivity of the background
    inner = np.flatnonzero(~net.border)
    seeds = []
    for c in inner:
        rr, cc = np.nonzero(rendered.labels == c + 1)
        i = np.argmax(ndimage.distance_transform_edt(rendered.labels == c + 1)[rr, cc])
        seeds.append(comp[rr[i], cc[i]])
    seeds = np.array(seeds)
    assert np.all(seeds > 0)
    assert np.unique(seeds).size == seeds.size  # one background component per cell


def test_open_network_is_drawn_as_it_is():
    polys = [[[i, j], [i + 1, j], [i + 1, j + 1], [i, j + 1]] for i in range(4) for j in range(4)]
    net = Network.from_polygons(polys)
    r = clean(net, cell_diameter_px=2 * 20 / math.sqrt(math.pi))  # 20 px per unit
    assert r.network.n_cells == 16
    assert r.image.shape == (80, 80)
    inner = ~r.network.border
    assert inner.sum() == 4
    np.testing.assert_allclose(r.network.cell_area(), 400.0)
    centre = r.network.cell_centroid()[inner]
    np.testing.assert_allclose(np.sort(centre[:, 0]), [29.5, 29.5, 49.5, 49.5])


def test_window_crops_a_sub_rectangle(tissue):
    r = clean(tissue, cell_diameter_px=20, window=(2, 3, 7, 6))
    assert r.image.shape == (round(3 * r.scale), round(5 * r.scale))
    assert r.network.n_cells == r.labels.max()


def test_kernels_match_independent_numpy():
    segs = np.array([[2.3, 1.7, 9.6, 8.2], [9.6, 8.2, 3.1, 10.4]])
    dist, signal = K.junction_field(np.array([14, 13], np.int64), segs, np.array([1.0, 2.0]), 1.5, np.full(2, 0.8), 30.0)
    rr, cc = np.mgrid[0:14, 0:13]
    p = np.stack([cc.ravel(), rr.ravel()], 1).astype(float)
    d = []
    for x0, y0, x1, y1 in segs:
        a, b = np.array([x0, y0]), np.array([x1, y1])
        t = np.clip((p - a) @ (b - a) / np.dot(b - a, b - a), 0, 1)
        d.append(np.linalg.norm(p - (a + t[:, None] * (b - a)), axis=1))
    d = np.array(d)
    np.testing.assert_allclose(dist.ravel(), d.min(axis=0), atol=1e-12)
    from scipy.special import erf

    s2 = math.sqrt(2) * 0.8
    g = 0.5 * (erf((0.75 - d) / s2) + erf((0.75 + d) / s2)) / erf(0.75 / s2)
    np.testing.assert_allclose(signal.ravel(), (g * np.array([[1.0], [2.0]])).max(axis=0), atol=1e-12)

    poly = np.array([[1.2, 0.4], [10.7, 2.2], [8.1, 11.6], [3.3, 7.9]])
    lab = np.zeros((13, 12), np.int32)
    K.fill_polygons(lab, poly, np.array([0, 4], np.int64), np.array([5], np.int32))
    rr, cc = np.mgrid[0:13, 0:12]
    inside = MplPath(poly).contains_points(np.stack([cc.ravel(), rr.ravel()], 1)).reshape(13, 12)
    np.testing.assert_array_equal(lab == 5, inside)


@pytest.mark.parametrize(
    "kw",
    [
        dict(cell_diameter_px=0),
        dict(blur_px=-1),
        dict(illumination=1.0),
        dict(background=1.2),
        dict(snr=0),
        dict(noise="pink"),
        dict(window=(1, 1, 0, 2)),
        dict(cell_diameter_px=float("nan")),
    ],
)
def test_bad_parameters_are_refused(tissue, kw):
    with pytest.raises(ValueError):
        render_network(tissue, **kw)


def test_window_without_cells_is_refused(tissue):
    polys = [[[0, 0], [1, 0], [1, 1], [0, 1]]]
    with pytest.raises(ValueError, match="no cell"):
        render_network(Network.from_polygons(polys), window=(5, 5, 6, 6))
    with pytest.raises(TypeError):
        render_network("tissue.npz")


def test_voronoi_tissue_is_a_valid_periodic_tiling():
    net = voronoi_network(60, seed=2, lloyd=3, aspect=1.5)
    assert net.periodic and net.n_cells == 60
    assert net.box[0] / net.box[1] == pytest.approx(1.5)
    np.testing.assert_allclose(net.cell_area().sum(), 60.0, rtol=1e-9)
    assert net.n_vertices - net.n_edges + net.n_cells == 0
    assert np.all(net.vertex_n_cells == 3)
    # Lloyd steps move the tiling towards a CVT: seeds near centroids, more regular cells.
    p = lambda n: n.cell_perimeter() / np.sqrt(n.cell_area())  # noqa: E731
    assert p(voronoi_network(60, seed=2, lloyd=20)).mean() < p(voronoi_network(60, seed=2)).mean()


# ---------------------------------------------------------------------------- nuisances
from cvtinfer.front import render as R  # noqa: E402


def test_nuisances_switched_off_explicitly_change_nothing(tissue):
    a = render_network(tissue, cell_diameter_px=18, seed=5, noise="poisson")
    b = render_network(tissue, cell_diameter_px=18, seed=5, noise="poisson", **R.NUISANCES,
                       junction_texture_px=1.0, cytoplasm_cv=0.9, nucleus_radius=0.2, psf_angle_deg=33.0)
    np.testing.assert_array_equal(a.image, b.image)
    np.testing.assert_array_equal(a.labels, b.labels)
    np.testing.assert_array_equal(a.skeleton, b.skeleton)
    assert a.meta == b.meta


def test_nuisances_keep_the_default_random_draws(tissue):
    # the nuisances draw from a child generator: the noise of the default draws is unchanged
    kw = dict(cell_diameter_px=18, seed=5, intensity_cv=0.0, illumination=0.0)
    plain = render_network(tissue, **kw)
    ref = render_network(tissue, snr=None, **kw)
    off = render_network(tissue, offset=0.25, **kw)
    ref_off = render_network(tissue, snr=None, offset=0.25, **kw)
    np.testing.assert_allclose(off.image - ref_off.image, plain.image - ref.image, atol=1e-6)
    np.testing.assert_allclose(ref_off.image, ref.image + 0.25, atol=1e-6)


def test_curved_junctions_bend_the_cells_but_not_the_network(tissue):
    straight = clean(tissue, cell_diameter_px=30, seed=3)
    bent = clean(tissue, cell_diameter_px=30, seed=3, junction_curvature=0.1)
    # the polygons drawn (the vertex model's geometry) are the same: a cell that is complete in
    # the straight rendering is there with the same vertices (curves only change which cells
    # near the image edge are visible)
    src_s = np.asarray(straight.network.meta["source_cell"])
    src_b = list(bent.network.meta["source_cell"])
    inner = np.flatnonzero(~straight.network.border)
    assert inner.size > 40
    for c in inner:
        np.testing.assert_array_equal(straight.network.cell_coordinates(c),
                                      bent.network.cell_coordinates(src_b.index(src_s[c])))
    # the stain and the labels follow curves: skeleton pixels leave the chords
    net = bent.network
    ev = net.edge_vertices
    a, b = net.vertices[ev[:, 0]], net.vertices[ev[:, 1]]
    rr, cc = np.nonzero(bent.skeleton)
    pts = np.stack([cc, rr], 1).astype(float)

    def dist_to_chords(p):
        d = b - a
        t = np.clip(((p[:, None, :] - a[None]) * d[None]).sum(-1) / (d * d).sum(1)[None], 0, 1)
        q = a[None] + t[..., None] * d[None]
        return np.sqrt(((p[:, None, :] - q) ** 2).sum(-1)).min(1)

    far_bent = np.quantile(dist_to_chords(pts), 0.9)
    rr, cc = np.nonzero(straight.skeleton)
    far_straight = np.quantile(dist_to_chords(np.stack([cc, rr], 1).astype(float)), 0.9)
    assert far_straight < 1.0 < far_bent
    assert (straight.labels != bent.labels).mean() > 0.01
    # every label still one 4-connected piece
    for k in range(1, bent.labels.max() + 1, 5):
        assert ndimage.label(bent.labels == k)[1] == 1


def test_curved_periodic_rendering_is_seamless(tissue):
    d = 16 * 2 / math.sqrt(math.pi)
    lx = tissue.box[0]
    two = clean(tissue, cell_diameter_px=d, window=(0, 0, 2 * lx, lx), junction_curvature=0.08,
                junction_angle_relax=0.7)
    np.testing.assert_allclose(two.image[:, :160], two.image[:, 160:], atol=1e-6)
    assert ((two.labels[:, :160] > 0) == (two.labels[:, 160:] > 0)).all()


def test_tension_balance_turns_three_junctions_to_120_degrees():
    rng = np.random.default_rng(0)
    ang = np.concatenate([np.sort(rng.uniform(-np.pi, np.pi, 3)) for _ in range(20)])
    vert = np.repeat(np.arange(20), 3)
    perm = rng.permutation(60)  # the helper must not depend on the order of its input
    turn = R._tension_balance_turn(vert[perm], ang[perm], 21)
    new = np.empty(60)
    new[perm] = ang[perm] + turn
    for v in range(20):
        t = np.sort(np.mod(new[3 * v:3 * v + 3], 2 * np.pi))
        gaps = np.diff(np.r_[t, t[0] + 2 * np.pi])
        np.testing.assert_allclose(gaps, 2 * np.pi / 3, atol=1e-9)
    # a vertex with four junctions is left alone
    assert np.all(R._tension_balance_turn(np.zeros(4, int), np.array([0.0, 1.0, 2.0, 3.0]), 1) == 0)


def test_vertex_brightness_adds_a_spot_of_that_height(tissue):
    kw = dict(cell_diameter_px=30, seed=3, background=0.0)
    ref = clean(tissue, **kw)
    spot = clean(tissue, vertex_brightness=0.6, **kw)
    v = spot.network.vertices
    from scipy.spatial import cKDTree

    lonely = cKDTree(v).query(v, k=2)[0][:, 1] > 6  # one spot per pixel (no short edge nearby)
    inside = lonely & (v[:, 0] > 3) & (v[:, 1] > 3) & (v[:, 0] < spot.image.shape[1] - 4) & \
        (v[:, 1] < spot.image.shape[0] - 4)
    assert inside.sum() > 50
    rr, cc = np.rint(v[inside, 1]).astype(int), np.rint(v[inside, 0]).astype(int)
    extra = spot.image[rr, cc] - ref.image[rr, cc]
    # a Gaussian of peak 0.6 and variance blur^2 + w^2/12, sampled within half a pixel of its centre
    var = 1.0 + 1.5**2 / 12
    off2 = (v[inside, 0] - cc) ** 2 + (v[inside, 1] - rr) ** 2
    np.testing.assert_allclose(extra, 0.6 * np.exp(-0.5 * off2 / var), atol=0.02)


def test_cytoplasm_and_nuclei_levels(tissue):
    kw = dict(cell_diameter_px=40, seed=3, background=0.2, cytoplasm_cv=0.0, blur_px=0.6)
    ref = clean(tissue, **kw)
    img = clean(tissue, cytoplasm=0.1, nuclei=0.2, nucleus_radius=0.4, **kw).image
    far = far_from_junctions(ref.labels, 5)
    diff = (img - ref.image)[far]
    amplitude = 0.8
    # far from junctions a pixel is cytoplasm (0.1 A), cytoplasm plus nucleus (0.3 A), or on the
    # blurred rim of a nucleus in between
    levels = diff / amplitude
    assert levels.min() > 0.1 - 1e-4 and levels.max() < 0.3 + 1e-4
    cyto, nucleus = np.abs(levels - 0.1) < 0.005, np.abs(levels - 0.3) < 0.005
    assert (cyto | nucleus).mean() > 0.7
    assert 0.05 < nucleus.mean() < 0.4  # nuclei cover ~(0.4)^2 of the interiors


def test_texture_has_the_requested_spread(tissue):
    kw = dict(cell_diameter_px=30, seed=3, background=0.0)
    ref = clean(tissue, **kw)
    tex = clean(tissue, junction_texture=0.3, **kw)
    on = ref.image > 0.9  # junction centres
    ratio = tex.image[on] / ref.image[on]
    assert abs(ratio.mean() - 1) < 0.05
    assert 0.2 < ratio.std() < 0.4


def test_anisotropic_psf_blurs_across_junctions_by_orientation():
    p = R._validated(dict(cell_diameter_px=20, junction_width_px=1.5, blur_px=1.0, intensity_cv=0, illumination=0,
                          snr=None, background=0.1, noise="gaussian", junction_curvature=0, junction_angle_relax=0,
                          junction_texture=0, junction_texture_px=3, vertex_brightness=0, cytoplasm=0, cytoplasm_cv=0.3,
                          nuclei=0, nucleus_radius=0.45, offset=0, psf_anisotropy=0.5, psf_angle_deg=30.0))
    segs = np.array([[0.0, 0.0, math.cos(math.radians(30)), math.sin(math.radians(30))],  # along the long axis
                     [0.0, 0.0, -math.sin(math.radians(30)), math.cos(math.radians(30))]])  # across it
    np.testing.assert_allclose(R._segment_sigma(segs, p), [1.0, 1.5], rtol=1e-12)
    # and the rendered image: a horizontal and a vertical junction of a square grid differ in width
    polys = [[[i, j], [i + 1, j], [i + 1, j + 1], [i, j + 1]] for i in range(4) for j in range(4)]
    grid = Network.from_polygons(polys)
    img = render_network(grid, cell_diameter_px=2 * 20 / math.sqrt(math.pi), snr=None, illumination=0,
                         intensity_cv=0, background=0.0, psf_anisotropy=1.0, psf_angle_deg=0.0).image
    col = img[30, 15:25]  # across the vertical junction at x = 19.5: blur along x is 2 px
    row = img[15:25, 30]  # across the horizontal junction at y = 19.5: blur 1 px
    width = lambda prof: (prof > 0.5 * prof.max()).sum()  # noqa: E731
    assert width(col) > width(row) + 1


def test_add_spots_matches_numpy():
    img = np.zeros((15, 17))
    xy = np.array([[4.3, 6.1], [11.7, 9.4]])
    cov = np.array([2.0, 0.5, 1.2])
    K.add_spots(img, xy, np.array([1.0, 0.5]), cov, 20.0)
    rr, cc = np.mgrid[0:15, 0:17]
    c = np.array([[cov[0], cov[1]], [cov[1], cov[2]]])
    inv = np.linalg.inv(c)
    ref = np.zeros_like(img)
    for (x, y), a in zip(xy, (1.0, 0.5)):
        d = np.stack([cc - x, rr - y], -1)
        ref += a * np.exp(-0.5 * np.einsum("...i,ij,...j->...", d, inv, d))
    np.testing.assert_allclose(img, ref, atol=1e-12)


@pytest.mark.parametrize("kw", [dict(junction_curvature=0.3), dict(junction_angle_relax=1.5), dict(nucleus_radius=1.0),
                                dict(nuclei=-0.2, cytoplasm=0.1), dict(junction_texture=-0.1), dict(offset=float("nan")),
                                dict(psf_anisotropy=-1), dict(junction_texture_px=0), dict(psf_angle_deg=float("inf"))])
def test_bad_nuisances_are_refused(tissue, kw):
    with pytest.raises(ValueError):
        render_network(tissue, **kw)


def test_relaxed_junctions_leave_their_vertices_near_120_degrees():
    net = voronoi_network(60, seed=3, lloyd=2)  # irregular: chords meet 21 degrees off 120 (median)
    kw = dict(cell_diameter_px=40, junction_width_px=1.5, blur_px=1.0, intensity_cv=0, illumination=0, snr=None,
              background=0.1, noise="gaussian", junction_curvature=0, junction_texture=0, junction_texture_px=3,
              vertex_brightness=0, cytoplasm=0, cytoplasm_cv=0.3, nuclei=0, nucleus_radius=0.45, offset=0,
              psf_anisotropy=0, psf_angle_deg=0)

    def worst_gap(relax):
        p = R._validated(dict(kw, junction_angle_relax=relax))
        scene = R._layout(net, p, None)
        paths = R._junction_paths(net, scene, p, np.random.default_rng(0))
        dirs = {}
        for e, (a, b) in enumerate(scene.edges):
            pts = paths.points[paths.point_offsets[e]:paths.point_offsets[e + 1]]
            for v, d in ((a, pts[1] - pts[0]), (b, pts[-2] - pts[-1])):
                dirs.setdefault(v, []).append(math.atan2(d[1], d[0]))
        dev = []
        for ang in dirs.values():
            if len(ang) == 3:
                t = np.sort(np.mod(ang, 2 * np.pi))
                dev.append(np.abs(np.degrees(np.diff(np.r_[t, t[0] + 2 * np.pi])) - 120).max())
        return float(np.median(dev))

    assert worst_gap(0.0) > 15 and worst_gap(1.0) < 6
