"""Polygon predicates and moments against exact shapes and an independent integration."""

import numpy as np
import pytest

from cvtinfer.geometry.network import Network
from cvtinfer.geometry.polygon import polygon_is_simple, polygon_moments, ring_coordinates


def one(poly):
    p = np.asarray(poly, dtype=float)
    return p, np.array([0, len(p)])


def regular(n, r=1.0, phase=0.3):
    t = phase + 2 * np.pi * np.arange(n) / n
    return np.stack([r * np.cos(t), r * np.sin(t)], axis=1)


def fan_moments(p):
    """Independent reference: split into triangles from vertex 0, integrate each exactly.

    For a triangle with vertices a, b, c: area = cross/2, centroid = mean, and
    ∫|x|² = A (|a|²+|b|²+|c|² + a·b + b·c + c·a) / 6.
    """
    origin = p[0].copy()
    p = p - origin  # integrate about the first vertex (exact shapes far from 0 stay accurate)
    A = J0 = 0.0
    cen = np.zeros(2)
    for k in range(1, len(p) - 1):
        a, b, c = p[0], p[k], p[k + 1]
        ar = 0.5 * ((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))
        A += ar
        cen += ar * (a + b + c) / 3
        J0 += ar * (a @ a + b @ b + c @ c + a @ b + b @ c + c @ a) / 6
    cen /= A
    return A, cen + origin, J0 - A * cen @ cen


@pytest.mark.parametrize(
    "poly",
    [
        regular(3),
        regular(6),
        regular(12, r=2.5),
        [[0, 0], [4, 0], [4, 3], [2, 1], [0, 3]],  # non-convex arrow
        [[10, 10], [11, 10], [11, 12], [10.5, 10.2], [10, 12]],  # non-convex, far from origin
        [[1e6, 1e6], [1e6 + 1, 1e6], [1e6 + 1, 1e6 + 2], [1e6, 1e6 + 2]],  # large offset
    ],
)
def test_moments_match_triangle_fan(poly):
    p, off = one(poly)
    area, cen, polar = polygon_moments(p, off)
    A, c, J = fan_moments(p)
    assert area[0] == pytest.approx(A, rel=1e-12)
    np.testing.assert_allclose(cen[0], c, rtol=1e-12, atol=1e-9)
    assert polar[0] == pytest.approx(J, rel=1e-10)


def test_regular_hexagon_second_moment_is_analytic():
    p, off = one(regular(6, r=np.sqrt(2 / (3 * np.sqrt(3)))))  # unit area
    area, _, polar = polygon_moments(p, off)
    assert area[0] == pytest.approx(1.0, rel=1e-14)
    assert polar[0] == pytest.approx(5 / (18 * np.sqrt(3)), rel=1e-13)


def test_zero_area_polygon_gives_nan_moments_not_inf():
    p, off = one([[0, 0], [1, 0], [2, 0]])
    area, cen, polar = polygon_moments(p, off)
    assert area[0] == 0 and np.isnan(cen).all() and np.isnan(polar).all()


@pytest.mark.parametrize(
    "poly, simple",
    [
        (regular(5), True),
        ([[0, 0], [4, 0], [4, 3], [2, 1], [0, 3]], True),  # concave
        ([[0, 0], [1, 1], [1, 0], [0, 1]], False),  # bow tie
        (regular(5, phase=0)[[0, 2, 4, 1, 3]], False),  # pentagram: all turns left, winds twice
        ([[0, 0], [2, 0], [2, 2], [1, 0], [0, 2]], False),  # vertex touching an edge (pinch)
        ([[0, 0], [2, 0], [1, 1], [2, 2], [0, 2], [1, 1]], False),  # vertex visited twice
        ([[0, 0], [2, 0], [3, 0], [2, 0.0], [2, 2], [0, 2]], False),  # spike folding back
        ([[0, 0], [1, 0], [1, 0], [1, 1], [0, 1]], True),  # zero-length edge is harmless
        ([[0, 0], [1, 0], [1, 0], [0, 0]], False),  # two distinct vertices only
        ([[0, 0], [1, 0], [2, 0]], False),  # collinear triangle (spike)
        ([[0, 0], [1, 0], [2, 0], [2, 1], [0, 1]], True),  # collinear vertex on a straight side
    ],
)
def test_simplicity(poly, simple):
    p, off = one(poly)
    assert polygon_is_simple(p, off).tolist() == [simple]
    assert polygon_is_simple(p[::-1], off).tolist() == [simple]  # orientation does not matter


def test_simplicity_is_per_polygon_in_a_ragged_array():
    polys = [regular(4), [[0, 0], [1, 1], [1, 0], [0, 1]], regular(7), regular(3)]
    coords = np.concatenate([np.asarray(p, float) for p in polys])
    off = np.concatenate([[0], np.cumsum([len(p) for p in polys])])
    assert polygon_is_simple(coords, off).tolist() == [True, False, True, True]


def test_ring_coordinates_unwrap_cells_across_the_box():
    # a unit square straddling the corner of a 4 x 4 periodic box
    sq = np.array([[3.5, 3.5], [4.5, 3.5], [4.5, 4.5], [3.5, 4.5]])
    net = Network.from_polygons([sq], box=[4, 4])
    rel = ring_coordinates(net)
    area, _, polar = polygon_moments(rel, net.cell_offsets)
    assert area[0] == pytest.approx(1.0) and polar[0] == pytest.approx(1 / 6)
    assert polygon_is_simple(rel, net.cell_offsets).all()
