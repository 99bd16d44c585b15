"""Size-topology couplings and junction angles (``area_n_corr``, ``lewis_slope``,
``area_excess_corr``, ``angle_dev``) against plain loops over scipy Voronoi tilings."""

import numpy as np
import pytest

from cvtinfer.geometry.network import Network
from cvtinfer.observables.summary import cell_table, measure, regular_shape_index

from test_observables import flower, honeycomb, lloyd, plain_stats

KEYS = ("area_n_corr", "lewis_slope", "area_excess_corr", "angle_dev")


def plain_angles(polys, keep=None, box=None):
    """|corner angle - 120| at every vertex shared by exactly three of the polygons (unwrapped, CCW).

    Vertices are matched by their rounded coordinates (modulo ``box``), independently of the
    network's own vertex bookkeeping; ``keep`` optionally names the polygons whose junctions count.
    """
    polys = [np.asarray(v, float) for v in polys]
    corners = {}
    for c, v in enumerate(polys):
        for k in range(len(v)):
            a = v[k - 1] - v[k]
            b = v[(k + 1) % len(v)] - v[k]
            ang = np.degrees(np.arctan2(b[0] * a[1] - b[1] * a[0], a @ b)) % 360.0  # from b to a, CCW
            key = np.round(v[k] if box is None else np.mod(v[k], box), 6)
            if box is not None:
                key = np.where(np.isclose(key, np.round(box, 6)), 0.0, key)
            corners.setdefault(tuple(key + 0.0), []).append((c, ang))
    out = []
    for entries in corners.values():
        cells = [c for c, _ in entries]
        if len(entries) == 3 and (keep is None or all(keep[c] for c in cells)):
            out += [abs(a - 120.0) for _, a in entries]
    return np.array(out)


def test_honeycomb_has_no_coupling_and_regular_angles():
    obs = measure(honeycomb(8, 8, shift=(0.2, 0.1)), extended=False)
    assert obs["area_n_corr"] == 0.0 and obs["lewis_slope"] == 0.0 and obs["area_excess_corr"] == 0.0
    assert obs["angle_dev"] == pytest.approx(0.0, abs=1e-9)


def test_square_lattice_has_no_three_cell_junction():
    n = 6
    polys = [np.array([[i, j], [i + 1, j], [i + 1, j + 1], [i, j + 1]], float) for i in range(n) for j in range(n)]
    obs = measure(Network.from_polygons(polys, box=[n, n]), extended=False)
    assert obs["angle_dev"] == 0.0 and obs["area_n_corr"] == 0.0 and obs["lewis_slope"] == 0.0


@pytest.mark.parametrize("iterations", [0, 3])
def test_voronoi_tiling_matches_plain_numpy(iterations):
    polys, box = lloyd(100, iterations, seed=11)
    obs = measure(Network.from_polygons(polys, box=box), extended=False)
    p, n = plain_stats(polys)
    area = np.array([0.5 * abs(np.sum(v[:, 0] * np.roll(v[:, 1], -1) - np.roll(v[:, 0], -1) * v[:, 1]))
                     for v in polys])
    assert obs["area_n_corr"] == pytest.approx(np.corrcoef(np.log(area), n)[0, 1], abs=1e-9)
    assert obs["lewis_slope"] == pytest.approx(np.polyfit(n, area / area.mean(), 1)[0], abs=1e-9)
    p_reg = np.sqrt(4 * n * np.tan(np.pi / n))
    assert obs["area_excess_corr"] == pytest.approx(np.corrcoef(np.log(area), p - p_reg)[0, 1], abs=1e-9)
    # every vertex of a Voronoi tiling of random points is a three-cell junction
    ref = plain_angles(polys, box=box)
    assert ref.size == 3 * (2 * len(polys))  # Euler: V = 2N on a torus
    assert obs["angle_dev"] == pytest.approx(np.median(ref), abs=1e-9)
    assert obs["area_n_corr"] > 0.3  # Lewis's law holds for Poisson-Voronoi cells


def test_open_network_uses_only_junctions_between_used_cells():
    # a 7-gon inside three rings of quads; the outer ring is border, so its junctions do not count
    net = flower(7, rings=3)
    obs = measure(net, extended=False)
    used = cell_table(net).used.to_numpy()
    polys = [net.vertices[net.cell(c)] for c in range(net.n_cells)]
    ref = plain_angles(polys, keep=used)
    assert ref.size == 3 * 7  # the centre's corners, each shared with two quads of the first ring
    assert obs["angle_dev"] == pytest.approx(np.median(ref), abs=1e-9)


def test_couplings_of_an_open_network_use_its_used_cells_only():
    net = flower(7, rings=3)
    obs = measure(net, extended=False)
    t = cell_table(net)
    u = t[t.used]
    la, n = np.log(u.area.to_numpy()), u.n_sides.to_numpy().astype(float)
    assert obs["area_n_corr"] == pytest.approx(np.corrcoef(la, n)[0, 1], abs=1e-9)
    assert obs["lewis_slope"] == pytest.approx(np.polyfit(n, u.area / u.area.mean(), 1)[0], abs=1e-9)
    excess = u.shape_index.to_numpy() - np.sqrt(4 * n * np.tan(np.pi / n))
    assert obs["area_excess_corr"] == pytest.approx(np.corrcoef(la, excess)[0, 1], abs=1e-9)


def test_regular_shape_index():
    assert regular_shape_index(6) == pytest.approx(np.sqrt(8 * np.sqrt(3)), rel=1e-14)
    assert regular_shape_index(4) == pytest.approx(4.0, rel=1e-14)
    assert regular_shape_index(3) == pytest.approx(np.sqrt(12 * np.sqrt(3)), rel=1e-14)
    with pytest.raises(ValueError, match="at least 3 sides"):
        regular_shape_index(2)


def test_stretch_couples_size_to_topology_in_a_polydisperse_solid():
    """The physics the features are for: at fixed preparation, stretch raises the Lewis coupling."""
    sim = pytest.importorskip("sim")
    base = sim.scenes.static(p0=3.75, e=0.0, seed=3).replace(tissue=(sim.AreaPolydispersity(0.35),), start="voronoi")
    corr = []
    for e in (0.0, 0.45):
        tissue = sim.simulate(base.replace(phases=sim.scenes.static(p0=3.75, e=e, seed=3).phases))
        corr.append(measure(Network.from_tissue(tissue), extended=False)["area_n_corr"])
    assert corr[1] > corr[0] + 0.1


def test_couplings_are_inference_features_and_angles_only_a_descriptor():
    from cvtinfer.inference.features import select_features
    from cvtinfer.observables.summary import OBSERVABLES

    chosen = select_features(list(OBSERVABLES))
    assert {"area_n_corr", "lewis_slope", "area_excess_corr"} <= set(chosen)
    assert "angle_dev" in OBSERVABLES and "angle_dev" not in chosen
