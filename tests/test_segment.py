"""Segmentation: skeletons and raw stains -> labels, checked against exactly known tissues."""

from __future__ import annotations

import numpy as np
import pytest

from cvtinfer.front._seg_kernels import watershed_levels
from synthetic_tissues import simple_render, voronoi_tissue
from cvtinfer.errors import InputError
from cvtinfer.io.images import ImageInput
from cvtinfer.front.labels import network_from_labels
from cvtinfer.front.segmentation import clean_labels, estimate_cell_diameter, labels_from_skeleton, segment


def _interior_stats(net):
    m = ~net.border
    p = net.cell_perimeter()[m] / np.sqrt(net.cell_area()[m])
    return int(m.sum()), float(p.mean()), float(np.mean(net.cell_sides[m] == 6))


def _skeleton(labels):
    b = np.zeros(labels.shape, bool)
    b[:, 1:] |= labels[:, 1:] != labels[:, :-1]
    b[1:, :] |= labels[1:, :] != labels[:-1, :]
    return b


@pytest.fixture(scope="module")
def tissue():
    return voronoi_tissue(110, (260, 280), seed=7, lloyd=8)


def test_skeleton_cells_are_4_connected_components():
    sk = np.zeros((20, 20), bool)
    for i in range(20):
        sk[i, i] = True  # an 8-connected diagonal line separates two cells under 4-connectivity
    lab, info = labels_from_skeleton(sk)
    assert lab.max() == 2
    assert np.all(lab[sk] == 0)
    assert info["frame"] == (0, 0, 0, 0)


def test_skeleton_to_network_matches_labels(tissue):
    _, labels = tissue
    sk = _skeleton(labels)
    net = network_from_labels(segment(ImageInput.from_array(sk.astype(np.uint8) * 255, kind="skeleton")))
    ref = network_from_labels(labels)
    n, p, p6 = _interior_stats(net)
    nr, pr, p6r = _interior_stats(ref)
    assert abs(n - nr) <= 2
    assert abs(p - pr) < 0.02
    assert abs(p6 - p6r) < 0.05


def test_skeleton_frame_makes_edge_cells_border(tissue):
    _, labels = tissue
    sk = _skeleton(labels)
    framed = sk.copy()
    framed[0, :] = framed[-1, :] = framed[:, 0] = framed[:, -1] = True
    lab, info = labels_from_skeleton(framed)
    assert info["frame"] == (1, 1, 1, 1)
    net = network_from_labels(lab)
    ref = network_from_labels(segment(ImageInput.from_array(sk.astype(np.uint8), kind="skeleton")))
    # the cells along the frame are flagged border just as without the frame
    assert abs(int((~net.border).sum()) - int((~ref.border).sum())) <= 1


def test_skeleton_background_outside_tissue_is_removed(tissue):
    _, labels = tissue
    sk = _skeleton(labels)
    yy, xx = np.mgrid[0:labels.shape[0], 0:labels.shape[1]]
    outside = xx > 200
    sk[outside] = False
    sk[:, 200] = True  # the tissue boundary
    lab, info = labels_from_skeleton(sk)
    assert info["background_regions"] == 1
    assert np.all(lab[:, 202:] == 0)
    net = network_from_labels(lab)
    cx = net.cell_centroid()[:, 0]
    # cells against the background are border cells; none lies outside
    assert cx.max() < 201
    near = cx > 185
    assert net.border[near].all()


def test_clean_labels_keeps_largest_piece():
    lab = np.zeros((10, 10), int)
    lab[:5, :5] = 7
    lab[8:, 8:] = 7  # second, smaller piece of label 7
    lab[:5, 6:] = 3
    out, info = clean_labels(lab)
    assert info["split_pieces"] == 1
    assert set(np.unique(out)) == {0, 1, 2}
    assert np.all(out[8:, 8:] == 0)
    # the order of the original values is kept: 3 -> 1, 7 -> 2
    assert np.all(out[:5, 6:] == 1) and np.all(out[:5, :5] == 2)


def test_clean_labels_keeps_consecutive_ids(tissue):
    _, labels = tissue
    out, _ = clean_labels(labels)
    np.testing.assert_array_equal(out, labels)


def test_cell_diameter_estimate(tissue):
    seeds, labels = tissue
    img = simple_render(labels, snr=5, blur=1.5)
    d = estimate_cell_diameter(img)
    sqrt_a = np.sqrt(labels.size / len(seeds))
    assert 0.85 * sqrt_a < d < 1.3 * sqrt_a


@pytest.mark.parametrize("snr, blur", [(5, 1.5), (20, 0.7)])
def test_raw_segmentation_recovers_tissue(tissue, snr, blur):
    _, labels = tissue
    img = simple_render(labels, snr=snr, blur=blur, seed=3)
    lab, info = segment(ImageInput.from_array(img, kind="raw"), return_info=True)
    assert info["cell_diameter_estimated"]
    assert info["vertex_exclusion"] == pytest.approx(0.5 + info["ridge_sigma"])
    net = network_from_labels(lab, vertex_exclusion=info["vertex_exclusion"])
    ref = network_from_labels(labels)
    n, p, p6 = _interior_stats(net)
    nr, pr, p6r = _interior_stats(ref)
    assert abs(n - nr) <= 0.1 * nr
    assert abs(p - pr) < 0.03
    assert abs(p6 - p6r) < 0.08


def test_raw_with_given_diameter(tissue):
    seeds, labels = tissue
    img = simple_render(labels, snr=10)
    lab, info = segment(ImageInput.from_array(img, kind="raw"), cell_diameter=26.0, return_info=True)
    assert info["cell_diameter"] == 26.0 and not info["cell_diameter_estimated"]
    assert abs(int(lab.max()) - len(seeds)) <= 0.1 * len(seeds)
    assert "warnings" not in info  # 26 px is this tissue's size: nothing to warn about


@pytest.mark.parametrize("factor", [0.3, 3.0])
def test_far_off_given_diameter_is_warned(tissue, factor):
    seeds, labels = tissue
    img = simple_render(labels, snr=10)
    d_img = estimate_cell_diameter(img)
    _, info = segment(ImageInput.from_array(img, kind="raw"), cell_diameter=factor * d_img, return_info=True)
    assert info["cell_diameter_image_estimate"] == pytest.approx(d_img, abs=0.01)
    (warning,) = info["warnings"]
    assert f"{factor:.1f}x the image's own estimate" in warning


def test_watershed_kernel_agrees_with_skimage(tissue):
    from skimage.segmentation import watershed

    _, labels = tissue
    img = simple_render(labels, snr=8)
    elev = ((img - img.min()) / (img.max() - img.min()) * 255).astype(np.int32)
    rng = np.random.default_rng(0)
    markers = np.zeros(labels.shape, np.int32)
    for lab in range(1, labels.max() + 1):
        rr, cc = np.nonzero(labels == lab)
        k = rng.integers(rr.size)
        markers[rr[k], cc[k]] = lab
    ours = watershed_levels(np.ascontiguousarray(elev), markers.copy(), 256)
    ref = watershed(elev, markers, connectivity=1)
    assert np.all(ours > 0)
    assert np.mean(ours == ref) > 0.97


def test_segment_errors():
    with pytest.raises(InputError, match="<array>: labels image has a single label"):
        segment(ImageInput.from_array(np.where(np.eye(20) > 0, 0, 5), kind="labels"))
    sk = np.zeros((20, 20), np.uint8)
    sk[5:8, 5:8] = 255  # a blob, not a network: one region around it
    with pytest.raises(InputError, match="no closed cells"):
        segment(ImageInput.from_array(sk, kind="skeleton"))
    raw = ImageInput.from_array(np.random.default_rng(0).random((40, 40)).astype(np.float32), kind="raw")
    with pytest.raises(InputError, match="cell_diameter must be a positive"):
        segment(raw, cell_diameter=-3)


def test_raw_vertex_exclusion_against_renderer():
    """Rendered tissue, large cells: with the ridge-scale exclusion <p> stays unbiased."""
    from cvtinfer.front import render
    from scipy.spatial import cKDTree

    truth = render.voronoi_network(150, seed=3, lloyd=3)
    r = render.render_network(truth, cell_diameter_px=36, snr=20, blur_px=0.7, seed=1)
    lab, info = segment(ImageInput.from_array(r.image, kind="raw"), return_info=True)
    exact = r.network
    inner = ~exact.border
    p_true = np.mean(exact.cell_perimeter()[inner] / np.sqrt(exact.cell_area()[inner]))

    def mean_p(net):
        d, j = cKDTree(net.cell_centroid()).query(exact.cell_centroid()[inner])
        ok = (d < 3) & ~net.border[j]
        assert ok.sum() > 0.8 * inner.sum()
        jj = j[ok]
        return np.mean(net.cell_perimeter()[jj] / np.sqrt(net.cell_area()[jj]))

    err_default = abs(mean_p(network_from_labels(lab)) - p_true)
    err_excl = abs(mean_p(network_from_labels(lab, vertex_exclusion=info["vertex_exclusion"])) - p_true)
    assert err_excl < 0.015
    assert err_excl <= err_default + 0.002


def test_vertex_exclusion_validated(tissue):
    _, labels = tissue
    with pytest.raises(InputError, match="vertex_exclusion must be a non-negative"):
        network_from_labels(labels, vertex_exclusion=-1)
    assert network_from_labels(labels, vertex_exclusion=2.0).meta["vertex_exclusion"] == 2.0


def test_weak_boundaries_are_merged(tissue):
    from cvtinfer.front.segmentation import _merge_weak

    _, labels = tissue
    ridge = np.zeros(labels.shape, np.float32)
    ridge[_skeleton(labels)] = 1.0
    split = labels.copy()
    # cut cell 5 in two along a line where the ridge image is dark
    rr, cc = np.nonzero(labels == 5)
    mid = int(np.median(cc))
    split[(labels == 5) & (np.arange(labels.shape[1])[None, :] >= mid)] = labels.max() + 1
    merged, n = _merge_weak(split, ridge, 0.35)
    assert n == 1
    assert len(np.unique(merged[labels == 5])) == 1
    assert len(np.unique(merged)) == len(np.unique(labels))


def test_dense_seeds_with_merging_segment_unequal_cells():
    seeds, labels = voronoi_tissue(140, (260, 280), seed=11, lloyd=1)
    img = simple_render(labels, snr=10, blur=1.0, seed=2)
    from cvtinfer.front.segmentation import segment_raw

    dense, info = segment_raw(img, seed_spacing=0.2, seed_smoothing=0.125, weak_boundary=0.35)
    assert info["weak_merged"] >= 0
    ref = network_from_labels(labels)
    net = network_from_labels(dense, vertex_exclusion=info["vertex_exclusion"])
    n, p, _ = _interior_stats(net)
    nr, pr, _ = _interior_stats(ref)
    assert abs(n - nr) <= 0.12 * nr
    assert abs(p - pr) < 0.04


@pytest.mark.parametrize("blur", [1.0, 2.5])
def test_junction_sigma_follows_line_width(tissue, blur):
    from cvtinfer.front.segmentation import junction_sigma

    _, labels = tissue
    line = np.zeros(labels.shape, np.float32)
    line[_skeleton(labels)] = 1.0
    import cv2

    img = cv2.GaussianBlur(line, (0, 0), blur)
    s = junction_sigma(img)
    # a 1-px line blurred by `blur` has a profile s.d. of about sqrt(blur^2 + 1/12)
    assert abs(s - np.sqrt(blur**2 + 1 / 12)) <= 0.35
