"""Validity checks for the stability suite, independent of ``sim`` and of ``cvtinfer.geometry.polygon``.

Everything here is plain NumPy written for the tests: minimum-image unwrapping, shoelace
areas, a segment-crossing test and the torus Euler characteristic. The simulator and the
observables are checked against it, never against themselves.
"""

from __future__ import annotations

import numpy as np

HONEYCOMB_P = float(np.sqrt(8 * np.sqrt(3)))  # 3.72242...


def cells_of(cell_vertices, cell_offsets):
    """List of per-cell vertex index arrays."""
    o = np.asarray(cell_offsets)
    cv = np.asarray(cell_vertices)
    return [cv[o[c]:o[c + 1]] for c in range(len(o) - 1)]


def unwrapped(vertices, idx, box):
    """(n, 2) coordinates of one cell, unwrapped by minimum-image steps (box None: as is)."""
    xy = np.asarray(vertices, dtype=np.float64)[idx]
    if box is None:
        return xy
    box = np.asarray(box, dtype=np.float64)
    d = np.diff(xy[np.r_[0:len(xy), 0]], axis=0)
    d -= box * np.round(d / box)
    return xy[0] + np.concatenate([[[0.0, 0.0]], np.cumsum(d[:-1], axis=0)])


def shoelace(xy):
    """Signed shoelace area of one closed polygon (about its first vertex, to keep precision)."""
    xy = xy - xy[0]
    x, y = xy[:, 0], xy[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def perimeter(xy):
    """Perimeter of one closed polygon."""
    return float(np.linalg.norm(np.roll(xy, -1, axis=0) - xy, axis=1).sum())


def self_intersects(xy, rtol=1e-12):
    """True when two non-adjacent edges of the polygon cross or touch (brute force, O(n²))."""
    n = len(xy)
    a, b = xy, np.roll(xy, -1, axis=0)
    scale = max(float(np.ptp(xy[:, 0])), float(np.ptp(xy[:, 1])), 1e-300)
    tol = rtol * scale * scale

    def orient(p, q, r):
        return (q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0])

    for i in range(n):
        for j in range(i + 2, n):
            if i == 0 and j == n - 1:
                continue
            o1, o2 = orient(a[i], b[i], a[j]), orient(a[i], b[i], b[j])
            o3, o4 = orient(a[j], b[j], a[i]), orient(a[j], b[j], b[i])
            if o1 * o2 < -tol * tol and o3 * o4 < -tol * tol:
                return True
            # touching: an endpoint on the other segment
            for p, (q, r), o in ((a[j], (a[i], b[i]), o1), (b[j], (a[i], b[i]), o2),
                                 (a[i], (a[j], b[j]), o3), (b[i], (a[j], b[j]), o4)):
                if abs(o) <= tol and min(q[0], r[0]) - 1e-12 * scale <= p[0] <= max(q[0], r[0]) + 1e-12 * scale \
                        and min(q[1], r[1]) - 1e-12 * scale <= p[1] <= max(q[1], r[1]) + 1e-12 * scale:
                    return True
    return False


def check_periodic_tiling(vertices, cell_vertices, cell_offsets, box, *, three_fold=True, area_rtol=1e-9):
    """Assert that arrays describe a valid confluent tiling of the torus; return areas and perimeters.

    Checks: finite coordinates inside the box; every cell >= 3 sides; every directed edge
    once and its reverse present (each edge between exactly two cell sides: confluent);
    V - E + F = 0; every area positive; Σ areas = box area; no cell self-intersects;
    optionally every vertex in exactly three cells.
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    box = np.asarray(box, dtype=np.float64)
    assert np.all(np.isfinite(vertices)), "non-finite vertex coordinates"
    assert np.all(np.isfinite(box)) and np.all(box > 0), f"bad box {box}"
    assert np.all((vertices >= 0) & (vertices <= box)), "vertices outside the box"
    cells = cells_of(cell_vertices, cell_offsets)
    V, C = len(vertices), len(cells)
    used = np.zeros(V, dtype=np.int64)
    directed = set()
    for c, idx in enumerate(cells):
        assert len(idx) >= 3, f"cell {c} has {len(idx)} sides"
        assert len(set(idx.tolist())) == len(idx), f"cell {c} repeats a vertex"
        np.add.at(used, idx, 1)
        for a, b in zip(idx.tolist(), np.roll(idx, -1).tolist()):
            assert (a, b) not in directed, f"directed edge {a}->{b} twice"
            directed.add((a, b))
    missing = [(a, b) for a, b in directed if (b, a) not in directed]
    assert not missing, f"{len(missing)} edges have a cell on one side only, e.g. {missing[0]}"
    E = len(directed) // 2
    assert np.all(used > 0), "a vertex belongs to no cell"
    if three_fold:
        assert np.all(used == 3), f"vertex degrees {np.unique(used)}; expected all 3"
    assert V - E + C == 0, f"V - E + F = {V} - {E} + {C} = {V - E + C}, expected 0 on the torus"
    areas, perims = np.empty(C), np.empty(C)
    for c, idx in enumerate(cells):
        xy = unwrapped(vertices, idx, box)
        areas[c], perims[c] = shoelace(xy), perimeter(xy)
        assert not self_intersects(xy), f"cell {c} self-intersects"
    assert np.all(areas > 0), f"{int((areas <= 0).sum())} cells with area <= 0 (min {areas.min():.3g})"
    np.testing.assert_allclose(areas.sum(), np.prod(box), rtol=area_rtol)
    return areas, perims


def check_tissue(t, **kw):
    """:func:`check_periodic_tiling` on a ``sim.Tissue``; also checks its meta is JSON-clean."""
    import json

    json.dumps(t.meta, allow_nan=False)
    return check_periodic_tiling(t.vertices, t.cell_vertices, t.cell_offsets, t.box, **kw)


def check_measured(net, obs, areas, perims):
    """Observables of a valid periodic tissue: finite, every cell used, ⟨p⟩, var(p) exact."""
    assert all(np.isfinite(v) for v in obs.values()), {k: v for k, v in obs.items() if not np.isfinite(v)}
    assert obs["n_cells"] == net.n_cells and obs["n_self_intersecting"] == 0 and obs["n_degenerate"] == 0
    p = perims / np.sqrt(areas)
    assert abs(obs["mean_p"] - p.mean()) <= 1e-9 * p.mean()
    assert abs(obs["var_p"] - p.var()) <= 1e-9 * max(p.var(), 1e-12) + 1e-14
    assert obs["delta_cvt"] >= 0 and 0 <= obs["p6"] <= 1
