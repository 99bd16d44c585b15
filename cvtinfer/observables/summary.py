"""Observables of a polygon network, per cell and per tissue: one code path for simulations and images.

:func:`measure` returns one flat row of plain Python numbers (a calibration-library row, the
``observables`` block of an analysis), :func:`cell_table` the per-cell table, and
:data:`OBSERVABLES` names and describes every key :func:`measure` returns, in order.

Which cells count
-----------------
* **used** (statistics): cells that are complete — not flagged ``border`` and, on an open
  network, with no edge facing the outside — and geometrically sound: simple (see
  :func:`cvtinfer.geometry.polygon.polygon_is_simple`) and of non-zero area (``A > 1e-14 P²``).
  Self-intersecting and zero-area cells are counted (``n_self_intersecting``,
  ``n_degenerate``) and excluded, never measured with a signed shoelace area.
  A periodic network uses every sound cell.
* **Δ_CVT-eligible**: used cells whose network neighbours are all used
  (see :func:`cvtinfer.observables.cvt.delta_cvt`).

Sides
-----
``n_sides`` counts a cell's *corners*: vertices where the neighbour across the edge changes.
A vertex where only two cells meet (a point inside a junction, e.g. from a traced outline)
is not a corner, so traced and tri-junction networks give the same ``n_sides``. On a
vertex-model network every vertex is a corner and ``n_sides`` is the vertex count.

Examples
--------
>>> import numpy as np
>>> from cvtinfer.geometry.voronoi import voronoi_tessellation
>>> from cvtinfer.observables.summary import measure
>>> g = np.stack(np.meshgrid(np.arange(6) + 0.5, np.arange(6) + 0.5), -1).reshape(-1, 2)
>>> obs = measure(voronoi_tessellation(g, box=[6, 6]))     # a periodic square lattice
>>> obs["n_cells"], obs["mean_p"], obs["pn_4"], round(obs["eq"], 6), obs["delta_cvt"] < 1e-12
(36, 4.0, 1.0, 0.166667, True)
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from cvtinfer.observables.quantizer import EQ_SIGMA, eq_steepness
from cvtinfer.observables.anisotropy import (ANISOTROPY_OBSERVABLES, anisotropy_statistics,  # shape anisotropy
                                            nematic_axis_deg)
from cvtinfer.observables.cvt import DeltaCVT, delta_cvt
from cvtinfer.errors import InputError
from cvtinfer.geometry.polygon import (polygon_inertia, polygon_is_simple, polygon_moments, polygon_perimeter,
                                       ring_coordinates)

__all__ = ["measure", "measure_network", "cell_table", "vertex_table", "edge_table", "OBSERVABLES", "as_network",
           "regular_shape_index"]

_QP = (10, 25, 50, 75, 90)
_QD = (25, 50, 75)

OBSERVABLES: dict[str, str] = {
    "n_cells": "cells used in the statistics (complete, simple, non-zero area)",
    "mean_p": "mean shape index <p>, p = P / sqrt(A), over used cells",
    "var_p": "variance of p over used cells (population, ddof = 0)",
    "p6": "fraction of used cells with 6 sides, P(6)",
    "delta_cvt": "mean per-cell deviation from the Voronoi diagram of the centroids, Δ_CVT",
    "eq": "quantizer energy of the cells about their centroids, Σ J_i / (N Ā²) (honeycomb 0.16038)",
    **{f"pn_{k}": f"fraction of used cells with {k} sides" for k in range(4, 12)},
    "pn_3": "fraction of used cells with 3 or fewer sides",
    "pn_12": "fraction of used cells with 12 or more sides",
    "mean_n": "mean number of sides over used cells",
    "mu2": "variance of the number of sides (= of neighbours, in a confluent tiling) over used cells",
    "area_cv": "coefficient of variation of cell area (std / mean, ddof = 0) over used cells",
    "log_area_skew": "skewness of log cell area over used cells (0 for lognormal sizes)",
    "log_area_kurt": "excess kurtosis of log cell area over used cells (0 for lognormal sizes; two sizes of cell: < 0)",
    "log_area_moors": "Moors' octile kurtosis of log cell area (1.233 for lognormal sizes; two sizes of cell: near 0; "
                      "robust to a few mis-segmented cells; 1.233 when fewer than 8 cells or no spread)",
    "elong_mean": "mean cell elongation ε = (λ1 − λ2)/(λ1 + λ2) of the area second-moment tensor, over used cells",
    "elong_order": "nematic order |⟨ε (cos 2θ, sin 2θ)⟩| of the cell elongation axes θ (≈ ⟨ε⟩/√N when isotropic)",
    "elong_axis_deg": "direction of the mean elongation, atan2(dy, dx) in degrees in [0, 180) (pixel x = column, y = row)",
    "frac_4fold": "fraction of the junctions (>= 3 cells) of used cells where >= 4 cells meet",
    "p_q10": "10th percentile of per-cell p",
    "p_q25": "25th percentile of per-cell p",
    "p_q50": "median of per-cell p",
    "p_q75": "75th percentile of per-cell p",
    "p_q90": "90th percentile of per-cell p",
    "dcvt_q25": "25th percentile of per-cell Δ_CVT",
    "dcvt_q50": "median of per-cell Δ_CVT",
    "dcvt_q75": "75th percentile of per-cell Δ_CVT",
    "p_nn_corr": "Pearson correlation of p between neighbouring used cells (0 if p is constant)",
    "n_nn_corr": "Pearson correlation of the number of sides between neighbouring used cells (0 if constant)",
    "aw_a": "Aboav-Weaire parameter a: least squares of n(m_n - 6) = -a (n - 6) + mu2 over used cells (0 if n is constant)",
    "area_n_corr": "Pearson correlation of log cell area with the number of sides over used cells (Lewis's law; "
                   "0 if either is constant)",
    "lewis_slope": "least-squares slope of A / <A> against the number of sides over used cells (0 if n is constant)",
    "area_excess_corr": "Pearson correlation of log cell area with p - p_n, p_n = sqrt(4 n tan(pi/n)) the shape index "
                        "of the regular n-gon, over used cells (0 if either is constant)",
    "angle_dev": "median |theta - 120 deg| of the cells' corner angles theta at junctions of exactly three cells, all "
                 "used, in degrees (0 for a honeycomb, and where there is no such junction)",
    "eq_voronoi": "quantizer energy of the Voronoi regions of the centroids about the centroids, / (N Ā²)",
    "eq_curvature": "exact small-noise limit of eq_steepness / σ²: Ā Σ tr H_ii / (2 E_0), H the Hessian of the Voronoi quantizer energy",
    "eq_steepness": "mean ΔE/E_0 of the Voronoi quantizer energy when every centroid moves by N(0, (σ√Ā)²) per axis, σ = 0.05, antithetic pairs (4 for 256 cells), seed 0 (Fig. S2)",
    "n_cells_total": "cells in the network",
    "n_border": "cells left out as border (flagged, or on an open network with an edge facing the outside)",
    "n_self_intersecting": "cells whose outline crosses or touches itself (left out)",
    "n_degenerate": "cells of zero area, |A| <= 1e-14 P² (collapsed to a point or a sliver; left out)",
    "n_dcvt_cells": "cells entering Δ_CVT",
    "dcvt_frac_swapped": "fraction of Δ_CVT cell-vertex entries resolved by the swapped-junction rule",
    "dcvt_frac_fallback": "fraction of Δ_CVT cell-vertex entries resolved by the nearest-Voronoi-vertex fallback",
}
OBSERVABLES = {k: OBSERVABLES[k] for k in (
    "n_cells", "mean_p", "var_p", "p6", "delta_cvt", "eq",
    *(f"pn_{k}" for k in range(3, 13)),
    "mean_n", "mu2", "area_cv", "log_area_skew", "log_area_kurt", "log_area_moors", "elong_mean", "elong_order", "elong_axis_deg",
    "frac_4fold",
    *(f"p_q{q}" for q in _QP), *(f"dcvt_q{q}" for q in _QD),
    "p_nn_corr", "n_nn_corr", "aw_a", "area_n_corr", "lewis_slope", "area_excess_corr", "angle_dev", "eq_voronoi", "eq_curvature", "eq_steepness",
    "n_cells_total", "n_border", "n_self_intersecting", "n_degenerate", "n_dcvt_cells",
    "dcvt_frac_swapped", "dcvt_frac_fallback",
)}  # fmt: skip
"""Every key :func:`measure` returns, in order, with what it means."""
OBSERVABLES.update(ANISOTROPY_OBSERVABLES)  # shape anisotropy (issue 13): cvtinfer/observables/anisotropy.py

_EXTENDED = ("eq_steepness",)


def as_network(obj: Any) -> Any:
    """A :class:`~cvtinfer.geometry.network.Network` from a network, a ``sim.Tissue`` or a ``.npz`` path."""
    from cvtinfer.geometry.network import Network

    if isinstance(obj, Network):
        return obj
    if isinstance(obj, (str, os.PathLike)):
        return Network.load(obj)
    if all(hasattr(obj, a) for a in ("vertices", "cell_vertices", "cell_offsets")):
        return Network.from_tissue(obj)
    raise TypeError(f"expected a Network, a sim.Tissue or a path to a network .npz, got {type(obj).__name__}")


@dataclass
class _Cells:
    """Per-cell geometry and flags shared by :func:`measure` and :func:`cell_table`."""

    area: np.ndarray
    perimeter: np.ndarray
    centroid: np.ndarray
    polar: np.ndarray
    inertia: np.ndarray
    n_sides: np.ndarray
    entry_nb: np.ndarray
    border: np.ndarray
    simple: np.ndarray
    degenerate: np.ndarray
    used: np.ndarray


def _entry_neighbours(net: Any) -> np.ndarray:
    """(M,) the cell across the edge leaving every cell entry (-1 where none)."""
    cv = np.asarray(net.cell_vertices)
    w = cv[net.next_entry]
    lo, hi = np.minimum(cv, w), np.maximum(cv, w)
    key = lo * np.int64(net.n_vertices) + hi
    order = np.argsort(key, kind="stable")
    sk = key[order]
    pair = np.flatnonzero(sk[1:] == sk[:-1])
    coe = np.asarray(net.cell_of_entry)
    nb = np.full(cv.size, -1, dtype=np.int64)
    nb[order[pair]] = coe[order[pair + 1]]
    nb[order[pair + 1]] = coe[order[pair]]
    return nb


def _cells(net: Any) -> _Cells:
    if net.n_cells == 0:
        raise InputError("the network has no cells")
    offsets = np.asarray(net.cell_offsets)
    rel = ring_coordinates(net)
    area, cen_rel, polar = polygon_moments(rel, offsets)
    inertia = polygon_inertia(rel, offsets)
    perimeter = polygon_perimeter(rel, offsets)
    first = np.asarray(net.vertices)[np.asarray(net.cell_vertices)[offsets[:-1]]]
    centroid = cen_rel + first
    centroid = net.space.wrap(centroid)
    simple = polygon_is_simple(rel, offsets)
    # collapsed: all vertices of the cell (numerically) in one point
    lo = np.minimum.reduceat(rel, offsets[:-1], axis=0)
    hi = np.maximum.reduceat(rel, offsets[:-1], axis=0)
    diam = np.hypot(*(hi - lo).T)
    collapsed = diam <= 1e-9 * max(float(np.median(diam)), 1e-300)
    with np.errstate(invalid="ignore"):
        degenerate = collapsed | ~(np.abs(area) > 1e-14 * perimeter**2)
    simple |= degenerate  # zero area (points, slivers) counts as degenerate, not as self-intersecting
    nb = _entry_neighbours(net)
    # corner = the neighbour across the edge changes at this vertex
    corner = nb[net.prev_entry] != nb
    n_sides = np.add.reduceat(corner.astype(np.int64), offsets[:-1])
    n_sides = np.where(n_sides == 0, np.diff(offsets), n_sides)
    border = np.asarray(net.border).copy()
    if not net.periodic:
        border |= np.add.reduceat((nb < 0).astype(np.int64), offsets[:-1]) > 0
    used = ~border & simple & ~degenerate
    bad = ~simple | degenerate
    centroid[bad] = np.nan
    polar = np.where(bad, np.nan, polar)
    inertia[bad] = np.nan
    return _Cells(area, perimeter, centroid, polar, inertia, n_sides, nb, border, simple, degenerate, used)


def _corr(x: np.ndarray, y: np.ndarray, scale: float | None = None) -> float:
    """Pearson correlation; 0 when either spread is below 1e-12 of ``scale`` (default: the
    largest magnitude; pass 1 for quantities of order one that may sit near 0, like log areas)."""
    if x.size < 2:
        return 0.0
    sx, sy = x.std(), y.std()
    if scale is None:
        scale = max(np.abs(x).max(), np.abs(y).max(), 1e-300)
    if sx <= 1e-12 * scale or sy <= 1e-12 * scale:
        return 0.0
    return float(np.mean((x - x.mean()) * (y - y.mean())) / (sx * sy))


def _dcvt(net: Any, cells: _Cells) -> DeltaCVT:
    return delta_cvt(net, used=cells.used, centroids=cells.centroid, area=cells.area)


def measure(
    net: Any,
    *,
    extended: bool = True,
    sigma: float = EQ_SIGMA,
    pairs: int | None = None,
    seed: int = 0,
) -> dict[str, float | int]:
    """Tissue observables of a network: one flat row of plain Python numbers.

    Parameters
    ----------
    net : Network, sim.Tissue or path
        A periodic (simulated) or open (image) network; see :func:`as_network`.
    extended : bool, default True
        Also compute the Monte-Carlo ``eq_steepness`` (2·``pairs`` extra Voronoi diagrams:
        8 for a 256-cell tissue, about 3× the time of the rest of the measurement; 2 for a
        10 000-cell image). With False that key is absent; ``eq_curvature``, its exact small-σ
        limit over σ², is always there.
    sigma, pairs, seed
        Noise (units of √Ā), antithetic pairs (default :func:`cvtinfer.observables.quantizer.auto_pairs`) and
        seed of ``eq_steepness``; see :func:`cvtinfer.observables.quantizer.eq_steepness`. Change them only
        together with the library you compare against.

    Returns
    -------
    dict
        The keys of :data:`OBSERVABLES`, in order, with int or float values; never NaN.

    Raises
    ------
    InputError
        No cell is usable for the statistics, no cell is eligible for Δ_CVT, or the
        centroids cannot be triangulated; the message says how many cells were left out why.

    Notes
    -----
    On an open network the statistics use complete cells only and Δ_CVT only cells whose
    neighbours are complete; on a periodic network every sound cell counts and the Voronoi
    diagram is periodic. Translating, rotating (open networks) and scaling a network, or
    relabelling its cells and vertices, changes none of the dimensionless observables
    (``eq_steepness`` draws one noise vector per cell in cell order, so relabelling changes it
    only within its Monte-Carlo error).
    """
    return measure_network(net, extended=extended, sigma=sigma, pairs=pairs, seed=seed, table=False)[0]


def measure_network(net: Any, *, extended: bool = True, sigma: float = EQ_SIGMA, pairs: int | None = None,
                    seed: int = 0, table: bool = True, mean_area: bool = False) -> tuple[dict, Any]:
    """:func:`measure` and :func:`cell_table` from one computation (Δ_CVT computed once).

    Parameters
    ----------
    net, extended, sigma, pairs, seed
        As :func:`measure`.
    table : bool, default True
        Also build the per-cell table.
    mean_area : bool, default False
        Also report ``mean_area`` (last key): the mean area of the cells in the statistics (what
        :func:`cvtinfer.front.measurement.measure_image` reports, for ``--reference-area``).

    Returns
    -------
    observables : dict
        As :func:`measure` (plus ``mean_area``).
    cells : pandas.DataFrame or None
        As :func:`cell_table` (None with ``table=False``).
    """
    net = as_network(net)
    cells = _cells(net)
    u = cells.used
    if not u.any():
        raise InputError(
            f"no cell is usable for statistics: of {net.n_cells} cells, {int(cells.border.sum())} are border cells "
            f"(flagged or touching the outside), {int((~cells.simple).sum())} self-intersecting, "
            f"{int(cells.degenerate.sum())} of zero area"
        )
    dc = _dcvt(net, cells)
    out: dict[str, float | int] = {}
    out.update(_shape_statistics(cells, dc))
    out.update(_topology_statistics(net, cells))
    out.update(_size_and_elongation(cells))
    out.update(_neighbour_correlations(net, cells))
    out.update(_size_topology_statistics(cells))
    out.update(_junction_angles(net, cells))
    out.update(_quantizer_statistics(net, dc, extended=extended, sigma=sigma, pairs=pairs, seed=seed))
    out.update(_counts(net, cells, dc))
    # --- shape anisotropy (issue 13): cvtinfer/observables/anisotropy.py ---
    out.update(anisotropy_statistics(net, used=u, area=cells.area, inertia=cells.inertia, entry_nb=cells.entry_nb,
                                     elongation=elongation(cells.inertia), dcvt=dc))
    # --- end shape anisotropy ---
    keys = [k for k in OBSERVABLES if extended or k not in _EXTENDED]
    out = {k: out[k] for k in keys}
    bad = [k for k, v in out.items() if not np.isfinite(v)]
    if bad:  # pragma: no cover - a bug, not an input problem
        raise RuntimeError(f"non-finite observables {bad}; please report this network")
    if mean_area:  # the cells in the statistics; a self-intersecting polygon's area does not count
        areas = np.where(cells.simple, cells.area, np.nan)[u]
        if np.isfinite(areas).any():
            out["mean_area"] = float(np.nanmean(areas))
    return out, (_table(net, cells, dc.per_cell, dc.eligible) if table else None)


def _shape_statistics(cells: _Cells, dc: DeltaCVT) -> dict:
    """⟨p⟩, var(p), Δ_CVT, E_q, area CV and the quantiles of p and of the per-cell Δ_CVT."""
    u = cells.used
    A = cells.area[u]
    p = cells.perimeter[u] / np.sqrt(A)
    n_used = int(u.sum())
    out = {"n_cells": n_used, "mean_p": float(p.mean()), "var_p": float(p.var()), "delta_cvt": dc.value,
           "eq": float(cells.polar[u].sum() / (n_used * A.mean() ** 2)), "area_cv": float(A.std() / A.mean())}
    for q, v in zip(_QP, np.percentile(p, _QP)):
        out[f"p_q{q}"] = float(v)
    for q, v in zip(_QD, np.percentile(dc.per_cell[dc.eligible], _QD)):
        out[f"dcvt_q{q}"] = float(v)
    return out


def _topology_statistics(net: Any, cells: _Cells) -> dict:
    """P(6), the side-number distribution P(n), its mean and variance, the fraction of 4-fold vertices."""
    u = cells.used
    n = cells.n_sides[u]
    out = {"p6": float(np.mean(n == 6))}
    counts = np.bincount(np.clip(n, 3, 12), minlength=13)[3:] / n.size
    for k, f in zip(range(3, 13), counts):
        out[f"pn_{k}"] = float(f)
    out["mean_n"] = float(n.mean())
    out["mu2"] = float(n.var())
    cv = np.asarray(net.cell_vertices)
    nvc = np.asarray(net.vertex_n_cells)
    jmask = np.zeros(net.n_vertices, bool)
    jmask[cv[u[net.cell_of_entry]]] = True
    n3, n4 = int(np.sum(jmask & (nvc >= 3))), int(np.sum(jmask & (nvc >= 4)))
    out["frac_4fold"] = n4 / n3 if n3 else 0.0
    return out


def elongation(inertia: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-cell elongation ε = (λ1 − λ2)/(λ1 + λ2) in [0, 1) and axis θ (radians, [0, π)) of the
    second-moment tensors ``(Ixx, Iyy, Ixy)`` (C, 3); θ is the direction of the larger eigenvalue."""
    ixx, iyy, ixy = inertia[:, 0], inertia[:, 1], inertia[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        eps = np.hypot(ixx - iyy, 2.0 * ixy) / (ixx + iyy)
    theta = np.mod(0.5 * np.arctan2(2.0 * ixy, ixx - iyy), np.pi)
    return eps, theta


MOORS_NORMAL = 1.2330951154852172
"""Moors' octile kurtosis of a normal distribution; ``log_area_moors`` of a sample without spread."""


def moors_kurtosis(x: np.ndarray) -> float:
    """Moors' octile kurtosis ``((O7 − O5) + (O3 − O1)) / (O6 − O2)`` of a sample (``O_k``: the
    k-th octile): 1.233 for a normal sample, near 0 for two well separated equal modes, and
    unmoved by a few outliers (a handful of mis-segmented cells), unlike the moment kurtosis.
    NaN for fewer than 8 values or a sample without spread."""
    x = np.asarray(x, dtype=float)
    if x.size < 8:
        return math.nan
    o = np.quantile(x, [1 / 8, 2 / 8, 3 / 8, 5 / 8, 6 / 8, 7 / 8])
    den = o[4] - o[1]
    return float(((o[5] - o[3]) + (o[2] - o[0])) / den) if den > 1e-12 else math.nan


def _size_and_elongation(cells: _Cells) -> dict:
    """The shape of the cell-size distribution (log areas) and the cells' elongation and its order."""
    u = cells.used
    la = np.log(cells.area[u])
    d = la - la.mean()
    s = d.std()
    skew = float(np.mean(d ** 3) / s ** 3) if s > 1e-12 else 0.0
    kurt = float(np.mean(d ** 4) / s ** 4 - 3.0) if s > 1e-12 else 0.0
    eps, theta = elongation(cells.inertia[u])
    q = np.mean(eps * np.cos(2 * theta)), np.mean(eps * np.sin(2 * theta))
    moors = moors_kurtosis(la)
    if not np.isfinite(moors):  # too few cells or no spread: the normal value, as kurt falls back to 0
        moors = MOORS_NORMAL
    return {"log_area_skew": skew, "log_area_kurt": kurt, "log_area_moors": moors,
            "elong_mean": float(eps.mean()),
            "elong_order": float(np.hypot(*q)), "elong_axis_deg": nematic_axis_deg(complex(q[0], q[1]))}


def _neighbour_correlations(net: Any, cells: _Cells) -> dict:
    """Correlations of p and of n between neighbouring cells, and the Aboav-Weaire parameter."""
    u = cells.used
    C = net.n_cells
    ec = np.asarray(net.edge_cells)
    ec = ec[(ec[:, 1] >= 0) & (ec[:, 0] != ec[:, 1])]
    ec = ec[u[ec[:, 0]] & u[ec[:, 1]]]
    si = np.concatenate([ec[:, 0], ec[:, 1]])  # neighbours across every shared edge, both ways
    sj = np.concatenate([ec[:, 1], ec[:, 0]])
    pc = np.full(C, np.nan)
    pc[u] = cells.perimeter[u] / np.sqrt(cells.area[u])
    nn = cells.n_sides.astype(np.float64)
    deg = np.bincount(si, minlength=C)
    have = deg > 0
    m = np.bincount(si, weights=nn[sj], minlength=C)[have] / deg[have]
    x = nn[have] - 6.0
    y = nn[have] * (m - 6.0)
    vx = x.var()
    aw = float(-np.mean((x - x.mean()) * (y - y.mean())) / vx) if x.size > 1 and vx > 1e-12 else 0.0
    return {"p_nn_corr": _corr(pc[si], pc[sj]), "n_nn_corr": _corr(nn[si], nn[sj]), "aw_a": aw}


def regular_shape_index(n: Any) -> np.ndarray:
    """Shape index ``P / sqrt(A)`` of the regular n-gon, ``sqrt(4 n tan(pi / n))``.

    Parameters
    ----------
    n : int or array_like of int
        Numbers of sides, each at least 3.

    Returns
    -------
    ndarray of float
        4.559 for n = 3, 4 for n = 4, 3.7224 for n = 6; tends to ``2 sqrt(pi)`` (the circle).

    Examples
    --------
    >>> [round(float(v), 4) for v in regular_shape_index([3, 4, 6])]
    [4.559, 4.0, 3.7224]
    """
    n = np.asarray(n, dtype=np.float64)
    if np.any(n < 3):
        raise ValueError(f"a polygon has at least 3 sides, got {n.min():g}")
    return np.sqrt(4.0 * n * np.tan(np.pi / n))


def _size_topology_statistics(cells: _Cells) -> dict:
    """How cell size goes with topology and shape (Lewis's law and its kin).

    A stretched tissue is held by junction tension, and tension ties a cell's area to its number
    of sides; a tissue near its rest area keeps the target areas its cells were born with,
    whatever their sides. These couplings carry the stretch where cell-to-cell variability
    blurs ⟨p⟩ and Δ_CVT (measured: ``benchmarks/feature_ablation.py``).
    """
    u = cells.used
    la = np.log(cells.area[u])
    n = cells.n_sides[u].astype(np.float64)
    p = cells.perimeter[u] / np.sqrt(cells.area[u])
    rel = cells.area[u] / cells.area[u].mean()
    vn = n.var()
    slope = float(np.mean((n - n.mean()) * (rel - rel.mean())) / vn) if n.size > 1 and vn > 1e-12 else 0.0
    excess = p - regular_shape_index(np.maximum(n, 3.0))
    return {"area_n_corr": _corr(la, n, 1.0), "lewis_slope": slope, "area_excess_corr": _corr(la, excess, 1.0)}


def _junction_angles(net: Any, cells: _Cells) -> dict:
    """Median deviation from 120° of the corner angles at three-cell junctions between used cells.

    Tension balance sets these angles: equal tensions give 120°, and the spread of tensions
    between junctions, relative to their mean, sets how far they stray. A descriptor, not an
    inference feature: it reads active tension fluctuations as much as the stretch.
    """
    cv = np.asarray(net.cell_vertices)
    coe = np.asarray(net.cell_of_entry)
    d = np.asarray(net.edge_vectors, dtype=np.float64)  # entry k -> next entry
    a, b = d[net.prev_entry], d
    # cells are counter-clockwise: the corner angle is pi minus the signed turn at the vertex
    turn = np.arctan2(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0], np.einsum("ij,ij->i", a, b))
    corner = np.degrees(np.pi - turn)
    unused_at = np.bincount(cv[~cells.used[coe]], minlength=net.n_vertices)
    ok = (np.asarray(net.vertex_n_cells)[cv] == 3) & (unused_at[cv] == 0)
    if not ok.any():
        return {"angle_dev": 0.0}
    return {"angle_dev": float(np.median(np.abs(corner[ok] - 120.0)))}


def _quantizer_statistics(net: Any, dc: DeltaCVT, *, extended: bool, sigma: float, pairs: int | None,
                          seed: int) -> dict:
    """The Voronoi quantizer energy of the centroids and its landscape's steepness (Fig. S2)."""
    steep, curv, eqv = eq_steepness(dc.voronoi.points, box=dc.voronoi.space, which=dc.eligible[dc.sites], sigma=sigma,
                                    pairs=pairs if extended else 0, seed=seed, vor=dc.voronoi)
    out = {"eq_voronoi": eqv, "eq_curvature": curv}
    if extended:
        out["eq_steepness"] = steep
    return out


def _counts(net: Any, cells: _Cells, dc: DeltaCVT) -> dict:
    """How many cells were segmented, left out and why, and how Δ_CVT's entries were resolved."""
    n_entries = max(dc.n_matched + dc.n_swapped + dc.n_fallback, 1)
    return {"n_cells_total": net.n_cells, "n_border": int(cells.border.sum()),
            "n_self_intersecting": int((~cells.simple).sum()), "n_degenerate": int(cells.degenerate.sum()),
            "n_dcvt_cells": int(dc.eligible.sum()), "dcvt_frac_swapped": dc.n_swapped / n_entries,
            "dcvt_frac_fallback": dc.n_fallback / n_entries}


def cell_table(net: Any) -> Any:
    """Per-cell observables as a :class:`pandas.DataFrame`, one row per cell.

    Parameters
    ----------
    net : Network, sim.Tissue or path

    Returns
    -------
    pandas.DataFrame
        Columns ``cell, n_sides, area, perimeter, shape_index, centroid_x, centroid_y,
        delta_cvt, border`` (as in ``DESIGN.md``), then ``self_intersecting, degenerate, used,
        dcvt_eligible, eq_cell`` (``J / A²``, the cell's dimensionless second moment).
        ``area, shape_index, centroid_*`` and ``eq_cell`` are NaN for self-intersecting
        cells, ``shape_index`` and ``eq_cell`` for zero-area cells, ``delta_cvt`` for cells
        not eligible. ``border`` includes cells with an edge facing the outside.
    """
    net = as_network(net)
    cells = _cells(net)
    try:
        dc = _dcvt(net, cells)
        dcvt, elig = dc.per_cell, dc.eligible
    except InputError:
        dcvt, elig = np.full(net.n_cells, np.nan), np.zeros(net.n_cells, bool)
    return _table(net, cells, dcvt, elig)


def _table(net: Any, cells: _Cells, dcvt: np.ndarray, elig: np.ndarray) -> Any:
    import pandas as pd

    bad = ~cells.simple | cells.degenerate
    area = np.where(cells.simple, cells.area, np.nan)
    eps, theta = elongation(cells.inertia)
    with np.errstate(divide="ignore", invalid="ignore"):
        shape = np.where(bad, np.nan, cells.perimeter / np.sqrt(np.abs(cells.area)))
        eqc = np.where(bad, np.nan, cells.polar / cells.area**2)
    return pd.DataFrame(
        {
            "cell": np.arange(net.n_cells),
            "n_sides": cells.n_sides,
            "area": area,
            "perimeter": cells.perimeter,
            "shape_index": shape,
            "centroid_x": cells.centroid[:, 0],
            "centroid_y": cells.centroid[:, 1],
            "delta_cvt": dcvt,
            "border": cells.border,
            "self_intersecting": ~cells.simple,
            "degenerate": cells.degenerate,
            "used": cells.used,
            "dcvt_eligible": elig,
            "eq_cell": eqc,
            "elongation": eps,
            "elongation_axis_deg": np.degrees(theta),
        }
    )


def vertex_table(net: Any) -> Any:
    """Per-vertex table of ``DESIGN.md``'s ``<stem>_vertices.csv``.

    Parameters
    ----------
    net : Network, sim.Tissue or path

    Returns
    -------
    pandas.DataFrame
        Columns ``vertex, x, y, n_cells_meeting`` (the number of cell entries at the vertex:
        3 at a tri-junction, 4+ at higher-order junctions, 1–2 on an open network's edge).
    """
    import pandas as pd

    net = as_network(net)
    v = np.asarray(net.vertices)
    return pd.DataFrame(
        {"vertex": np.arange(net.n_vertices), "x": v[:, 0], "y": v[:, 1], "n_cells_meeting": net.vertex_n_cells}
    )


def edge_table(net: Any) -> Any:
    """Per-edge table of ``DESIGN.md``'s ``<stem>_edges.csv``.

    Parameters
    ----------
    net : Network, sim.Tissue or path

    Returns
    -------
    pandas.DataFrame
        Columns ``edge, vertex_a, vertex_b, cell_a, cell_b, length`` (``cell_b = -1`` for an
        edge facing the outside; lengths are minimum-image on a periodic network).
    """
    import pandas as pd

    net = as_network(net)
    ev, ec = np.asarray(net.edge_vertices), np.asarray(net.edge_cells)
    return pd.DataFrame(
        {
            "edge": np.arange(net.n_edges),
            "vertex_a": ev[:, 0],
            "vertex_b": ev[:, 1],
            "cell_a": ec[:, 0],
            "cell_b": ec[:, 1],
            "length": net.edge_length(),
        }
    )
