"""Centroidal Voronoi geometry of a polygon network: Δ_CVT and quantizer energies.

The measurements of the paper's supplement ("CVT measurements", Fig. S2):

* :func:`voronoi_of_centroids` — the Delaunay triangulation of the cell centroids and its
  dual Voronoi diagram, periodic (centroids tiled with their images near the box) or open;
* :func:`delta_cvt` — per cell ``Δ_a = (1 / (N_a √A_a)) Σ_i |r_i − r_i^v|``, network
  vertex ``r_i`` against the Voronoi vertex ``r_i^v`` of the same cells, with the swapped-
  junction convention written out in ``docs/observables.md`` (and below);
* :func:`quantizer_energy` — ``E_q = Σ_i ∫_{cell i} |x − x_i|² dx`` over the network's own
  cells about their centroids, exact polygon second moments, made dimensionless by ``N·Ā²``;
* :func:`voronoi_quantizer_energy` and :func:`eq_steepness` — the same energy for the
  Voronoi regions of a set of generators, and its mean fractional rise when every
  generator is displaced by Gaussian noise (the supplement's Fig. S2).

Δ_CVT convention
----------------
For every cell entry (cell ``a``, network vertex ``i``) where at least three cells meet:

1. **Matched.** ``r^v`` is the mean of the circumcentres of the Delaunay triangles that
   contain ``a`` and whose three cells all meet at ``i``. At a three-fold vertex that is the
   Voronoi vertex of the same three cells; at a four-fold vertex (images) the Voronoi
   diagram generically has two vertices joined by a short edge, and cells in both triangles
   take their mean.
2. **Swapped.** A three-fold vertex ``(a, b, c)`` without its Voronoi vertex sits on a
   network edge ``a|b`` whose other end ``(a, b, d)`` is also unmatched, while the Voronoi
   diagram has the edge ``c|d`` between triangles ``(a, c, d)`` and ``(b, c, d)`` instead (a
   T1 swap). Both ends of the edge, for every cell meeting there, take the displacement
   ``|midpoint of network edge a|b − midpoint of Voronoi edge c|d|``. A vertex at the end of
   several such edges takes the mean.
3. **Fallback.** Any other unmatched entry (several overlapping swaps, four-fold vertices
   without a matching triangle) takes the distance from ``r_i`` to the nearest vertex of cell
   ``a``'s own Voronoi region.

Vertices where only two cells meet (points inside a junction, e.g. from traced outlines) are
not junctions and are left out of ``N_a``. ``Δ_CVT`` is the mean of ``Δ_a`` over the eligible
cells: cells used in the statistics whose network neighbours are all used too (on an open
network, no border cell and no cell touching the outside).
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations
from typing import Any, NamedTuple

import numpy as np

from cvtinfer.errors import InputError

__all__ = [
    "CentroidVoronoi",
    "DeltaCVT",
    "voronoi_of_centroids",
    "delta_cvt",
    "quantizer_energy",
    "cell_polar_moment",
    "voronoi_quantizer_energy",
    "eq_steepness",
    "voronoi_network",
    "EQ_SIGMA",
    "EQ_PAIRS",
    "auto_pairs",
]

EQ_SIGMA = 0.05
"""Default standard deviation of the centroid displacement in :func:`eq_steepness`, in units of √Ā."""
EQ_PAIRS = 4
"""Antithetic noise pairs (± the same displacement) that :func:`eq_steepness` draws for 256 regions."""


def auto_pairs(n_regions: int) -> int:
    """Antithetic pairs for ``n_regions`` regions: ``ceil(EQ_PAIRS · 256 / n)``, between 1 and 16."""
    return int(min(16, max(1, -(-EQ_PAIRS * 256 // max(n_regions, 1)))))


# ---------------------------------------------------------------------------- Delaunay


def _circumcentres(p: np.ndarray) -> np.ndarray:
    """Circumcentres of triangles ``p`` (T, 3, 2); non-finite for collinear triangles."""
    a = p[:, 0]
    b = p[:, 1] - a
    c = p[:, 2] - a
    d = 2.0 * (b[:, 0] * c[:, 1] - b[:, 1] * c[:, 0])
    b2 = (b * b).sum(axis=1)
    c2 = (c * c).sum(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        ux = (c[:, 1] * b2 - b[:, 1] * c2) / d
        uy = (b[:, 0] * c2 - c[:, 0] * b2) / d
    return a + np.stack([ux, uy], axis=1)


def _tile(points: np.ndarray, box: np.ndarray, margin: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Points plus their periodic images within ``margin`` of the box; originals first."""
    h = int(np.ceil(margin / box.min()))
    rng = np.arange(-h, h + 1)
    sx, sy = np.meshgrid(rng, rng, indexing="ij")
    shifts = np.stack([sx.ravel(), sy.ravel()], axis=1)
    shifts = shifts[np.argsort((shifts != 0).any(axis=1), kind="stable")]  # (0, 0) first
    n = len(points)
    out_p, out_id, out_s = [points], [np.arange(n)], [np.zeros((n, 2), np.int64)]
    for s in shifts[1:]:
        q = points + s * box
        keep = np.all((q >= -margin) & (q <= box + margin), axis=1)
        idx = np.flatnonzero(keep)
        out_p.append(q[idx])
        out_id.append(idx)
        out_s.append(np.broadcast_to(s, (idx.size, 2)))
    return np.concatenate(out_p), np.concatenate(out_id), np.concatenate(out_s).astype(np.int64), h


def _qhull(points: np.ndarray, what: str):
    from scipy.spatial import Delaunay, QhullError

    if len(points) < 3:
        raise InputError(f"{what}: {len(points)} point(s); a Voronoi diagram needs at least three centroids")
    try:
        # Centred first: Qhull's tolerances scale with the coordinates' magnitude, so cells of
        # size 1 at x ~ 1e7 (or 1e-3 at 1e4) were merged as "coincident" and dropped.
        # Only the simplices / hull indices are used, which translation leaves unchanged.
        return Delaunay(points - points.mean(axis=0))
    except QhullError as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else "degenerate input"
        raise InputError(
            f"{what}: Qhull cannot triangulate the {len(points)} centroids (all collinear or coincident?): {first}"
        ) from None


@dataclass(frozen=True)
class CentroidVoronoi:
    """Delaunay triangulation of generators and its dual Voronoi diagram.

    Attributes
    ----------
    points : (n, 2) ndarray
        The generators (wrapped into the box when periodic).
    box : (2,) ndarray or None
        Periodic box, or None for an open diagram.
    tiled : (P, 2) ndarray
        Generators and the periodic images used; rows ``0..n-1`` are ``points``.
    tiled_id : (P,) ndarray of int
        Generator each tiled point is an image of.
    tiled_shift : (P, 2) ndarray of int
        Box shift of each tiled point (``tiled = points[tiled_id] + tiled_shift * box``).
    simplices : (T, 3) ndarray of int
        Counter-clockwise triangles of tiled points, each with at least one original vertex.
    circumcentres : (T, 2) ndarray
        Voronoi vertices (circumcentres of ``simplices``), in tiled coordinates.
    missing : (n,) ndarray of bool
        Generators that are in no triangle (Qhull drops exact duplicates).
    unbounded : (n,) ndarray of bool
        Generators on the convex hull of an open diagram (unbounded Voronoi region).
    """

    points: np.ndarray
    box: np.ndarray | None
    tiled: np.ndarray
    tiled_id: np.ndarray
    tiled_shift: np.ndarray
    simplices: np.ndarray
    circumcentres: np.ndarray
    missing: np.ndarray
    unbounded: np.ndarray
    _h: int = 0
    _margin: float = float("inf")

    @property
    def n_points(self) -> int:
        """Number of generators n."""
        return int(self.points.shape[0])

    # ---- canonical keys of triangles: (cell ids, relative image shifts), translation-free
    def _code_base(self) -> tuple[int, int]:
        h = max(self._h, 1)
        return 2 * h + 1, 4 * h + 1

    def triangle_keys(self, ids: np.ndarray, shifts: np.ndarray) -> np.ndarray:
        """Canonical int64 keys of triangles given by generator ids (T, 3) and image shifts (T, 3, 2).

        Two triangles get the same key iff they are the same generators in the same relative
        images (i.e. the same Voronoi vertex up to a whole-box translation).
        """
        n = self.n_points
        s, r = self._code_base()
        h = (s - 1) // 2
        if float(n) ** 3 * float(r) ** 4 >= 2.0**62:
            raise InputError(f"{n} cells is beyond the {int((2.0**62 / r**4) ** (1 / 3))} that Δ_CVT keys support")
        ids = np.asarray(ids, np.int64)
        shifts = np.asarray(shifts, np.int64)
        code = (ids * s + (shifts[..., 0] + h)) * s + (shifts[..., 1] + h)
        code = np.sort(code, axis=1)
        sid = code // (s * s)
        sx = (code // s) % s - h
        sy = code % s - h
        rx = sx[:, 1:] - sx[:, :1] + 2 * h
        ry = sy[:, 1:] - sy[:, :1] + 2 * h
        rel = (rx * r + ry) * 1  # in [0, r²)
        return ((sid[:, 0] * n + sid[:, 1]) * n + sid[:, 2]) * (r**4) + rel[:, 0] * (r * r) + rel[:, 1]

    def _key_table(self) -> tuple[np.ndarray, np.ndarray]:
        cached = self.__dict__.get("_keys")
        if cached is None:
            keys = self.triangle_keys(self.tiled_id[self.simplices], self.tiled_shift[self.simplices])
            order = np.argsort(keys, kind="stable")
            cached = (keys[order], order)
            object.__setattr__(self, "_keys", cached)
        return cached

    def find_triangles(self, ids: np.ndarray, shifts: np.ndarray) -> np.ndarray:
        """Index into :attr:`simplices` of each queried triangle, or -1 where it is not Delaunay.

        Parameters
        ----------
        ids : (Q, 3) array of int
            Generator ids.
        shifts : (Q, 3, 2) array of int
            Image of each generator (only differences matter).
        """
        skeys, order = self._key_table()
        q = self.triangle_keys(ids, shifts)
        pos = np.searchsorted(skeys, q)
        pos = np.minimum(pos, skeys.size - 1)
        t = np.where(skeys[pos] == q, order[pos], -1)
        # a flat (collinear) triangle has no Voronoi vertex to offer
        t[(t >= 0) & ~np.isfinite(self.circumcentres[np.maximum(t, 0), 0])] = -1
        return t

    def incident(self) -> tuple[np.ndarray, np.ndarray]:
        """Triangles around every generator as CSR ``(triangle indices, offsets)`` (unordered)."""
        cached = self.__dict__.get("_incident")
        if cached is None:
            flat = self.simplices.ravel()
            tri = np.repeat(np.arange(self.simplices.shape[0]), 3)
            own = flat < self.n_points
            flat, tri = flat[own], tri[own]
            order = np.argsort(flat, kind="stable")
            offsets = np.searchsorted(flat[order], np.arange(self.n_points + 1))
            cached = (tri[order], offsets)
            object.__setattr__(self, "_incident", cached)
        return cached

    def minimum_image(self, d: np.ndarray) -> np.ndarray:
        """Minimum-image displacement (identity when open)."""
        if self.box is None:
            return d
        return d - self.box * np.round(d / self.box)

    def region_moments(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Area, centroid and polar moment about its generator of every Voronoi region.

        Returns
        -------
        area : (n,) ndarray
        centroid : (n, 2) ndarray
            In the frame of :attr:`points` (may lie outside the box when periodic).
        polar : (n,) ndarray
            ``∫_{V_i} |x − x_i|² dx``.
        Unbounded or missing regions are NaN.

        Notes
        -----
        Each region is the union, over its Delaunay triangles ``(p, q, r)`` (ccw), of the
        signed triangles ``(p, m_pq, c)`` and ``(p, c, m_pr)``, with ``c`` the circumcentre and
        ``m`` edge midpoints: exact, also for obtuse triangles, without ordering the region.
        """
        return _region_moments(self.tiled, self.simplices, self.circumcentres, self.n_points, self.missing | self.unbounded)

    def hessian_trace(self) -> np.ndarray:
        """Trace of the diagonal 2×2 Hessian block of the CVT energy at every generator.

        ``tr ∂²E^V/∂x_i² = 4 A_i − 2 Σ_j ∫_{e_ij} |x − x_i|² / |x_j − x_i| ds`` (the boundary
        term comes from the Voronoi edges moving with ``x_i``). For isotropic noise of variance
        ``s²`` per coordinate, ``E[ΔE^V] = ½ s² Σ_i tr H_ii + O(s⁴)``.

        Returns
        -------
        (n,) ndarray
            NaN for unbounded or missing regions.
        """
        area, _, _, bnd = _region_moments(
            self.tiled, self.simplices, self.circumcentres, self.n_points, self.missing | self.unbounded, edges=True
        )
        return 4.0 * area - 2.0 * bnd

    def region_polygons(self) -> list[np.ndarray]:
        """Vertices (ccw) of every Voronoi region, in the frame of its generator (None if unbounded)."""
        tri, off = self.incident()
        out = []
        for i in range(self.n_points):
            if self.missing[i] or self.unbounded[i]:
                out.append(None)
                continue
            cc = self.circumcentres[tri[off[i] : off[i + 1]]]
            d = cc - self.points[i]
            poly = cc[np.argsort(np.arctan2(d[:, 1], d[:, 0]))]
            tol = 1e-12 * np.abs(d).max()
            step = np.hypot(*(poly - np.roll(poly, 1, axis=0)).T)
            poly = poly[step > tol] if np.any(step > tol) else poly[:1]
            out.append(poly)
        return out


def _region_moments(tiled, simplices, cc, n, bad, edges: bool = False):
    """Area, centroid, polar moment (and, with ``edges``, Σ_j ∫_{e_ij} |x − x_i|² / d_ij ds) per region."""
    own = simplices < n  # (T, 3): corners that are original generators
    t_idx, k_idx = np.nonzero(own)
    io = simplices[t_idx, k_idx]
    a = tiled[io]
    d1 = tiled[simplices[t_idx, (k_idx + 1) % 3]] - a
    d2 = tiled[simplices[t_idx, (k_idx + 2) % 3]] - a
    c = cc[t_idx] - a
    m1, m2 = 0.5 * d1, 0.5 * d2
    # the kite (x_i, m1, c, m2) as two signed triangles (0, u, v)
    u = np.concatenate([m1, c])
    v = np.concatenate([c, m2])
    ii = np.concatenate([io, io])
    ar = 0.5 * (u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0])
    w = u + v
    q = (u * u).sum(1) + (u * v).sum(1) + (v * v).sum(1)
    area = np.bincount(ii, ar, minlength=n)
    fx = np.bincount(ii, ar * w[:, 0], minlength=n)
    fy = np.bincount(ii, ar * w[:, 1], minlength=n)
    polar = np.bincount(ii, ar * q, minlength=n) / 6.0
    with np.errstate(divide="ignore", invalid="ignore"):
        centroid = tiled[:n] + np.stack([fx, fy], axis=1) / (3.0 * area[:, None])
    out = [area, centroid, polar]
    if edges:
        # boundary pieces m1 -> c (on the bisector of edge 1) and c -> m2 (edge 2), signed
        # along the counter-clockwise tangent of the region, weighted by 1 / |x_j - x_i|
        dj = np.concatenate([d1, d2])
        dl = np.hypot(dj[:, 0], dj[:, 1])
        ell = ((v - u) * np.stack([-dj[:, 1], dj[:, 0]], axis=1)).sum(1) / dl
        out.append(np.bincount(ii, ell * q / (3.0 * dl), minlength=n))
    for arr in out:
        arr[bad] = np.nan
    return tuple(out)


def voronoi_of_centroids(points: Any, *, box: Any = None, what: str = "network") -> CentroidVoronoi:
    """Delaunay triangulation and Voronoi diagram of generators (cell centroids).

    Parameters
    ----------
    points : (n, 2) array_like of float
        Generators, e.g. ``net.cell_centroid()``.
    box : (2,) array_like, optional
        Periodic box: the generators are wrapped into it and tiled with their images until
        every triangle around an original generator is certified (its circumcircle lies
        inside the tiled region, so no missing image could fall in it).
    what : str, default "network"
        Names the input in error messages.

    Returns
    -------
    CentroidVoronoi

    Raises
    ------
    InputError
        Fewer than three generators, or all collinear/coincident (Qhull cannot triangulate).

    Examples
    --------
    >>> import numpy as np
    >>> from cvtinfer.observables.cvt import voronoi_of_centroids
    >>> g = np.stack(np.meshgrid(np.arange(4) + 0.5, np.arange(4) + 0.5), -1).reshape(-1, 2)
    >>> vor = voronoi_of_centroids(g, box=[4, 4])
    >>> area, centroid, polar = vor.region_moments()
    >>> np.allclose(area, 1.0), np.allclose(polar, 1 / 6)
    (True, True)
    """
    pts = np.array(points, dtype=np.float64, copy=True)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise InputError(f"{what}: generators must have shape (n, 2), got {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise InputError(f"{what}: generators must be finite")
    n = len(pts)
    if box is None:
        tri = _qhull(pts, what)
        simp = np.ascontiguousarray(tri.simplices, dtype=np.int64)
        simp = _ccw(pts, simp)
        cc = _circumcentres(pts[simp])
        missing = np.ones(n, bool)
        missing[simp.ravel()] = False
        unbounded = np.zeros(n, bool)
        unbounded[tri.convex_hull.ravel()] = True
        return CentroidVoronoi(pts, None, pts, np.arange(n), np.zeros((n, 2), np.int64), simp, cc, missing, unbounded, 0)
    box = np.asarray(box, dtype=np.float64).reshape(2)
    pts = np.mod(pts, box)
    pts[pts >= box] = 0.0
    margin = 2.0 * np.sqrt(box.prod() / max(n, 1))
    for _ in range(8):
        tiled, tid, tsh, h = _tile(pts, box, margin)
        tri = _qhull(tiled, what)
        simp = np.ascontiguousarray(tri.simplices, dtype=np.int64)
        simp = simp[(simp < n).any(axis=1)]
        simp = _ccw(tiled, simp)
        cc = _circumcentres(tiled[simp])
        rad = np.hypot(*(cc - tiled[simp[:, 0]]).T)
        ok = np.all(np.isfinite(cc)) and np.all(cc - rad[:, None] >= -margin) and np.all(cc + rad[:, None] <= box + margin)
        if ok:
            break
        margin *= 2.0
    else:  # pragma: no cover - only for pathological inputs
        raise InputError(f"{what}: could not certify the periodic Delaunay triangulation of the centroids")
    missing = np.ones(n, bool)
    missing[simp[simp < n]] = False
    return CentroidVoronoi(pts, box, tiled, tid, tsh, simp, cc, missing, np.zeros(n, bool), h, margin)


def _ccw(p: np.ndarray, simp: np.ndarray) -> np.ndarray:
    a, b, c = p[simp[:, 0]], p[simp[:, 1]], p[simp[:, 2]]
    cw = ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])) < 0
    simp = simp.copy()
    simp[cw, 1], simp[cw, 2] = simp[cw, 2], simp[cw, 1].copy()
    return simp


# ---------------------------------------------------------------------------- Δ_CVT


class DeltaCVT(NamedTuple):
    """Result of :func:`delta_cvt`.

    Attributes
    ----------
    value : float
        Mean of ``per_cell`` over the eligible cells.
    per_cell : (C,) ndarray
        ``Δ_a`` of every cell (NaN where not eligible).
    eligible : (C,) ndarray of bool
        Cells that enter the mean.
    n_matched, n_swapped, n_fallback : int
        Cell–vertex entries of eligible cells resolved by each rule of the convention.
    voronoi : CentroidVoronoi
        The diagram of the generators.
    sites : (n,) ndarray of int
        The cell of every generator.
    """

    value: float
    per_cell: np.ndarray
    eligible: np.ndarray
    n_matched: int
    n_swapped: int
    n_fallback: int
    voronoi: CentroidVoronoi
    sites: np.ndarray


def _vertex_cells(net: Any) -> tuple[np.ndarray, np.ndarray]:
    cv = np.asarray(net.cell_vertices)
    order = np.argsort(cv, kind="stable")
    cells = np.asarray(net.cell_of_entry)[order]
    off = np.searchsorted(cv[order], np.arange(net.n_vertices + 1))
    return cells, off


def delta_cvt(net: Any, *, used: Any = None, centroids: Any = None, area: Any = None) -> DeltaCVT:
    """Per-cell and mean deviation of a network from the Voronoi diagram of its centroids.

    Parameters
    ----------
    net : cvtinfer.geometry.network.Network
    used : (C,) array_like of bool, optional
        Cells with trustworthy geometry (complete, simple, non-zero area); default: every cell
        that is not flagged ``border``. Only used cells are generators of the Voronoi diagram's
        eligible part: a cell is eligible when it and all its network neighbours are used.
    centroids, area : ndarray, optional
        Precomputed ``net.cell_centroid()`` / ``net.cell_area()``.

    Returns
    -------
    DeltaCVT

    Raises
    ------
    InputError
        No eligible cell, or the centroids cannot be triangulated.

    Notes
    -----
    The convention for swapped junctions and four-fold vertices is in the module docstring
    and, with a worked example, in ``docs/observables.md``. Generators are the centroids of all
    cells with finite centroids (border cells included: they are the neighbours of eligible
    cells), so an eligible cell's Voronoi region is the one its surroundings give it.
    """
    C = net.n_cells
    centroids = np.asarray(net.cell_centroid() if centroids is None else centroids)
    area = np.asarray(net.cell_area() if area is None else area)
    used = ~np.asarray(net.border) if used is None else np.asarray(used, dtype=bool)
    site_ok = np.all(np.isfinite(centroids), axis=1) & (area > 0)
    ec = np.asarray(net.edge_cells)
    inner = ec[ec[:, 1] >= 0]
    nb_src = np.concatenate([inner[:, 0], inner[:, 1]])  # cell pairs sharing an edge, both ways
    nb_dst = np.concatenate([inner[:, 1], inner[:, 0]])

    def with_neighbour(flag):  # cells with at least one neighbour where flag is set
        out = np.zeros(C, bool)
        out[nb_src[flag[nb_dst]]] = True
        return out

    eligible = used & ~with_neighbour(~used) & site_ok
    # a cell with an edge facing nothing has an unbounded Voronoi region
    eligible[ec[ec[:, 1] < 0, 0]] = False
    if not eligible.any():
        raise InputError(
            f"no cell is eligible for Δ_CVT ({C} cells, {int(used.sum())} used): it needs a complete cell "
            "whose neighbours are all complete (not border, simple, non-zero area)"
        )
    sites = np.flatnonzero(site_ok)
    cell_site = np.full(C, -1)
    cell_site[sites] = np.arange(sites.size)
    vor = voronoi_of_centroids(centroids[sites], box=net.box, what=f"Δ_CVT of {C} cells")
    # cells whose centroid Qhull dropped (duplicates) have no region: neither they nor their neighbours count
    lost = np.zeros(C, bool)
    lost[sites[vor.missing | vor.unbounded]] = True
    eligible &= ~lost & ~with_neighbour(lost)
    if not eligible.any():
        raise InputError(
            f"no cell is eligible for Δ_CVT: {int(lost.sum())} cell(s) have no bounded Voronoi region "
            "(coincident centroids, or on the hull of the centroids)"
        )

    box = None if net.box is None else np.asarray(net.box)
    verts = np.asarray(net.vertices, dtype=np.float64)
    if box is not None:
        verts = np.mod(verts, box)

    def slot_shift(points_at, cells):  # image of each cell's centroid nearest to points_at
        if box is None:
            return np.zeros(cells.shape + (2,), np.int64)
        return np.round((points_at[:, None, :] - vor.points[cell_site[cells]]) / box).astype(np.int64)

    nvc = np.asarray(net.vertex_n_cells)
    vc_cells, vc_off = _vertex_cells(net)
    cv = np.asarray(net.cell_vertices)
    coe = np.asarray(net.cell_of_entry)
    entries = np.flatnonzero(eligible[coe] & (nvc[cv] >= 3))
    e_vert = cv[entries]
    e_cell = coe[entries]
    disp = np.full(entries.size, np.nan)
    rule = np.zeros(entries.size, np.int8)  # 1 matched, 2 swapped, 3 fallback

    # --- three-fold vertices: one lookup each (also those of the neighbours of eligible cells, so
    # that both ends of a swapped edge are known)
    jmask = np.zeros(net.n_vertices, bool)
    jmask[cv[(eligible | with_neighbour(eligible))[coe]]] = True
    three = np.flatnonzero(jmask & (nvc == 3))
    vdisp = np.full(net.n_vertices, np.nan)
    vmatched = np.zeros(net.n_vertices, bool)
    if three.size:
        cells3 = vc_cells[vc_off[three][:, None] + np.arange(3)]
        ok3 = np.all(cell_site[cells3] >= 0, axis=1)
        t = np.full(three.size, -1)
        t[ok3] = vor.find_triangles(cell_site[cells3[ok3]], slot_shift(verts[three[ok3]], cells3[ok3]))
        hit = t >= 0
        d = vor.minimum_image(verts[three[hit]] - vor.circumcentres[t[hit]])
        vdisp[three[hit]] = np.hypot(d[:, 0], d[:, 1])
        vmatched[three[hit]] = True
        # --- swapped edges: both ends three-fold and unmatched
        unm = np.zeros(net.n_vertices, bool)
        unm[three[~hit]] = True
        ev, ec = np.asarray(net.edge_vertices), np.asarray(net.edge_cells)
        sw = unm[ev[:, 0]] & unm[ev[:, 1]] & (ec[:, 1] >= 0) & (ec[:, 0] != ec[:, 1])
        if sw.any():
            vi, vj = ev[sw, 0], ev[sw, 1]
            a, b = ec[sw, 0], ec[sw, 1]
            ci = vc_cells[vc_off[vi][:, None] + np.arange(3)]
            cj = vc_cells[vc_off[vj][:, None] + np.arange(3)]
            c = ci.sum(axis=1) - a - b
            dd = cj.sum(axis=1) - a - b
            good = (
                np.any(ci == c[:, None], axis=1)
                & np.any(cj == dd[:, None], axis=1)
                & (c != dd)
                & np.all(cell_site[ci] >= 0, axis=1)
                & np.all(cell_site[cj] >= 0, axis=1)
            )
            vi, vj, a, b, c, dd = vi[good], vj[good], a[good], b[good], c[good], dd[good]
            if vi.size:
                mid = verts[vi] + 0.5 * vor.minimum_image(verts[vj] - verts[vi])
                acd = np.stack([a, c, dd], axis=1)
                bcd = np.stack([b, c, dd], axis=1)
                t1 = vor.find_triangles(cell_site[acd], slot_shift(mid, acd))
                t2 = vor.find_triangles(cell_site[bcd], slot_shift(mid, bcd))
                res = (t1 >= 0) & (t2 >= 0)
                c1 = vor.circumcentres[t1[res]]
                vmid = c1 + 0.5 * vor.minimum_image(vor.circumcentres[t2[res]] - c1)
                dsw = vor.minimum_image(mid[res] - vmid)
                dsw = np.hypot(dsw[:, 0], dsw[:, 1])
                ends = np.concatenate([vi[res], vj[res]])
                ssum = np.bincount(ends, weights=np.concatenate([dsw, dsw]), minlength=net.n_vertices)
                scnt = np.bincount(ends, minlength=net.n_vertices)
                got = scnt > 0
                vdisp[got] = ssum[got] / scnt[got]
        in3 = nvc[e_vert] == 3
        have = in3 & np.isfinite(vdisp[e_vert])
        disp[have] = vdisp[e_vert[have]]
        rule[have] = np.where(vmatched[e_vert[have]], 1, 2)

    # --- four-fold and higher: per entry, the triangles t with a ∈ t ⊂ S
    four = np.flatnonzero(nvc[e_vert] == 4)
    if four.size:
        v, a = e_vert[four], e_cell[four]
        S = vc_cells[vc_off[v][:, None] + np.arange(4)]
        other = S != a[:, None]
        simple4 = (other.sum(axis=1) == 3) & np.all(cell_site[S] >= 0, axis=1)
        v, a, S, other, idx4 = v[simple4], a[simple4], S[simple4], other[simple4], four[simple4]
        if idx4.size:
            o = S[other].reshape(-1, 3)
            combos = np.stack(
                [np.stack([a, o[:, i], o[:, j]], axis=1) for i, j in ((0, 1), (0, 2), (1, 2))], axis=1
            )  # (n, 3 triangles, 3 cells)
            flat = combos.reshape(-1, 3)
            at = np.repeat(verts[v], 3, axis=0)
            tt = vor.find_triangles(cell_site[flat], slot_shift(at, flat)).reshape(-1, 3)
            found = tt >= 0
            rel = np.zeros(tt.shape + (2,))
            rel[found] = vor.minimum_image(vor.circumcentres[tt[found]] - np.repeat(verts[v], 3, axis=0)[found.ravel()])
            nf = found.sum(axis=1)
            got = nf > 0
            mean = rel.sum(axis=1)[got] / nf[got, None]
            disp[idx4[got]] = np.hypot(mean[:, 0], mean[:, 1])
            rule[idx4[got]] = 1
    for k in np.flatnonzero((nvc[e_vert] >= 5) & (rule == 0)):  # rare: a Python loop
        v, a = e_vert[k], e_cell[k]
        S = vc_cells[vc_off[v] : vc_off[v + 1]]
        if np.any(cell_site[S] < 0):
            continue
        others = [x for x in S if x != a]
        combos = np.array([[a, x, y] for x, y in combinations(others, 2)], dtype=np.int64)
        if combos.size == 0:
            continue
        tt = vor.find_triangles(cell_site[combos], slot_shift(np.repeat(verts[v][None], len(combos), 0), combos))
        tt = np.unique(tt[tt >= 0])
        if tt.size:
            rel = vor.minimum_image(vor.circumcentres[tt] - verts[v])
            disp[k] = np.hypot(*rel.mean(axis=0))
            rule[k] = 1

    # --- fallback: nearest vertex of the cell's own Voronoi region
    fb = np.flatnonzero(rule == 0)
    if fb.size:
        tri, off = vor.incident()
        s = cell_site[e_cell[fb]]
        cnt = off[s + 1] - off[s]
        idx = np.repeat(off[s], cnt) + (np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt))
        dv = vor.minimum_image(np.repeat(verts[e_vert[fb]], cnt, axis=0) - vor.circumcentres[tri[idx]])
        dist = np.hypot(dv[:, 0], dv[:, 1])
        disp[fb] = np.fmin.reduceat(dist, np.concatenate([[0], np.cumsum(cnt)[:-1]]))
        rule[fb] = 3

    total = np.bincount(e_cell, weights=disp, minlength=C)
    count = np.bincount(e_cell, minlength=C)
    per_cell = np.full(C, np.nan)
    ok = eligible & (count > 0) & np.isfinite(total)
    per_cell[ok] = total[ok] / (count[ok] * np.sqrt(area[ok]))
    if not ok.any():
        raise InputError(f"Δ_CVT of {C} cells: no eligible cell has a finite displacement (degenerate centroids)")
    eligible = ok
    return DeltaCVT(
        float(per_cell[eligible].mean()),
        per_cell,
        eligible,
        int(np.sum(rule[eligible[e_cell]] == 1)),
        int(np.sum(rule[eligible[e_cell]] == 2)),
        int(np.sum(rule[eligible[e_cell]] == 3)),
        vor,
        sites,
    )


# ---------------------------------------------------------------------------- quantizer energy


def cell_polar_moment(net: Any) -> np.ndarray:
    """``J_i = ∫_{cell i} |x − x_i|² dx`` about each cell's own centroid (exact, unwrapped).

    Parameters
    ----------
    net : cvtinfer.geometry.network.Network

    Returns
    -------
    (C,) ndarray
        NaN for zero-area cells; meaningless for self-intersecting cells (flag those first
        with :func:`cvtinfer.geometry.polygon.polygon_is_simple`).
    """
    from cvtinfer.geometry.polygon import polygon_moments, ring_coordinates

    return polygon_moments(ring_coordinates(net), np.asarray(net.cell_offsets))[2]


def quantizer_energy(net: Any, *, cells: Any = None, normalize: bool = True, polar: Any = None) -> float:
    """Quantizer energy of the network's own cells about their centroids.

    Parameters
    ----------
    net : cvtinfer.geometry.network.Network
    cells : (C,) array_like of bool, optional
        Cells to sum over (default all).
    normalize : bool, default True
        Divide by ``N·Ā²`` (N cells summed, Ā their mean area), which makes it dimensionless:
        a honeycomb gives ``5 / (18√3) = 0.16038``, a square lattice ``1/6``.
    polar : (C,) ndarray, optional
        Precomputed :func:`cell_polar_moment`.

    Returns
    -------
    float
        ``E_q = Σ_i ∫_{cell i} |x − x_i|² dx`` (or ``E_q / (N Ā²)``).
    """
    j = cell_polar_moment(net) if polar is None else np.asarray(polar)
    sel = np.ones(net.n_cells, bool) if cells is None else np.asarray(cells, bool)
    e = float(j[sel].sum())
    if not normalize:
        return e
    a = np.asarray(net.cell_area())[sel]
    return e / (a.size * a.mean() ** 2)


def voronoi_quantizer_energy(points: Any, *, box: Any = None, normalize: bool = True, which: Any = None) -> float:
    """Quantizer energy of the Voronoi regions of generators, about the generators.

    ``E^V(X) = Σ_i ∫_{V_i(X)} |x − x_i|² dx``: the CVT energy, whose local minima are the
    centroidal Voronoi tessellations.

    Parameters
    ----------
    points : (n, 2) array_like
    box : (2,) array_like, optional
        Periodic box; open diagrams sum only bounded regions.
    normalize : bool, default True
        Divide by ``N·Ā²`` over the regions summed.
    which : (n,) array_like of bool, optional
        Regions to sum (default: all bounded ones).

    Returns
    -------
    float
    """
    vor = voronoi_of_centroids(points, box=box)
    area, _, polar = vor.region_moments()
    sel = np.isfinite(polar) if which is None else np.asarray(which, bool) & np.isfinite(polar)
    e = float(polar[sel].sum())
    return e / (sel.sum() * area[sel].mean() ** 2) if normalize else e


def _perturbed_polar(vor: CentroidVoronoi, delta: np.ndarray) -> np.ndarray:
    """Polar moments of the Voronoi regions of ``vor.points + delta`` (NaN where unbounded).

    Periodic: the same tiling is moved with its generators and re-certified, which saves
    re-tiling; if the certificate fails the diagram is rebuilt from scratch.
    """
    n = vor.n_points
    if vor.box is None:
        return voronoi_of_centroids(vor.points + delta).region_moments()[2]
    tiled = vor.tiled + delta[vor.tiled_id]
    tri = _qhull(tiled, "eq_steepness")
    simp = np.ascontiguousarray(tri.simplices, dtype=np.int64)
    simp = _ccw(tiled, simp[(simp < n).any(axis=1)])
    cc = _circumcentres(tiled[simp])
    rad = np.hypot(*(cc - tiled[simp[:, 0]]).T)
    m = vor._margin - np.abs(delta).max()  # images of points moved by delta are all present within m
    if not (np.all(np.isfinite(cc)) and np.all(cc - rad[:, None] >= -m) and np.all(cc + rad[:, None] <= vor.box + m)):
        return voronoi_of_centroids(vor.points + delta, box=vor.box).region_moments()[2]
    missing = np.ones(n, bool)
    missing[simp[simp < n]] = False
    return _region_moments(tiled, simp, cc, n, missing)[2]


def eq_steepness(
    points: Any,
    *,
    box: Any = None,
    which: Any = None,
    sigma: float = EQ_SIGMA,
    pairs: int | None = None,
    seed: int = 0,
    vor: CentroidVoronoi | None = None,
) -> tuple[float, float, float]:
    """Steepness of the Voronoi quantizer-energy landscape at the centroids (the supplement's Fig. S2).

    Every generator is displaced by Gaussian noise of standard deviation ``s = sigma·√Ā`` per
    coordinate, the Voronoi energy ``E^V`` is recomputed, and the result is the mean of
    ``ΔE / E_0`` over ``pairs`` antithetic pairs (the same displacement with both signs; that
    cancels the first-order term, pure noise when the generators are not exactly a CVT).

    Parameters
    ----------
    points : (n, 2) array_like
        Generators (cell centroids).
    box : (2,) array_like, optional
        Periodic box.
    which : (n,) array_like of bool, optional
        Regions whose energy is summed (e.g. the interior cells of an open network); every
        generator is displaced. A region unbounded in a sample is left out of that sample.
    sigma : float, default :data:`EQ_SIGMA`
        Noise in units of √Ā (Ā the mean Voronoi-region area over ``which``).
    pairs : int, optional
        Antithetic pairs (2·pairs Voronoi diagrams); 0 skips the Monte-Carlo estimate. By
        default :func:`auto_pairs` of the number of regions summed: enough for about
        ``2·EQ_PAIRS·256`` region samples, so a 256-cell tissue gets 4 pairs, a 10 000-cell
        image 1 (its relative sampling error is ≈ 1/√(2·pairs·N) either way).
    seed : int, default 0
        Seed of the ``numpy.random.Generator``: the same input gives the same value.
    vor : CentroidVoronoi, optional
        The diagram of ``points`` if already computed.

    Returns
    -------
    steepness : float
        ``mean(ΔE / E_0)`` (NaN when ``pairs`` is 0).
    curvature : float
        Its exact small-σ limit divided by σ²: ``Ā Σ_i tr H_ii / (2 E_0)``
        (:meth:`CentroidVoronoi.hessian_trace`), so ``steepness ≈ σ² · curvature``.
        Deterministic, and 2 for generators whose regions do not change with them.
    eq0 : float
        ``E_0 / (N·Ā²)``, the dimensionless Voronoi quantizer energy of the generators.
    """
    pts = np.asarray(points, dtype=np.float64)
    n = len(pts)
    vor = voronoi_of_centroids(pts, box=box) if vor is None else vor
    area0, _, polar0, bnd0 = _region_moments(
        vor.tiled, vor.simplices, vor.circumcentres, n, vor.missing | vor.unbounded, edges=True
    )
    sel = np.isfinite(polar0) if which is None else np.asarray(which, bool) & np.isfinite(polar0)
    if not sel.any():
        raise InputError("eq_steepness: no bounded Voronoi region to sum")
    abar = area0[sel].mean()
    e0 = polar0[sel].sum()
    curvature = float(abar * (4.0 * area0[sel] - 2.0 * bnd0[sel]).sum() / (2.0 * e0))
    s = sigma * np.sqrt(abar)
    rng = np.random.default_rng(seed)
    fr = []
    if pairs is None:
        pairs = auto_pairs(int(sel.sum()))
    for _ in range(int(pairs)):
        xi = rng.standard_normal((n, 2)) * s
        for sign in (1.0, -1.0):
            pol = _perturbed_polar(vor, sign * xi)
            ok = sel & np.isfinite(pol)
            fr.append(pol[ok].sum() / polar0[ok].sum() - 1.0)
    steep = float(np.mean(fr)) if fr else float("nan")
    return steep, curvature, float(e0 / (sel.sum() * abar**2))


# ---------------------------------------------------------------------------- builders


def voronoi_network(points: Any, *, box: Any = None) -> Any:
    """The Voronoi tessellation of generators as a :class:`~cvtinfer.geometry.network.Network`.

    Parameters
    ----------
    points : (n, 2) array_like
    box : (2,) array_like, optional
        Periodic box: one cell per generator, a periodic network.
        Open: one cell per bounded region, in the order of the generators kept; cells next to
        an unbounded region end up with free edges (border cells for the observables).

    Returns
    -------
    Network
        ``meta["generator"]`` lists, per cell, the index of its generator.
    """
    from cvtinfer.geometry.network import Network

    vor = voronoi_of_centroids(points, box=box)
    polys = vor.region_polygons()
    keep = [i for i, p in enumerate(polys) if p is not None and len(p) >= 3]
    tol = 1e-9 * np.sqrt(np.ptp(vor.points, axis=0).prod() / max(len(keep), 1))
    return Network.from_polygons([polys[i] for i in keep], box=box, meta={"generator": keep}, tol=tol)
