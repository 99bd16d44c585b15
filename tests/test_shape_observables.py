"""Cell elongation and the size distribution's shape, against analytic polygons and invariances."""

import numpy as np
import pytest

from cvtinfer.geometry.network import Network
from cvtinfer.geometry.polygon import polygon_inertia, polygon_moments
from cvtinfer.geometry.voronoi import voronoi_tessellation
from cvtinfer.observables.summary import cell_table, elongation, measure


def _affine_ngon(n, a, b, angle):
    t = 2 * np.pi * np.arange(n) / n
    p = np.stack([a * np.cos(t), b * np.sin(t)], axis=1)
    c, s = np.cos(angle), np.sin(angle)
    return p @ np.array([[c, s], [-s, c]])


@pytest.mark.parametrize("n", [3, 6, 12, 64])
@pytest.mark.parametrize("a,b,angle", [(1.0, 1.0, 0.3), (2.0, 1.0, 0.0), (1.5, 0.5, 1.1), (1.0, 3.0, 2.5)])
def test_the_elongation_of_an_affine_regular_polygon_is_exact(n, a, b, angle):
    """A regular n-gon has an isotropic second-moment tensor (n >= 3), so its image under
    diag(a, b) and a rotation has eigenvalues ∝ a², b² and axis along the rotated a."""
    poly = _affine_ngon(n, a, b, angle)
    inertia = polygon_inertia(poly, np.array([0, n]))
    eps, theta = elongation(inertia)
    assert eps[0] == pytest.approx(abs(a * a - b * b) / (a * a + b * b), abs=1e-12)
    if a != b:
        axis = angle if a > b else angle + np.pi / 2
        assert np.angle(np.exp(2j * (theta[0] - axis))) == pytest.approx(0.0, abs=1e-9)
    # the tensor's trace is the polar moment
    assert inertia[0, 0] + inertia[0, 1] == pytest.approx(polygon_moments(poly, np.array([0, n]))[2][0], rel=1e-12)


def test_inertia_matches_a_fine_grid_integral():
    poly = np.array([[0.0, 0.0], [3.0, 0.2], [2.5, 2.0], [0.7, 1.6]])
    g = np.linspace(-0.5, 3.5, 1601)
    X, Y = np.meshgrid(g, g)
    from matplotlib.path import Path

    inside = Path(poly).contains_points(np.stack([X.ravel(), Y.ravel()], 1)).reshape(X.shape)
    dA = (g[1] - g[0]) ** 2
    A = inside.sum() * dA
    cx, cy = (X * inside).sum() * dA / A, (Y * inside).sum() * dA / A
    ref = [((X - cx) ** 2 * inside).sum() * dA, ((Y - cy) ** 2 * inside).sum() * dA, ((X - cx) * (Y - cy) * inside).sum() * dA]
    np.testing.assert_allclose(polygon_inertia(poly, np.array([0, 4]))[0], ref, rtol=5e-3)


def test_elongation_observables_rotate_with_the_tissue():
    pts = np.random.default_rng(2).uniform(0, 12, (150, 2))
    net = voronoi_tessellation(pts)
    c, s = np.cos(0.7), np.sin(0.7)
    rot = Network(net.vertices @ np.array([[c, s], [-s, c]]), net.cell_vertices, net.cell_offsets)
    stretched = Network(net.vertices * [1.4, 1.0], net.cell_vertices, net.cell_offsets)
    a, b, d = measure(net, extended=False), measure(rot, extended=False), measure(stretched, extended=False)
    for k in ("elong_mean", "elong_order", "log_area_skew", "log_area_kurt"):
        assert a[k] == pytest.approx(b[k], rel=1e-9, abs=1e-12), k
    turn = np.radians(b["elong_axis_deg"] - a["elong_axis_deg"] - np.degrees(0.7))
    assert np.angle(np.exp(2j * turn)) == pytest.approx(0.0, abs=1e-9)
    assert d["elong_order"] > 3 * a["elong_order"]
    assert min(d["elong_axis_deg"], 180 - d["elong_axis_deg"]) < 10  # stretched along x
    t = cell_table(stretched)
    assert {"elongation", "elongation_axis_deg"} <= set(t.columns)


def test_two_cell_sizes_show_in_the_log_area_kurtosis():
    rng = np.random.default_rng(5)
    one = np.log(rng.lognormal(0.0, 0.35, 4000))
    two = np.log(np.where(rng.random(4000) < 0.5, 1.0, 4.0) * rng.lognormal(0.0, 0.08, 4000))
    k = lambda x: np.mean((x - x.mean()) ** 4) / x.std() ** 4 - 3.0
    assert abs(k(one)) < 0.2 and k(two) < -1.5  # the statistic the observable computes
