"""Shared helpers for the simulator tests: small tissues and an independent NumPy reference."""

from __future__ import annotations

import numpy as np
import sim


def quick(name="none", p0=3.9, e=0.0, seed=1, **kw):
    """A small, short scene (fast tests)."""
    opts = dict(n_cells=36, prep_motility_steps=300, prep_relax_steps=300)
    if name != "none":
        opts.update(steps=300, ramp_steps=100) if name != "cyclic" else opts.update(cycles=6)
    opts.update(kw)
    return sim.scenes.get(name, p0=p0, e=e, seed=seed, **opts)


def ref_energy(vertices, cells, box, p0, ka=1.0, kp=1.0, a0=1.0):
    """Independent NumPy energy (minimum-image loops)."""
    e = 0.0
    for idx in cells:
        d = np.diff(vertices[np.r_[idx, idx[:1]]], axis=0)
        d -= box * np.floor(d / box + 0.5)
        xy = np.concatenate([[[0.0, 0.0]], np.cumsum(d[:-1], 0)])
        x, y = xy[:, 0], xy[:, 1]
        A = 0.5 * (np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))
        P = np.linalg.norm(d, axis=1).sum()
        e += ka * (A - a0) ** 2 + kp * (P - p0 * np.sqrt(a0)) ** 2
    return e


def check_invariants(t: sim.Tissue):
    """Topology and geometry invariants every tissue the simulator returns must satisfy."""
    cells = t.cells()
    V = len(t.vertices)
    C = len(cells)
    # every vertex in exactly three cells; every cell >= 3 sides
    counts = np.bincount(t.cell_vertices, minlength=V)
    assert np.all(counts == 3), "vertices must be 3-fold"
    assert t.n_sides().min() >= 3
    # edges: each undirected edge in exactly two cells, once in each direction
    directed = set()
    for idx in cells:
        for a, b in zip(idx, np.roll(idx, -1)):
            assert (int(a), int(b)) not in directed
            directed.add((int(a), int(b)))
    for a, b in directed:
        assert (b, a) in directed
    E = len(directed) // 2
    assert V - E + C == 0, "Euler characteristic of the torus is 0"
    areas = t.cell_areas()
    assert np.all(areas > 0), "all cells counter-clockwise, none inverted"
    np.testing.assert_allclose(areas.sum(), np.prod(t.box), rtol=1e-10)
    assert np.all(np.isfinite(t.vertices))
    assert np.all((t.vertices >= 0) & (t.vertices < t.box))
    assert len(sim.mechanics.self_intersecting(t)) == 0
