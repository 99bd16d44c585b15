"""Shape-anisotropy observables against analytic polygons, independent loops and rotated copies:
every tensor turns with the tissue, every scalar stays."""

import math

import numpy as np
import pytest

from cvtinfer.geometry.network import Network
from cvtinfer.geometry.voronoi import voronoi_tessellation
from cvtinfer.observables.anisotropy import ANISOTROPY_OBSERVABLES, DIRECTIONAL, shape_functions
from cvtinfer.observables.summary import OBSERVABLES, cell_table, measure

SCALARS = [k for k in ANISOTROPY_OBSERVABLES if k not in DIRECTIONAL] + ["elong_mean", "elong_order"]
AXES = [k for k in DIRECTIONAL if k.endswith("_deg")]


def _polygon(n, a=1.0, b=1.0, angle=0.0, phase=0.0):
    t = phase + 2 * np.pi * np.arange(n) / n
    p = np.stack([a * np.cos(t), b * np.sin(t)], axis=1)
    c, s = np.cos(angle), np.sin(angle)
    return p @ np.array([[c, s], [-s, c]])


def _one_cell(poly):
    return Network(poly, np.arange(len(poly)), [0, len(poly)])


@pytest.mark.parametrize("n", [3, 4, 5, 6, 8, 12])
@pytest.mark.parametrize("p", [2, 3, 4, 6])
def test_a_regular_polygon_has_unit_or_zero_shape_functions(n, p):
    """Σ_v z_v^p vanishes over a regular n-gon unless n divides p (then |γ_p| = 1)."""
    g = shape_functions(_one_cell(_polygon(n, phase=0.37)), p)[0]
    assert abs(g) == pytest.approx(1.0 if p % n == 0 else 0.0, abs=1e-12)
    if p % n == 0:  # γ_p = e^{i p φ_0}: the polygon's orientation, p-fold
        assert np.angle(g * np.exp(-1j * p * 0.37)) == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("a,b,angle", [(2.0, 1.0, 0.0), (1.0, 1.6, 0.4), (1.3, 0.7, 2.2)])
def test_gamma2_of_an_affine_regular_polygon(a, b, angle):
    """Vertices (a cos t, b sin t), turned by `angle`: γ2 = (a² − b²)/(a² + b²) e^{2i angle} (n >= 3)."""
    g = shape_functions(_one_cell(_polygon(16, a, b, angle)), 2)[0]
    assert g == pytest.approx((a * a - b * b) / (a * a + b * b) * np.exp(2j * angle), abs=1e-12)


def test_only_corners_count_as_vertices():
    """A point in the middle of an edge (two cells meet) is not a vertex of the shape function."""
    sq = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]])
    split = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]])
    a = shape_functions(_one_cell(sq), 2)[0]
    b = shape_functions(_one_cell(split), 2, corners=np.array([True, False, True, True, True]))[0]
    assert a == pytest.approx(0.0, abs=1e-15) and b == pytest.approx(0.0, abs=1e-15)
    assert abs(shape_functions(_one_cell(split), 2)[0]) > 0.05  # counted, the midpoint would bias it


def _tissue(seed=3, n=160, box=None):
    rng = np.random.default_rng(seed)
    L = math.sqrt(n)
    pts = rng.uniform(0, L, (n, 2))
    for _ in range(3):
        pts = np.asarray(voronoi_tessellation(pts, box=[L, L]).cell_centroid())
    return voronoi_tessellation(pts, box=box if box is not None else None), L


def test_tissue_shape_functions_against_a_plain_loop():
    net, _ = _tissue()
    obs = measure(net, extended=False)
    used = cell_table(net)["used"].to_numpy()
    g2, g6 = [], []
    for c in np.flatnonzero(used):
        xy = net.cell_coordinates(c)
        z = (xy[:, 0] - xy[:, 0].mean()) + 1j * (xy[:, 1] - xy[:, 1].mean())
        g2.append(np.sum(z ** 2) / np.sum(np.abs(z) ** 2))
        g6.append(np.sum(z ** 6) / np.sum(np.abs(z) ** 6))
    g2, g6 = np.array(g2), np.array(g6)
    assert obs["gamma2_mean"] == pytest.approx(np.abs(g2).mean(), rel=1e-12)
    assert obs["gamma6_mean"] == pytest.approx(np.abs(g6).mean(), rel=1e-12)
    assert obs["gamma2_order"] == pytest.approx(abs(g2.mean()), rel=1e-10)
    assert obs["gamma6_order"] == pytest.approx(abs(g6.mean()), rel=1e-10)


def test_edge_nematic_and_shape_tensor_against_plain_loops():
    net, _ = _tissue(seed=5)
    obs = measure(net, extended=False)
    t = cell_table(net)
    used = t["used"].to_numpy()
    # junctions of used cells, each once, length-weighted
    num, den, seen = 0j, 0.0, set()
    for c in np.flatnonzero(used):
        idx = net.cell(c)
        for i, j in zip(idx, np.roll(idx, -1)):
            if (j, i) in seen:
                continue
            seen.add((i, j))
            z = complex(*(net.vertices[j] - net.vertices[i]))
            num, den = num + z * z / abs(z), den + abs(z)
    assert obs["edge_order"] == pytest.approx(abs(num / den), rel=1e-10)
    # mean shape tensor <I / A²> from a fine-grid-free closed form: I of each polygon by triangles
    m = np.zeros(3)
    for c in np.flatnonzero(used):
        xy = net.cell_coordinates(c)
        cx, cy = t.centroid_x[c], t.centroid_y[c]
        ixx = iyy = ixy = area = 0.0
        for (x0, y0), (x1, y1) in zip(xy - [cx, cy], np.roll(xy, -1, axis=0) - [cx, cy]):
            cr = x0 * y1 - x1 * y0  # triangle (centroid, v0, v1): second moments of a triangle at the origin
            area += cr / 2
            ixx += cr * (x0 * x0 + x0 * x1 + x1 * x1) / 12
            iyy += cr * (y0 * y0 + y0 * y1 + y1 * y1) / 12
            ixy += cr * (2 * x0 * y0 + x0 * y1 + x1 * y0 + 2 * x1 * y1) / 24
        m += np.array([ixx, iyy, ixy]) / area ** 2
    lam = np.linalg.eigvalsh([[m[0], m[2]], [m[2], m[1]]])
    assert obs["shape_log_ratio"] == pytest.approx(0.5 * np.log(lam[1] / lam[0]), rel=1e-9)


@pytest.mark.parametrize("angle", [0.3, 1.2, 2.9, -0.7])
def test_tensors_turn_with_the_tissue_and_scalars_stay(angle):
    net, _ = _tissue(seed=7)
    stretched = Network(net.vertices * [1.25, 0.9], net.cell_vertices, net.cell_offsets)
    c, s = np.cos(angle), np.sin(angle)
    turned = Network(stretched.vertices @ np.array([[c, s], [-s, c]]) * 3.1 + [40.0, -7.0], net.cell_vertices,
                     net.cell_offsets)
    a, b = measure(stretched, extended=False), measure(turned, extended=False)
    for k in SCALARS:
        assert b[k] == pytest.approx(a[k], rel=1e-8, abs=1e-12), k
    for k in AXES:
        turn = np.radians(b[k] - a[k]) - angle
        assert np.angle(np.exp(2j * turn)) == pytest.approx(0.0, abs=1e-8), k
    qa, qb = complex(a["elong_qxx"], a["elong_qxy"]), complex(b["elong_qxx"], b["elong_qxy"])
    assert qb == pytest.approx(qa * np.exp(2j * angle), abs=1e-12)
    # a stretch along x shows along x in every axis, and as a positive along-projection of the junctions
    for k in AXES:
        assert min(a[k], 180 - a[k]) < 12, k
    assert a["edge_q_along"] > 0.02 and a["shape_log_ratio"] > 0.1


def test_an_affine_stretch_moves_the_mean_shape_tensor_exactly():
    """M = <I/A²> becomes F M F^T / det F under a uniform F: the log ratio follows in closed form."""
    L = math.sqrt(160)
    rng = np.random.default_rng(11)
    pts = rng.uniform(0, L, (160, 2))
    for _ in range(3):
        pts = np.asarray(voronoi_tessellation(pts, box=[L, L]).cell_centroid())
    per = voronoi_tessellation(pts, box=[L, L])
    fx, fy = 1.4, 0.85
    wide = Network(per.vertices * [fx, fy], per.cell_vertices, per.cell_offsets, box=[L * fx, L * fy])
    t = cell_table(per)
    from cvtinfer.geometry.polygon import polygon_inertia, ring_coordinates

    I = polygon_inertia(ring_coordinates(per), np.asarray(per.cell_offsets))
    M = np.mean(I / (t.area.to_numpy() ** 2)[:, None], axis=0)
    M = np.array([[M[0], M[2]], [M[2], M[1]]])
    F = np.diag([fx, fy])
    lam = np.linalg.eigvalsh(F @ M @ F.T / (fx * fy))
    got = measure(wide, extended=False)
    assert got["shape_log_ratio"] == pytest.approx(0.5 * np.log(lam[1] / lam[0]), rel=1e-10)
    # periodic translation changes nothing
    moved = Network(np.mod(wide.vertices + [1.7, -3.2], [L * fx, L * fy]), per.cell_vertices, per.cell_offsets,
                    box=[L * fx, L * fy])
    again = measure(moved, extended=False)
    for k in ANISOTROPY_OBSERVABLES:
        assert again[k] == pytest.approx(got[k], rel=1e-8, abs=1e-12), k


def _honeycomb(fx=1.0, fy=1.0):
    from sim._start import honeycomb

    pos, cells, box = honeycomb(64, 1.0)
    offsets = np.concatenate([[0], np.cumsum([len(c) for c in cells])])
    return Network(np.asarray(pos) * [fx, fy], np.concatenate(cells), offsets, box=np.asarray(box) * [fx, fy])


def test_the_honeycomb_and_its_affine_stretch():
    o = measure(_honeycomb(), extended=False)
    assert o["gamma6_mean"] == pytest.approx(1.0, abs=1e-12) and o["gamma2_mean"] == pytest.approx(0.0, abs=1e-12)
    assert o["edge_order"] == pytest.approx(0.0, abs=1e-12) and o["shape_log_ratio"] == pytest.approx(0.0, abs=1e-12)
    assert o["dcvt_along"] == pytest.approx(0.0, abs=1e-12) and o["dcvt_across"] == pytest.approx(0.0, abs=1e-12)
    fx, fy = 1.3, 1.0 / 1.3
    s = measure(_honeycomb(fx, fy), extended=False)
    # the regular hexagon's second moments are isotropic: the stretched one's log ratio is ln(fx / fy)
    assert s["shape_log_ratio"] == pytest.approx(math.log(fx / fy), rel=1e-12)
    assert s["shape_axis_deg"] == pytest.approx(0.0, abs=1e-9)
    # γ2 of the stretched hexagon: Σ z² / Σ |z|² over its six vertices, by hand
    t = np.pi / 6 + np.arange(6) * np.pi / 3
    z = fx * np.cos(t) + 1j * fy * np.sin(t)
    assert s["gamma2_mean"] == pytest.approx(abs(np.sum(z ** 2) / np.sum(np.abs(z) ** 2)), rel=1e-12)


def test_dcvt_split_of_a_stretched_honeycomb_against_circumcentres():
    """Every vertex of a (mildly) stretched honeycomb is matched: its Voronoi vertex is the
    circumcentre of its three cells' centroids, computed here by hand."""
    fx, fy = 1.15, 1.0 / 1.15
    net = _honeycomb(fx, fy)
    o = measure(net, extended=False)
    t = cell_table(net)
    cen = t[["centroid_x", "centroid_y"]].to_numpy()
    box = net.space
    along = np.zeros(net.n_cells)
    across = np.zeros(net.n_cells)
    count = np.zeros(net.n_cells)
    axis = np.radians(o["elong_axis_deg"])
    u = np.array([np.cos(axis), np.sin(axis)])
    cells_at = {}
    for c in range(net.n_cells):
        for v in net.cell(c):
            cells_at.setdefault(int(v), []).append(c)
    for v, cs in cells_at.items():
        p = np.asarray(net.vertices[v])
        a, b, c = (p + box.minimum_image(cen[k] - p) for k in cs)
        d = 2 * (a[0] * (b[1] - c[1]) + b[0] * (c[1] - a[1]) + c[0] * (a[1] - b[1]))
        ux = ((a @ a) * (b[1] - c[1]) + (b @ b) * (c[1] - a[1]) + (c @ c) * (a[1] - b[1])) / d
        uy = ((a @ a) * (c[0] - b[0]) + (b @ b) * (a[0] - c[0]) + (c @ c) * (b[0] - a[0])) / d
        disp = p - [ux, uy]
        for k in cs:
            along[k] += abs(disp @ u)
            across[k] += abs(disp @ [-u[1], u[0]])
            count[k] += 1
    norm = count * np.sqrt(t.area.to_numpy())
    assert o["dcvt_along"] == pytest.approx(np.mean(along / norm), rel=1e-9)
    assert o["dcvt_across"] == pytest.approx(np.mean(across / norm), rel=1e-9)
    assert o["dcvt_along"] + 1e-12 < o["delta_cvt"] <= o["dcvt_along"] + o["dcvt_across"] + 1e-12
    assert o["dcvt_aniso"] == pytest.approx((o["dcvt_along"] - o["dcvt_across"]) / (o["dcvt_along"] + o["dcvt_across"]))


def test_every_key_is_described_and_finite():
    assert set(ANISOTROPY_OBSERVABLES) <= set(OBSERVABLES)
    net, _ = _tissue(seed=2)
    o = measure(net, extended=False)
    assert all(np.isfinite(o[k]) for k in ANISOTROPY_OBSERVABLES)
    assert 0 <= o["gamma2_mean"] <= 1 and 0 <= o["gamma6_mean"] <= 1 and 0 <= o["edge_order"] <= 1
    assert all(0 <= o[k] < 180 for k in AXES)
