"""The periodic box, rectangular or tilted, against brute force; tilted boxes through the whole
measurement (a lattice written with another basis is the same tissue)."""

import itertools

import numpy as np
import pytest

from cvtinfer.geometry.network import Network
from cvtinfer.geometry.voronoi import voronoi_tessellation
from cvtinfer.observables.summary import measure
from sim.box import FREE, Box, as_space


def _brute_minimum_image(box: Box, d):
    best = None
    for i, j in itertools.product(range(-3, 4), repeat=2):
        c = d + i * np.array([box.lx, 0.0]) + j * np.array([box.xy, box.ly])
        if best is None or np.hypot(*c) < np.hypot(*best) - 1e-12:
            best = c
    return best


@pytest.mark.parametrize("box", [Box(5.0, 3.0), Box(5.0, 3.0, 1.2), Box(4.0, 4.0, -1.9)], ids=str)
def test_minimum_image_of_short_vectors_is_the_nearest_image(box):
    rng = np.random.default_rng(0)
    for _ in range(300):
        d = rng.uniform(-0.4, 0.4, 2) * min(box.lx, box.ly) + rng.integers(-3, 4) * np.array([box.lx, 0]) + \
            rng.integers(-3, 4) * np.array([box.xy, box.ly])
        np.testing.assert_allclose(box.minimum_image(d), _brute_minimum_image(box, d), atol=1e-12)


def test_wrap_lands_in_the_rectangle_and_moves_by_lattice_vectors():
    box = Box(5.0, 3.0, 1.2)
    x = np.random.default_rng(1).uniform(-30, 30, (200, 2))
    w = box.wrap(x)
    assert np.all((w >= 0) & (w < [5.0, 3.0]))
    f = box.fractional(w - x)
    np.testing.assert_allclose(f, np.round(f), atol=1e-9)


def test_lattice_deformation_and_free_space():
    box = Box(4.0, 2.0)
    sheared = box.deformed(np.array([[1.0, 0.25], [0.0, 1.0]]))
    assert (sheared.lx, sheared.ly, sheared.xy) == (4.0, 2.0, 0.5)
    assert sheared.area == pytest.approx(box.area)
    assert as_space(None) is FREE and FREE.minimum_image([9.0, -7.0]).tolist() == [9.0, -7.0]
    assert as_space([4.0, 2.0, 0.5]) == sheared
    with pytest.raises(ValueError):
        Box(-1.0, 2.0)


def test_a_tissue_in_a_tilted_basis_of_its_own_lattice_measures_the_same():
    """(Lx, 0), (Lx, Ly) span the same lattice as (Lx, 0), (0, Ly): every observable agrees."""
    L = 10.0
    pts = np.random.default_rng(3).uniform(0, L, (100, 2))
    net = voronoi_tessellation(pts, box=[L, L])
    tilted = Network(net.vertices, net.cell_vertices, net.cell_offsets, box=[L, L, L])
    a, b = measure(net, extended=False), measure(tilted, extended=False)
    for k in a:
        assert a[k] == pytest.approx(b[k], rel=1e-9, abs=1e-12), k


def test_a_sheared_lattice_of_generators_is_a_cvt():
    """Generators on a lattice commensurate with a tilted box tile it with identical cells whose
    centroids are the generators: Δ_CVT = 0 to round-off."""
    box = Box(6.0, 6.0, 2.0)
    a, b = np.array([1.0, 0.0]), np.array([1.0 / 3.0, 1.0])  # 6 a = box a, 6 b = box b
    pts = np.array([i * a + j * b for i in range(6) for j in range(6)])
    net = voronoi_tessellation(box.wrap(pts), box=box.to_array())
    obs = measure(net, extended=False)
    assert obs["n_cells"] == 36
    assert obs["delta_cvt"] < 1e-9
    assert obs["area_cv"] < 1e-9
