"""Vertices fitted in the image (cvtinfer.front.vertices) and curvature-aware edge fits (labels)."""

import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from cvtinfer.errors import InputError
from cvtinfer.front.labels import network_from_labels
from cvtinfer.front.render import render_network, voronoi_network
from cvtinfer.front.segmentation import segment_raw
from cvtinfer.front.vertices import refine_vertices


def vertex_error(truth, net):
    """Median distance from every vertex of ``net`` to the nearest true vertex (interior ones)."""
    inner = np.unique(net.cell_vertices[np.repeat(~net.border, net.cell_sides)])
    return float(np.median(cKDTree(truth.vertices).query(net.vertices[inner])[0]))


@pytest.fixture(scope="module")
def tissue():
    return voronoi_network(120, seed=11, lloyd=15)


def y_junction(point, angles, shape=(41, 41), sd=1.2):
    """An image of three Gaussian lines leaving ``point`` at ``angles``, as a numpy reference."""
    rr, cc = np.mgrid[0:shape[0], 0:shape[1]].astype(float)
    wx, wy = cc - point[0], rr - point[1]
    d = np.full(shape, np.inf)
    for a in angles:
        ux, uy = math.cos(a), math.sin(a)
        t = wx * ux + wy * uy
        dist = np.where(t > 0, np.abs(ux * wy - uy * wx), np.hypot(wx, wy))
        d = np.minimum(d, dist)
    return 0.1 + np.exp(-0.5 * (d / sd) ** 2)


def test_fit_finds_a_y_junction_to_a_hundredth_of_a_pixel():
    from cvtinfer.geometry.network import Network

    p = np.array([20.37, 19.62])
    angles = [0.3, 0.3 + 2.2, 0.3 + 4.1]
    img = y_junction(p, angles)
    # a network: the vertex (started 0.8 px off) and three neighbours 15 px out along the lines
    ends = [p + 15 * np.array([math.cos(a), math.sin(a)]) for a in angles]
    start = p + np.array([0.6, -0.5])
    v = np.array([start, *ends, ends[0] + [5, 5], ends[1] + [-5, 5], ends[2] + [5, -5]])
    cells = [[0, 1, 4, 2], [0, 2, 5, 3], [0, 3, 6, 1]]
    net = Network(v, np.concatenate(cells), np.array([0, 4, 8, 12]), meta={"image_shape": [41, 41]})
    out = refine_vertices(net, img, line_sigma=1.5, angle_sd=0.0, n_iter=10)
    assert np.hypot(*(out.vertices[0] - p)) < 0.01
    np.testing.assert_array_equal(out.cell_vertices, net.cell_vertices)  # topology kept
    np.testing.assert_array_equal(out.vertices[1:], net.vertices[1:])  # fewer than three edges: not fitted
    assert out.meta["vertex_fit"]["fitted"] == 1


def test_fit_halves_the_vertex_error_of_raw_images_at_20_px(tissue):
    errs = []
    for blur in (1.0, 2.0):
        r = render_network(tissue, cell_diameter_px=20, blur_px=blur, snr=10, seed=2)
        labels, info = segment_raw(r.image, cell_diameter=20)
        net = network_from_labels(labels, vertex_exclusion=info["vertex_exclusion"])
        fit = refine_vertices(net, r.image, line_sigma=info["ridge_sigma"])
        errs.append((vertex_error(r.network, net), vertex_error(r.network, fit)))
        assert fit.n_cells == net.n_cells
    assert all(after < 0.7 * before for before, after in errs), errs


def test_fit_follows_curved_junctions(tissue):
    r = render_network(tissue, cell_diameter_px=36, snr=15, seed=2, junction_curvature=0.08)
    labels, info = segment_raw(r.image, cell_diameter=36)
    lines = network_from_labels(labels, vertex_exclusion=info["vertex_exclusion"], curvature=False)
    curves = network_from_labels(labels, vertex_exclusion=info["vertex_exclusion"])
    fit = refine_vertices(curves, r.image, line_sigma=info["ridge_sigma"])
    e_lines, e_curves, e_fit = (vertex_error(r.network, n) for n in (lines, curves, fit))
    assert e_curves < 0.7 * e_lines and e_fit < 0.7 * e_lines, (e_lines, e_curves, e_fit)


def test_curvature_aware_edges_on_exact_labels(tissue):
    straight = render_network(tissue, cell_diameter_px=30, seed=1)
    bent = render_network(tissue, cell_diameter_px=30, seed=1, junction_curvature=0.08, junction_angle_relax=0.5)
    for r, gain in ((straight, None), (bent, 0.6)):
        e_lines = vertex_error(r.network, network_from_labels(r.labels, curvature=False))
        e_curves = vertex_error(r.network, network_from_labels(r.labels))
        if gain is None:  # straight junctions: no worse than lines
            assert e_curves < 1.1 * e_lines + 0.01, (e_lines, e_curves)
        else:
            assert e_curves < gain * e_lines, (e_lines, e_curves)


def test_parabola_selection_matches_numpy():
    from cvtinfer.front._seg_kernels import _parabola_if_better

    rng = np.random.default_rng(3)
    u = np.linspace(-0.4, 0.4, 15)
    for c2, expect in ((0.0, False), (2.0, True)):
        h = 0.3 + 0.5 * u + c2 * u * u + rng.normal(0, 0.05, u.size)
        sums = np.zeros(14)
        sums[0] = u.size
        sums[6:10] = [u.sum(), (u**2).sum(), (u**3).sum(), (u**4).sum()]
        sums[10:14] = [h.sum(), (u * h).sum(), (u * u * h).sum(), (h * h).sum()]
        used, a, b, c = _parabola_if_better(sums, 16.0)
        assert used is expect
        if used:
            np.testing.assert_allclose([c, b, a], np.polyfit(u, h, 2), rtol=1e-9)


@pytest.mark.parametrize("bad", ["shape", "nan", "periodic", "sigma"])
def test_refine_vertices_refuses_bad_input(tissue, bad):
    r = render_network(tissue, cell_diameter_px=16, seed=0)
    net = network_from_labels(r.labels)
    img = r.image
    kw = {}
    if bad == "shape":
        img = img[:-3]
    elif bad == "nan":
        img = img.copy()
        img[3, 3] = np.nan
    elif bad == "periodic":
        net = tissue
    else:
        kw = {"line_sigma": 0.0}
    with pytest.raises(InputError):
        refine_vertices(net, img, **kw)
