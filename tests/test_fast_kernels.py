"""The faster kernels of the library's views give what the plain ones gave.

``junction_field`` and ``fill_polygons`` (rendering) were made cheaper without changing a bit,
``perturbed_polar`` (``eq_steepness``) by moving a triangulation with edge flips instead of a new
Qhull triangulation per sample, which sums the same regions in another order (round-off, 1e-15
relative). Each is compared here with its definition (the per-pair / per-pixel kernels kept as
``*_reference``, a fresh Qhull diagram in numpy) on hard inputs, and the whole front end is run
both ways on the shipped sample images and on rendered tissues (the same observables, the same
rendered images and rows; ``eq_steepness`` to round-off).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from cvtinfer.front import _render_kernels as K
from cvtinfer.geometry import voronoi as V

SAMPLES = Path(__file__).resolve().parents[1] / "sample_data"


def _perturbed_polar_numpy(vor, delta, need=None):
    """perturbed_polar as it was written in numpy (cvtinfer before the kernels)."""
    n = vor.n_points
    if not vor.space.periodic:
        return V.voronoi_of_centroids(vor.points + delta).region_moments()[2]
    tiled = vor.tiled + delta[vor.tiled_id]
    tri = V.triangulate(tiled, "eq_steepness")
    simp = np.ascontiguousarray(tri.simplices, dtype=np.int64)
    simp = V._ccw(tiled, simp[(simp < n).any(axis=1)])
    cc = V._circumcentres(tiled[simp])
    rad = np.hypot(*(cc - tiled[simp[:, 0]]).T)
    m = vor._margin - np.abs(delta).max()
    if not (np.all(np.isfinite(cc)) and np.all(cc - rad[:, None] >= -m)
            and np.all(cc + rad[:, None] <= np.array([vor.space.lx, vor.space.ly]) + m)):
        return V.voronoi_of_centroids(vor.points + delta, box=vor.space).region_moments()[2]
    missing = np.ones(n, bool)
    missing[simp[simp < n]] = False
    return V.region_moments(tiled, simp, cc, n, missing)[2]


def assert_same_polar(a, b):
    """Identical unbounded (NaN) regions, the same moments to round-off."""
    np.testing.assert_array_equal(np.isnan(a), np.isnan(b))
    np.testing.assert_allclose(a[np.isfinite(a)], b[np.isfinite(b)], rtol=1e-12, atol=0)


def assert_same_row(fast, ref):
    """The same observables, ``eq_steepness`` (summed over flipped triangulations) to round-off."""
    assert list(fast) == list(ref)
    for key in fast:
        if key == "eq_steepness":
            assert fast[key] == pytest.approx(ref[key], rel=1e-9, abs=1e-13), key
        else:
            assert fast[key] == ref[key] or (fast[key] != fast[key] and ref[key] != ref[key]), key


@pytest.fixture
def reference_kernels(monkeypatch):
    """Swap the fast kernels for their definitions and the lean image measurement for measure_image
    (the code as it was)."""
    import cvtinfer.front.measurement as M
    import cvtinfer.observables.quantizer as Q

    def use():
        monkeypatch.setattr(K, "junction_field", K.junction_field_reference)
        monkeypatch.setattr(K, "fill_polygons", K.fill_polygons_reference)
        monkeypatch.setattr(Q, "perturbed_polar", _perturbed_polar_numpy)
        # library views measured through the user's front door, the per-cell table included
        monkeypatch.setattr(M, "image_observables", lambda image, kind: M.measure_image(image, kind=kind).observables)

    return use


# ---------------------------------------------------------------------------- kernels
def _random_segments(rng, n, h, w, *, short=False):
    x0 = rng.uniform(-5, w + 5, n)
    y0 = rng.uniform(-5, h + 5, n)
    length = rng.uniform(0, 2.0, n) if short else rng.uniform(0, 15, n)
    ang = rng.uniform(0, 2 * np.pi, n)
    seg = np.stack([x0, y0, x0 + length * np.cos(ang), y0 + length * np.sin(ang)], 1)
    seg[::7, 2:] = seg[::7, :2]  # zero-length pieces
    seg[1::11] = seg[::11][: len(seg[1::11])]  # exact duplicates: ties for the nearest segment
    seg[::5] = np.round(seg[::5])  # endpoints on pixel centres
    return np.ascontiguousarray(seg)


@pytest.mark.parametrize("case", range(6))
def test_junction_field_is_the_per_pair_kernel(case):
    rng = np.random.default_rng(case)
    h, w = 37 + 5 * case, 41
    segs = _random_segments(rng, 60 + 20 * case, h, w, short=case % 2 == 0)
    bright = rng.lognormal(0, 0.6, len(segs))
    bright[::9] = 0.0  # dark junctions
    sigma = rng.uniform(0.3, 3.5, len(segs))
    width = [0.2, 1.0, 1.5, 3.0, 0.5, 2.0][case]  # a thin line under a wide blur: tiny g(0)
    reach = 0.5 * width + 3.5 * sigma.max() + 0.5
    shape = np.array([h, w], np.int64)
    d_ref, s_ref = K.junction_field_reference(shape, segs, bright, width, sigma, reach)
    d, s = K.junction_field(shape, segs, bright, width, sigma, reach)
    np.testing.assert_array_equal(d, d_ref)
    np.testing.assert_array_equal(s, s_ref)
    assert (s > 0).sum() > 0.3 * h * w  # the case is not empty


def test_junction_field_skips_most_evaluations_yet_is_exact_on_a_rendering():
    from cvtinfer.front.render import render_network, voronoi_network

    net = voronoi_network(40, seed=3, lloyd=3)
    kw = dict(cell_diameter_px=18, blur_px=1.6, junction_curvature=0.1, psf_anisotropy=0.3, psf_angle_deg=30.0,
              seed=4)
    fast = render_network(net, **kw)
    import cvtinfer.front._render_kernels as mod

    orig = mod.junction_field
    try:
        mod.junction_field = mod.junction_field_reference
        ref = render_network(net, **kw)
    finally:
        mod.junction_field = orig
    np.testing.assert_array_equal(fast.image, ref.image)
    np.testing.assert_array_equal(fast.labels, ref.labels)


def _random_polygon(rng, cx, cy, r, n, concave):
    ang = np.sort(rng.uniform(0, 2 * np.pi, n))
    rad = r * (rng.uniform(0.3, 1.0, n) if concave else np.ones(n))
    return np.stack([cx + rad * np.cos(ang), cy + rad * np.sin(ang)], 1)


@pytest.mark.parametrize("case", range(4))
def test_fill_polygons_is_the_per_pixel_test(case):
    rng = np.random.default_rng(10 + case)
    h, w = 50, 47
    polys = [_random_polygon(rng, *rng.uniform(-5, 52, 2), rng.uniform(1, 14), int(rng.integers(3, 40)), case % 2 == 1)
             for _ in range(25)]
    if case >= 2:  # vertices and horizontal edges exactly on pixel rows and centres
        polys = [np.round(p) for p in polys]
        polys.append(np.array([[3.0, 3.0], [20.0, 3.0], [20.0, 10.0], [10.0, 10.0], [10.0, 6.0], [3.0, 6.0]]))
    xy = np.ascontiguousarray(np.concatenate(polys))
    offsets = np.concatenate([[0], np.cumsum([len(p) for p in polys])]).astype(np.int64)
    values = np.arange(1, len(polys) + 1, dtype=np.int32)
    a = K.fill_polygons(np.zeros((h, w), np.int32), xy, offsets, values)
    b = K.fill_polygons_reference(np.zeros((h, w), np.int32), xy, offsets, values)
    np.testing.assert_array_equal(a, b)
    assert (a > 0).sum() > 100


@pytest.mark.parametrize("box", [None, (9.0, 8.0), (9.0, 8.0, 2.5)])
def test_perturbed_polar_is_the_numpy_form(box):
    rng = np.random.default_rng(0)
    pts = rng.random((72, 2)) * np.array([9.0, 8.0])
    vor = V.voronoi_of_centroids(pts, box=box)
    for k in range(12):
        delta = rng.standard_normal(pts.shape) * 0.05 * (1 + k % 4)
        assert_same_polar(V.perturbed_polar(vor, delta), _perturbed_polar_numpy(vor, delta))


def test_perturbed_polar_is_the_numpy_form_on_a_lattice():
    # collinear hull points of an open lattice: flat triangles, NaN regions
    g = np.stack(np.meshgrid(np.arange(7.0) + 0.5, np.arange(6.0) + 0.5), -1).reshape(-1, 2)
    vor = V.voronoi_of_centroids(g)
    for delta in (np.zeros_like(g), 1e-3 * np.random.default_rng(1).standard_normal(g.shape)):
        assert_same_polar(V.perturbed_polar(vor, delta), _perturbed_polar_numpy(vor, delta))
    assert np.isnan(V.perturbed_polar(vor, np.zeros_like(g))).any()


def _tissue_like(n=196, seed=0, box=True):
    rng = np.random.default_rng(seed)
    side = np.sqrt(n)
    pts = rng.random((n, 2)) * side
    for _ in range(8):  # a few Lloyd steps: centroids of a tissue, not a Poisson cloud
        pts = V.voronoi_of_centroids(pts, box=[side, side]).region_moments()[1] % side
    return pts, ([side, side] if box else None)


@pytest.mark.parametrize("periodic", [True, False])
def test_lawson_flips_end_at_the_delaunay_triangulation(periodic):
    from scipy.spatial import Delaunay

    from cvtinfer.geometry import _voronoi_kernels as VK

    pts, box = _tissue_like(box=periodic)
    vor = V.voronoi_of_centroids(pts, box=box)
    ext, simp0, nbr0 = V._flip_base(vor)
    moved = ext.copy()
    moved[: len(vor.tiled)] += 0.08 * np.random.default_rng(1).standard_normal((vor.n_points, 2))[vor.tiled_id]
    status, simp, nbr = VK.lawson_flips(moved, simp0, nbr0, 10 * len(simp0))
    assert status == 0
    assert not np.array_equal(np.sort(simp, axis=1), np.sort(simp0, axis=1))  # it did flip
    # every triangle counter-clockwise, its circumcircle empty of every other point (brute force)
    a, b, c = (moved[simp[:, k]] for k in range(3))
    assert np.all((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]) > 0)
    cc = V._circumcentres(moved[simp])
    r2 = ((cc - a) ** 2).sum(1)
    d2 = ((moved[None, :, :] - cc[:, None, :]) ** 2).sum(-1)
    d2[np.arange(len(simp))[:, None], simp] = np.inf
    assert np.all(d2 >= r2[:, None] * (1 - 1e-9))
    # the same triangles as Qhull's
    ref = Delaunay(moved).simplices
    assert {tuple(sorted(t)) for t in simp} == {tuple(sorted(t)) for t in ref}
    # neighbours consistent: the triangle opposite corner k shares the other two corners and points
    # back; the only edges without one are the ring's own
    p = len(vor.tiled)
    for t in range(len(simp)):
        for k in range(3):
            u = nbr[t, k]
            edge = {simp[t, (k + 1) % 3], simp[t, (k + 2) % 3]}
            if u >= 0:
                assert edge <= set(simp[u]) and t in nbr[u]
            else:
                assert min(edge) >= p
    assert (nbr < 0).sum() == len(moved) - p  # one boundary edge per ring point


def test_lawson_flips_give_up_after_max_flips():
    from cvtinfer.geometry import _voronoi_kernels as VK

    pts, _ = _tissue_like(n=64, box=False)
    vor = V.voronoi_of_centroids(pts)
    ext, simp0, nbr0 = V._flip_base(vor)
    moved = ext.copy()
    moved[:64] += 0.1 * np.random.default_rng(3).standard_normal((64, 2))
    assert VK.lawson_flips(moved, simp0, nbr0, 10_000)[0] == 0
    assert VK.lawson_flips(moved, simp0, nbr0, 0)[0] == 2  # it needed flips, and was allowed none


@pytest.mark.parametrize("offset,scale", [(1e7, 1.0), (0.0, 1e-3), (-3e4, 50.0)])
def test_flips_hold_far_from_the_origin_and_at_any_scale(offset, scale):
    pts, box = _tissue_like(n=100, box=False)
    pts = offset + scale * pts
    vor = V.voronoi_of_centroids(pts)
    for seed in range(3):
        d = 0.05 * scale * np.random.default_rng(seed).standard_normal(pts.shape)
        assert V._flipped(vor, d) is not None
        assert_same_polar(V.perturbed_polar(vor, d), _perturbed_polar_numpy(vor, d))
    pb, bb = _tissue_like(n=100, box=True)
    vb = V.voronoi_of_centroids(scale * pb, box=[scale * bb[0], scale * bb[1]])
    d = 0.05 * scale * np.random.default_rng(9).standard_normal(pb.shape)
    assert_same_polar(V.perturbed_polar(vb, d), _perturbed_polar_numpy(vb, d))


def test_need_is_a_mask_of_the_generators():
    from cvtinfer.errors import InputError

    pts, _ = _tissue_like(n=64, box=False)
    vor = V.voronoi_of_centroids(pts)
    with pytest.raises(InputError, match="need must be"):
        V.perturbed_polar(vor, np.zeros_like(pts), need=np.ones(3, bool))


def test_strict_hull_is_scipys_and_leaves_collinear_points_out():
    from scipy.spatial import ConvexHull

    from cvtinfer.geometry import _voronoi_kernels as VK

    rng = np.random.default_rng(2)
    for n in (3, 10, 200):
        p = rng.random((n, 2))
        mask = VK.strict_hull(p, np.lexsort((p[:, 1], p[:, 0])))
        assert set(np.flatnonzero(mask)) == set(ConvexHull(p).vertices)
    sq = np.array([[0, 0], [1, 0], [2, 0], [2, 2], [0, 2], [1, 1]], float)  # (1, 0) on an edge
    assert np.flatnonzero(VK.strict_hull(sq, np.lexsort((sq[:, 1], sq[:, 0])))).tolist() == [0, 2, 3, 4]


@pytest.mark.parametrize("box", [True, False])
def test_eq_steepness_needs_no_qhull_per_sample_on_a_tissue(box, monkeypatch):
    from cvtinfer.observables import quantizer as Q

    pts, b = _tissue_like(box=box)
    vor = V.voronoi_of_centroids(pts, box=b)
    calls = []
    real = V.triangulate
    monkeypatch.setattr(V, "triangulate", lambda p, what: calls.append(len(p)) or real(p, what))
    side = np.sqrt(len(pts))
    inner = np.all((pts > 1.5) & (pts < side - 1.5), axis=1)  # open: the cells an image would use
    which = None if box else inner
    fast = Q.eq_steepness(pts, box=b, vor=vor, pairs=4, which=which)
    assert len(calls) == 1  # the ghost-ringed base triangulation, then 8 samples by flips alone
    monkeypatch.setattr(Q, "perturbed_polar", _perturbed_polar_numpy)
    ref = Q.eq_steepness(pts, box=b, vor=vor, pairs=4, which=which)
    assert fast[0] == pytest.approx(ref[0], rel=1e-10) and fast[1:] == ref[1:]


def test_regions_not_needed_may_be_left_unknown_the_needed_ones_are_exact():
    pts, _ = _tissue_like(box=False)
    vor = V.voronoi_of_centroids(pts)
    side = np.sqrt(len(pts))
    inner = np.all((pts > 1.5) & (pts < side - 1.5), axis=1)
    d = 0.05 * np.random.default_rng(6).standard_normal(pts.shape)
    ref = _perturbed_polar_numpy(vor, d)
    part = V.perturbed_polar(vor, d, need=inner)
    assert_same_polar(part[inner], ref[inner])
    assert np.all(np.isnan(part[np.isnan(ref)]))  # unbounded stays unbounded
    assert_same_polar(V.perturbed_polar(vor, d), ref)  # everything needed: rebuilt where unsure


def test_perturbed_polar_rebuilds_where_flips_cannot_be_trusted():
    rng = np.random.default_rng(4)
    pts, box = _tissue_like(n=64, box=False)
    vor = V.voronoi_of_centroids(pts)
    big = rng.standard_normal(pts.shape) * 0.6  # moves of half a cell: triangles turn over
    assert V._flipped(vor, big) is None  # even in 4 steps: Qhull rebuilds it
    assert_same_polar(V.perturbed_polar(vor, big), _perturbed_polar_numpy(vor, big))
    # exact duplicates: Qhull leaves one out, so there is no base to flip from
    dup = np.concatenate([pts, pts[:3]])
    vd = V.voronoi_of_centroids(dup)
    assert V._flip_base(vd) is None
    d = 0.01 * rng.standard_normal(dup.shape)
    assert_same_polar(V.perturbed_polar(vd, d), _perturbed_polar_numpy(vd, d))
    # a move that turns a triangle over in one go is made in steps
    from cvtinfer.geometry import _voronoi_kernels as VK

    ext, simp0, nbr0 = V._flip_base(vor)
    stepped = 0
    for seed in range(40):
        d = np.random.default_rng(seed).standard_normal(pts.shape) * 0.25
        moved = ext.copy()
        moved[:64] += d
        if VK.lawson_flips(moved, simp0, nbr0, 4 * len(simp0))[0] == 1 and V._flipped(vor, d) is not None:
            stepped += 1
            assert_same_polar(V.perturbed_polar(vor, d), _perturbed_polar_numpy(vor, d))
    assert stepped > 0


# ---------------------------------------------------------------------------- front end, both ways
@pytest.mark.parametrize("name,kind", [("synthetic_raw.tif", "raw"), ("synthetic_labels.tif", "labels"),
                                       ("synthetic_fluid_skeleton.png", "skeleton")])
def test_sample_images_measure_the_same(name, kind, reference_kernels):
    from cvtinfer.front.measurement import measure_image

    fast = measure_image(SAMPLES / name, kind=kind)
    reference_kernels()
    ref = measure_image(SAMPLES / name, kind=kind)
    assert_same_row(fast.observables, ref.observables)
    assert fast.cells.equals(ref.cells)


def test_library_views_measure_the_same(reference_kernels):
    from cvtinfer.calibration.nuisance import DEFAULT_PRIOR
    from cvtinfer.calibration.views import View, measure_views
    from cvtinfer.front.render import voronoi_network

    net = voronoi_network(100, seed=5, lloyd=2)
    draws = DEFAULT_PRIOR.values([0.5] * len(DEFAULT_PRIOR.tissue) + [0.15, 0.7] * 16)["views"]
    views = [View("exact")] + [View(f"img{i}", **{k: v for k, v in d.items() if k in ("cell_diameter_px", "snr", "blur_px",
                               "junction_width_px")}, extra=tuple((k, v) for k, v in d.items()
                               if k not in ("cell_diameter_px", "snr", "blur_px", "junction_width_px")))
                               for i, d in enumerate(draws)]
    fast = measure_views(net, views, 17)
    reference_kernels()
    ref = measure_views(net, views, 17)
    assert [r["input"] for r in fast] == ["network", "raw", "labels", "raw", "labels"]
    assert len(fast) == len(ref)
    for a, b in zip(fast, ref):
        assert_same_row(a, b)
    assert all(math.isfinite(r["eq_steepness"]) for r in fast)


@pytest.mark.parametrize("kind", ["raw", "labels", "skeleton"])
def test_image_observables_are_measure_images(kind):
    from cvtinfer.front.measurement import image_observables, measure_image
    from cvtinfer.front.render import render_network, voronoi_network

    r = render_network(voronoi_network(60, seed=2, lloyd=4), cell_diameter_px=22, snr=6, junction_curvature=0.08,
                       seed=3)
    image = {"raw": r.image, "labels": r.labels, "skeleton": r.skeleton}[kind]
    full = measure_image(image, kind=kind).observables
    lean = image_observables(image, kind=kind)
    assert list(lean) == list(full) and lean == full
    assert "mean_area" in lean


def test_image_observables_refuse_what_measure_image_refuses():
    from cvtinfer.errors import InputError
    from cvtinfer.front.measurement import image_observables, measure_image

    flat = np.zeros((40, 40), np.int32)
    flat[5:35, 5:35] = 1  # one cell touching nothing but background: no complete cell
    with pytest.raises(InputError):
        measure_image(flat, kind="labels")
    with pytest.raises(InputError):
        image_observables(flat, kind="labels")
    with pytest.raises(InputError, match="kind"):
        image_observables(flat, kind="auto")
