"""Shape anisotropy of a tissue: elongation tensors, p-fold shape functions, junction orientations.

Every quantity here is either a **tensor** or direction, which turns with the tissue (a rotation
by α turns a nematic by 2α and an axis by α), or a **scalar invariant** of one, which does not
(``tests/test_anisotropy.py`` checks both on rotated copies). The scalars are the ones an
inference may use; the directions say where the anisotropy points.

Per tissue (the keys of :data:`ANISOTROPY_OBSERVABLES`, added to
:func:`cvtinfer.observables.summary.measure`):

* **mean elongation tensor** ``Q = ⟨ε (cos 2θ, sin 2θ)⟩`` of the cells' area second-moment
  tensors (ε, θ from :func:`cvtinfer.observables.summary.elongation`; its magnitude and axis are
  ``elong_order`` and ``elong_axis_deg``): components ``elong_qxx``, ``elong_qxy``;
* **mean shape tensor** ``M = ⟨I / A²⟩`` (``I`` the area second moments about the centroid, ``A``
  the area): ``shape_log_ratio = ½ ln(λ1 / λ2)`` and its axis ``shape_axis_deg``. An affine
  stretch by ``(f1, f2)`` of cells whose mean shape tensor is isotropic gives exactly
  ``ln(f1 / f2)``, i.e. ``2 ln(1 + e_aniso)`` (:class:`sim.effects.AnisoStaticStretch`);
* **p-fold shape functions** of Armengol-Collado et al. (*Nature Physics* 2023, "Epithelia are
  multiscale active liquid crystals"), per cell ``γ_p = Σ_v |r_v|^p e^{i p φ_v} / Σ_v |r_v|^p``
  over the cell's vertices (corners) ``r_v = |r_v| e^{i φ_v}`` relative to their mean: the
  magnitudes ``gamma2_mean = ⟨|γ2|⟩``, ``gamma6_mean = ⟨|γ6|⟩`` (what they report per image), the
  tissue-wide orders ``gamma2_order = |⟨γ2⟩|``, ``gamma6_order = |⟨γ6⟩|`` and the nematic axis
  ``gamma2_axis_deg``. This reproduces their published per-cell values to rounding on their
  own polygons (``tests/test_anisotropy_realdata.py``);
* **junction orientations**: the length-weighted nematic of the junctions of the used cells,
  ``Q_e = Σ l e^{2iφ} / Σ l``: ``edge_order = |Q_e|``, ``edge_axis_deg``, and
  ``edge_q_along = Re(Q_e e^{-2iθ_Q})``, its signed projection on the cells' elongation axis
  (> 0: junctions run along the cells' long axis);
* **Δ_CVT along and across** the cells' elongation axis: the displacements ``d`` of the matched
  three-fold vertices (rule 1 of :mod:`cvtinfer.observables.cvt`) from their Voronoi vertices,
  split into ``|d · u|`` and ``|d · u⊥|`` and normalised per cell like Δ_CVT
  (``dcvt_along``, ``dcvt_across``; ``dcvt_aniso = (along − across) / (along + across)``).

Directions are ``atan2(dy, dx)`` in degrees in ``[0, 180)``; in an image ``x`` is the column and
``y`` the row, as in the network files.

Examples
--------
>>> import numpy as np
>>> from cvtinfer.geometry.voronoi import voronoi_tessellation
>>> from cvtinfer.observables.summary import measure
>>> g = np.stack(np.meshgrid(np.arange(8) + 0.5, np.arange(8) + 0.5), -1).reshape(-1, 2)
>>> sq = voronoi_tessellation(g, box=[8, 8])                     # a periodic square lattice
>>> o = measure(sq, extended=False)
>>> round(o["gamma2_mean"], 12), round(o["gamma6_mean"], 12), round(o["shape_log_ratio"], 12)
(0.0, 0.0, 0.0)
>>> wide = voronoi_tessellation(g * [1.5, 1.0], box=[12, 8])      # stretched 1.5 x along x
>>> o = measure(wide, extended=False)
>>> bool(abs(o["shape_log_ratio"] - np.log(1.5)) < 1e-12), round(o["shape_axis_deg"], 6) % 180
(True, 0.0)
"""

from __future__ import annotations

from typing import Any

import numpy as np

from cvtinfer.geometry.polygon import ring_coordinates

__all__ = ["ANISOTROPY_OBSERVABLES", "DIRECTIONAL", "anisotropy_statistics", "shape_functions", "cell_corners",
           "nematic_axis_deg"]

ANISOTROPY_OBSERVABLES: dict[str, str] = {
    "elong_qxx": "⟨ε cos 2θ⟩, xx component of the cells' mean elongation tensor (turns with the tissue)",
    "elong_qxy": "⟨ε sin 2θ⟩, xy component of the cells' mean elongation tensor (turns with the tissue)",
    "shape_log_ratio": "½ ln(λ1/λ2) of the mean shape tensor ⟨I/A²⟩ (affine stretch of isotropic cells by (f1, f2): ln(f1/f2))",
    "shape_axis_deg": "axis of λ1 of the mean shape tensor ⟨I/A²⟩, atan2(dy, dx) in degrees in [0, 180)",
    "gamma2_mean": "⟨|γ2|⟩, mean magnitude of the 2-fold shape function of Armengol-Collado et al. (2023), vertices about their mean",
    "gamma6_mean": "⟨|γ6|⟩, mean magnitude of the 6-fold shape function of Armengol-Collado et al. (2023)",
    "gamma2_order": "|⟨γ2⟩|, tissue-wide nematic order of the 2-fold shape functions",
    "gamma6_order": "|⟨γ6⟩|, tissue-wide hexatic order of the 6-fold shape functions",
    "gamma2_axis_deg": "axis of ⟨γ2⟩, arg/2 in degrees in [0, 180)",
    "edge_order": "|Σ l e^{2iφ}| / Σ l, length-weighted nematic order of the junctions of used cells",
    "edge_axis_deg": "axis of the junctions' nematic, degrees in [0, 180)",
    "edge_q_along": "Re(Q_edges e^{-2iθ}), the junctions' nematic projected on the cells' mean elongation axis θ (> 0: along)",
    "dcvt_along": "Δ_CVT of the matched three-fold vertices, displacement component along the cells' mean elongation axis",
    "dcvt_across": "Δ_CVT of the matched three-fold vertices, displacement component across the cells' mean elongation axis",
    "dcvt_aniso": "(dcvt_along − dcvt_across) / (dcvt_along + dcvt_across) (0 when both are 0)",
}
"""Every key :func:`anisotropy_statistics` returns, in order, with what it means."""

#: Keys that turn with the tissue (tensor components and axes), with the lead's elongation axis:
#: not features, and not invariant under rotation.
DIRECTIONAL = ("elong_axis_deg", "elong_qxx", "elong_qxy", "shape_axis_deg", "gamma2_axis_deg", "edge_axis_deg")


def nematic_axis_deg(z: complex) -> float:
    """Axis of a nematic ``z = |z| e^{2iθ}``: θ in degrees in ``[0, 180)`` (0 for ``z = 0``)."""
    deg = float(np.degrees(np.mod(0.5 * np.angle(z), np.pi)))
    return 0.0 if deg >= 180.0 else deg  # a tiny negative angle rounds up to 180


def cell_corners(net: Any, entry_nb: np.ndarray) -> np.ndarray:
    """(M,) bool: the cell entries that are corners (the neighbour across the edge changes there).

    A cell with fewer than three corners (e.g. a cell with one neighbour all round) counts every
    vertex as a corner, as ``n_sides`` does.
    """
    nxt = np.asarray(net.next_entry)
    prev = np.empty_like(nxt)
    prev[nxt] = np.arange(nxt.size)
    corner = entry_nb[prev] != entry_nb
    offsets = np.asarray(net.cell_offsets)
    few = np.add.reduceat(corner.astype(np.int64), offsets[:-1]) < 3
    corner |= np.repeat(few, np.diff(offsets))
    return corner


def shape_functions(net: Any, p: int, *, corners: np.ndarray | None = None) -> np.ndarray:
    """Per-cell p-fold shape function ``γ_p = Σ_v z_v^p / Σ_v |z_v|^p`` (Armengol-Collado et al. 2023).

    Parameters
    ----------
    net : Network
    p : int
        Order (2: nematic, 6: hexatic), >= 1.
    corners : (M,) ndarray of bool, optional
        The entries counted as vertices (default: every entry). ``z_v`` is each one's position
        relative to their mean, as a complex number ``x + i y``.

    Returns
    -------
    (C,) ndarray of complex
        ``|γ_p| <= 1``; 0 for a regular p-gon-free shape (a square has ``γ_2 = 0``, a regular
        hexagon ``|γ_6| = 1``); NaN where every counted vertex sits at the mean.

    Examples
    --------
    >>> import numpy as np
    >>> from cvtinfer.geometry.network import Network
    >>> t = np.arange(6) * np.pi / 3
    >>> hexagon = Network(np.stack([np.cos(t), np.sin(t)], 1), np.arange(6), [0, 6])
    >>> np.round(np.abs(shape_functions(hexagon, 6)), 12).tolist(), np.round(np.abs(shape_functions(hexagon, 2)), 12).tolist()
    ([1.0], [0.0])
    """
    if int(p) != p or p < 1:
        raise ValueError(f"the order p must be a positive integer, got {p!r}")
    offsets = np.asarray(net.cell_offsets)
    rel = ring_coordinates(net)
    w = np.ones(rel.shape[0]) if corners is None else np.asarray(corners, dtype=np.float64)
    n = np.add.reduceat(w, offsets[:-1])
    mean = np.add.reduceat(rel * w[:, None], offsets[:-1], axis=0) / n[:, None]
    z = rel - np.repeat(mean, np.diff(offsets), axis=0)
    zc = z[:, 0] + 1j * z[:, 1]
    num = np.add.reduceat(w * zc ** int(p), offsets[:-1])
    den = np.add.reduceat(w * np.abs(zc) ** int(p), offsets[:-1])
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(den > 0, num / den, np.nan + 0j)


def anisotropy_statistics(net: Any, *, used: np.ndarray, area: np.ndarray, inertia: np.ndarray,
                          entry_nb: np.ndarray, elongation: tuple[np.ndarray, np.ndarray], dcvt: Any) -> dict:
    """The tissue observables of :data:`ANISOTROPY_OBSERVABLES` (plain floats, never NaN).

    Parameters
    ----------
    net : Network
    used : (C,) ndarray of bool
        Cells in the statistics.
    area : (C,) ndarray
        Cell areas.
    inertia : (C, 3) ndarray
        Area second moments ``(Ixx, Iyy, Ixy)`` about the centroids.
    entry_nb : (M,) ndarray of int
        The cell across the edge leaving every cell entry (-1 where none).
    elongation : ((C,) ndarray, (C,) ndarray)
        Per-cell elongation ε and axis θ (radians).
    dcvt : cvtinfer.observables.cvt.DeltaCVT
        The tissue's Δ_CVT (its Voronoi diagram and eligible cells).
    """
    u = np.asarray(used, bool)
    eps, theta = (np.asarray(a, dtype=np.float64)[u] for a in elongation)
    q = complex(np.mean(eps * np.exp(2j * theta)))
    axis = nematic_axis_deg(q)
    out: dict[str, float] = {"elong_qxx": q.real, "elong_qxy": q.imag}
    out.update(_shape_tensor(area[u], inertia[u]))
    corners = cell_corners(net, np.asarray(entry_nb))
    g2, g6 = (shape_functions(net, p, corners=corners)[u] for p in (2, 6))
    g2, g6 = g2[np.isfinite(g2)], g6[np.isfinite(g6)]
    m2 = complex(g2.mean()) if g2.size else 0j
    out.update(gamma2_mean=float(np.abs(g2).mean()) if g2.size else 0.0,
               gamma6_mean=float(np.abs(g6).mean()) if g6.size else 0.0,
               gamma2_order=abs(m2), gamma6_order=abs(complex(g6.mean())) if g6.size else 0.0,
               gamma2_axis_deg=nematic_axis_deg(m2))
    qe = _edge_nematic(net, u)
    out.update(edge_order=abs(qe), edge_axis_deg=nematic_axis_deg(qe),
               edge_q_along=float((qe * np.exp(-2j * np.radians(axis))).real))
    out.update(_dcvt_split(net, dcvt, np.radians(axis), area))
    return {k: float(out[k]) for k in ANISOTROPY_OBSERVABLES}


def _shape_tensor(area: np.ndarray, inertia: np.ndarray) -> dict:
    """``½ ln(λ1/λ2)`` and axis of ``⟨I / A²⟩`` over the given cells."""
    m = np.mean(inertia / (area ** 2)[:, None], axis=0) if area.size else np.zeros(3)
    mxx, myy, mxy = m
    half_tr = 0.5 * (mxx + myy)
    r = float(np.hypot(0.5 * (mxx - myy), mxy))
    lo = half_tr - r
    ratio = 0.5 * float(np.log((half_tr + r) / lo)) if lo > 0 and half_tr > 0 else 0.0
    return {"shape_log_ratio": ratio, "shape_axis_deg": nematic_axis_deg(complex(mxx - myy, 2.0 * mxy))}


def _edge_nematic(net: Any, used: np.ndarray) -> complex:
    """``Σ l e^{2iφ} / Σ l`` over the junctions with a used cell on at least one side."""
    ev, ec = np.asarray(net.edge_vertices), np.asarray(net.edge_cells)
    keep = (ec[:, 0] != ec[:, 1]) & (used[ec[:, 0]] | np.where(ec[:, 1] >= 0, used[np.maximum(ec[:, 1], 0)], False))
    v = np.asarray(net.vertices)
    d = net.minimum_image(v[ev[keep, 1]] - v[ev[keep, 0]])
    z = d[:, 0] + 1j * d[:, 1]
    length = np.abs(z)
    ok = length > 0
    total = length[ok].sum()
    return complex((z[ok] ** 2 / length[ok]).sum() / total) if total > 0 else 0j


def _dcvt_split(net: Any, dc: Any, axis: float, area: np.ndarray) -> dict:
    """Δ_CVT of the matched three-fold vertices, split along / across the direction ``axis`` (radians)."""
    vor = dc.voronoi
    C = net.n_cells
    cv, coe = np.asarray(net.cell_vertices), np.asarray(net.cell_of_entry)
    nvc = np.asarray(net.vertex_n_cells)
    cell_site = np.full(C, -1)
    cell_site[np.asarray(dc.sites)] = np.arange(len(dc.sites))
    ent = np.flatnonzero(np.asarray(dc.eligible)[coe] & (nvc[cv] == 3))
    zero = {"dcvt_along": 0.0, "dcvt_across": 0.0, "dcvt_aniso": 0.0}
    if not ent.size:
        return zero
    order = np.argsort(cv, kind="stable")
    vcells = coe[order]
    voff = np.searchsorted(cv[order], np.arange(net.n_vertices + 1))
    vert = cv[ent]
    cells3 = vcells[voff[vert][:, None] + np.arange(3)]
    sites = cell_site[cells3]
    ok = np.all(sites >= 0, axis=1)
    ent, vert, sites = ent[ok], vert[ok], sites[ok]
    at = vor.space.wrap(np.asarray(net.vertices, dtype=np.float64)[vert])
    shift = np.round(vor.space.fractional(at[:, None, :] - vor.points[sites])).astype(np.int64)
    tri = vor.find_triangles(sites, shift)
    hit = tri >= 0
    if not hit.any():
        return zero
    d = vor.minimum_image(at[hit] - vor.circumcentres[tri[hit]])
    u = np.array([np.cos(axis), np.sin(axis)])
    along, across = np.abs(d @ u), np.abs(d @ np.array([-u[1], u[0]]))
    cell = coe[ent[hit]]
    count = np.bincount(cell, minlength=C)
    have = count > 0
    norm = count[have] * np.sqrt(area[have])
    a = float(np.mean(np.bincount(cell, weights=along, minlength=C)[have] / norm))
    b = float(np.mean(np.bincount(cell, weights=across, minlength=C)[have] / norm))
    return {"dcvt_along": a, "dcvt_across": b, "dcvt_aniso": (a - b) / (a + b) if a + b > 0 else 0.0}
