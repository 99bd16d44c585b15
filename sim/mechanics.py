"""Typed wrappers around the kernels, for checks and analysis of a :class:`~sim.Tissue`.

These functions are what tests and other code use instead of reaching into ``sim._kernels``.
They import numba on first use.
"""

from __future__ import annotations

import numpy as np

from .tissue import Tissue

__all__ = ["energy", "forces", "flip_edge", "flip_short_edges", "repair", "self_intersecting"]


def _state(tissue: Tissue):
    from .engine.run import Arrays

    return Arrays.from_tissue(tissue)


def _targets(st, p0, a0) -> tuple[np.ndarray, np.ndarray]:
    """(C,) target areas and perimeters from scalar or per-cell ``p0`` and ``a0``."""
    C = len(st.cn)
    a0 = np.broadcast_to(np.asarray(a0, dtype=np.float64), (C,)).copy()
    p0 = np.broadcast_to(np.asarray(p0, dtype=np.float64), (C,))
    if not (np.all(np.isfinite(a0)) and np.all(a0 > 0) and np.all(np.isfinite(p0))):
        raise ValueError("a0 must be positive and p0 finite (scalars or one value per cell)")
    return a0, np.ascontiguousarray(p0 * np.sqrt(a0))


def energy(tissue: Tissue, p0, *, ka: float = 1.0, kp: float = 1.0, a0=1.0) -> float:
    """Vertex-model energy ``E = Σ_c ka (A_c - a0_c)² + kp (P_c - p0_c sqrt(a0_c))²`` (no 1/2).

    Parameters
    ----------
    tissue : Tissue
    p0 : float or (C,) array
        Target shape index (one for all cells, or one per cell).
    ka, kp : float, optional
        Moduli.
    a0 : float or (C,) array, optional
        Preferred area (one for all cells, or one per cell).

    Returns
    -------
    float
    """
    from .engine import kernels as K

    st = _state(tissue)
    a0v, P0 = _targets(st, p0, a0)
    return float(K.energy_only(st.pos, st.cv, st.cn, st.box, float(ka), float(kp), a0v, P0))


def forces(tissue: Tissue, p0, *, ka: float = 1.0, kp: float = 1.0, a0=1.0) -> np.ndarray:
    """Analytic forces ``F = -∇E`` on every vertex (``p0``, ``a0`` as in :func:`energy`).

    Returns
    -------
    (V, 2) ndarray of float64
    """
    from .engine import kernels as K

    st = _state(tissue)
    V, C = len(st.pos), len(st.cn)
    a0v, P0 = _targets(st, p0, a0)
    F = np.zeros((V, 2))
    K.geometry_forces(st.pos, st.cv, st.cn, st.box, float(ka), float(kp), a0v, P0, F, np.zeros(C),
                      np.zeros(C), np.zeros(C, dtype=np.uint8), 0.0)
    return F


def flip_edge(tissue: Tissue, i: int, j: int, *, new_length: float = 0.02) -> Tissue:
    """T1 transition on the edge between vertices ``i`` and ``j``.

    Raises
    ------
    ValueError
        If ``i``–``j`` is not an edge, or the T1 is refused (it would leave a cell with fewer
        than three sides).
    """
    from .engine import kernels as K

    st = _state(tissue)
    for c in range(len(st.cn)):
        row = list(st.cv[c, :st.cn[c]])
        n = len(row)
        for k in range(n):
            if row[k] == i and row[(k + 1) % n] == j:
                if not K.t1(i, j, c, st.pos, st.cv, st.cn, st.vc, st.box, float(new_length)):
                    raise ValueError(f"T1 on edge {i}-{j} refused (a cell would drop below "
                                     f"three sides, or the neighbourhood is degenerate)")
                return st.tissue(dict(tissue.meta))
    raise ValueError(f"vertices {i} and {j} are not joined by an edge (in the order i -> j "
                     f"of some counter-clockwise cell)")


def flip_short_edges(tissue: Tissue, threshold: float, *,
                     new_length: float | None = None) -> tuple[Tissue, int, int]:
    """One T1 pass: flip every edge shorter than ``threshold``.

    Returns
    -------
    tissue : Tissue
    n_flipped, n_refused : int
    """
    from .engine import kernels as K

    new_length = 2.0 * threshold if new_length is None else new_length
    st = _state(tissue)
    K.t1_pass(st.pos, st.cv, st.cn, st.vc, st.box, float(threshold), float(new_length),
              st.counters)
    return st.tissue(dict(tissue.meta)), int(st.counters[K.C_T1]), int(st.counters[K.C_T1_REFUSED])


def repair(tissue: Tissue, *, new_length: float = 0.02) -> tuple[Tissue, int]:
    """Untangle self-intersecting and inverted cells (as the simulator does every step).

    Returns
    -------
    tissue : Tissue
    n_repairs : int

    Raises
    ------
    ValueError
        If some cell could not be untangled.
    """
    from .engine import kernels as K

    st = _state(tissue)
    C = len(st.cn)
    V = len(st.pos)
    force = np.zeros((V, 2))
    area = np.zeros(C)
    perim = np.zeros(C)
    flags = np.zeros(C, dtype=np.uint8)
    ones = np.ones(C)
    energy, _ = K.geometry_forces(st.pos, st.cv, st.cn, st.box, 1.0, 1.0, ones, ones, force, area,
                                  perim, flags, 0.0)
    flags[:] |= 1  # check every cell, not only the non-convex ones
    K.repair_loop(st.pos, st.cv, st.cn, st.vc, st.box, force, area, perim, flags, 1.0, 1.0, ones,
                  ones, 0.0, float(new_length), st.counters, st.info, 10 ** 9, energy)
    if st.info[0]:
        raise ValueError(f"cell {int(st.info[2])} could not be untangled")
    return st.tissue(dict(tissue.meta)), int(st.counters[K.C_REPAIR])


def self_intersecting(tissue: Tissue) -> np.ndarray:
    """Indices of the cells whose polygon self-intersects (pure NumPy, O(n²) per cell).

    Returns
    -------
    (K,) ndarray of int64
    """
    bad = []
    for c, xy in enumerate(tissue.cell_polygons()):
        n = len(xy)
        a = xy
        b = np.roll(xy, -1, axis=0)
        found = False
        for k1 in range(n):
            for k2 in range(k1 + 2, n):
                if k1 == 0 and k2 == n - 1:
                    continue
                if _segments_cross(a[k1], b[k1], a[k2], b[k2]):
                    found = True
                    break
            if found:
                break
        if found:
            bad.append(c)
    return np.array(bad, dtype=np.int64)


def _segments_cross(p1, p2, q1, q2) -> bool:
    def orient(a, b, c):
        return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])

    return (orient(p1, p2, q1) * orient(p1, p2, q2) < 0
            and orient(q1, q2, p1) * orient(q1, q2, p2) < 0)
