"""The Voronoi diagram of generators (cell centroids), periodic or open: one builder for the package.

:func:`voronoi_of_centroids` triangulates the generators (Qhull's Delaunay) and keeps the dual
Voronoi diagram as a :class:`CentroidVoronoi`: its triangles, circumcentres (Voronoi vertices),
exact region moments, and a lookup of triangles by their generators and relative images. In a
periodic box (:class:`sim.box.Box`, rectangular or tilted) the generators are tiled with their
lattice images until every triangle around an original generator is certified.
:func:`voronoi_tessellation` turns the diagram into a :class:`~cvtinfer.geometry.network.Network`.
Δ_CVT (:mod:`cvtinfer.observables.cvt`), the quantizer energies
(:mod:`cvtinfer.observables.quantizer`) and the overlay all build on it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from cvtinfer.errors import InputError
from sim.box import FREE, as_space

__all__ = ["CentroidVoronoi", "voronoi_of_centroids", "voronoi_tessellation", "region_moments", "perturbed_polar",
           "triangulate"]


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


def _tile(points: np.ndarray, space, margin: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Points plus their periodic images within ``margin`` of the primary cell ``[0, Lx) x [0, Ly)``;
    originals first. Images are ``points + i a + j b`` for the box's lattice vectors ``a``, ``b``."""
    lx, ly, xy = space.lx, space.ly, space.xy
    h = int(np.ceil(margin / min(lx, ly)))
    hi = h + int(np.ceil(h * abs(xy) / lx))  # a tilted lattice needs more images along x
    sx, sy = np.meshgrid(np.arange(-hi, hi + 1), np.arange(-h, h + 1), indexing="ij")
    shifts = np.stack([sx.ravel(), sy.ravel()], axis=1)
    shifts = shifts[np.argsort((shifts != 0).any(axis=1), kind="stable")]  # (0, 0) first
    lattice = space.lattice
    upper = np.array([lx, ly]) + margin
    n = len(points)
    out_p, out_id, out_s = [points], [np.arange(n)], [np.zeros((n, 2), np.int64)]
    for s in shifts[1:]:
        q = points + s @ lattice
        keep = np.all((q >= -margin) & (q <= upper), axis=1)
        idx = np.flatnonzero(keep)
        out_p.append(q[idx])
        out_id.append(idx)
        out_s.append(np.broadcast_to(s, (idx.size, 2)))
    return np.concatenate(out_p), np.concatenate(out_id), np.concatenate(out_s).astype(np.int64), max(h, hi)


def triangulate(points: np.ndarray, what: str):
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
    space : sim.box.Box or sim.box.FreeSpace
        The periodic box, or the open plane.
    tiled : (P, 2) ndarray
        Generators and the periodic images used; rows ``0..n-1`` are ``points``.
    tiled_id : (P,) ndarray of int
        Generator each tiled point is an image of.
    tiled_shift : (P, 2) ndarray of int
        Lattice shift of each tiled point (``tiled = points[tiled_id] + tiled_shift @ space.lattice``).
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
    space: Any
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

    @property
    def box(self) -> np.ndarray | None:
        """The box as ``(Lx, Ly)`` or ``(Lx, Ly, xy)`` (None when open)."""
        return self.space.to_array()

    def minimum_image(self, d: np.ndarray) -> np.ndarray:
        """Minimum-image displacement (identity when open)."""
        return self.space.minimum_image(d)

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
        return region_moments(self.tiled, self.simplices, self.circumcentres, self.n_points, self.missing | self.unbounded)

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
        area, _, _, bnd = region_moments(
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


def region_moments(tiled, simplices, cc, n, bad, edges: bool = False):
    """Area, centroid, polar moment (and, with ``edges``, Σ_j ∫_{e_ij} |x − x_i|² / d_ij ds) per region.

    Regions in ``bad`` (missing or unbounded) come out NaN, and so do the regions of a flat
    triangle's corners: collinear generators on the hull of an open diagram (a lattice) give a
    triangle with an infinite circumcentre, whose regions have no finite moments.
    """
    with np.errstate(invalid="ignore", over="ignore"):
        return _region_moments(tiled, simplices, cc, n, bad, edges)


def _region_moments(tiled, simplices, cc, n, bad, edges):
    flat = ~np.isfinite(cc).all(axis=1)
    if flat.any():
        corners = simplices[flat]
        bad = np.asarray(bad, bool).copy()
        bad[corners[corners < n]] = True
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
    box : (2,) or (3,) array_like, or sim.box.Box, optional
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
    >>> from cvtinfer.geometry.voronoi import voronoi_of_centroids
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
    space = as_space(box)
    if not space.periodic:
        tri = triangulate(pts, what)
        simp = np.ascontiguousarray(tri.simplices, dtype=np.int64)
        simp = _ccw(pts, simp)
        cc = _circumcentres(pts[simp])
        missing = np.ones(n, bool)
        missing[simp.ravel()] = False
        unbounded = np.zeros(n, bool)
        unbounded[tri.convex_hull.ravel()] = True
        return CentroidVoronoi(pts, FREE, pts, np.arange(n), np.zeros((n, 2), np.int64), simp, cc, missing, unbounded, 0)
    pts = space.wrap(pts)
    upper = np.array([space.lx, space.ly])
    pts[pts >= upper] = 0.0  # a rounding at the upper edge
    margin = 2.0 * np.sqrt(space.area / max(n, 1))
    for _ in range(8):
        tiled, tid, tsh, h = _tile(pts, space, margin)
        tri = triangulate(tiled, what)
        simp = np.ascontiguousarray(tri.simplices, dtype=np.int64)
        simp = simp[(simp < n).any(axis=1)]
        simp = _ccw(tiled, simp)
        cc = _circumcentres(tiled[simp])
        rad = np.hypot(*(cc - tiled[simp[:, 0]]).T)
        ok = np.all(np.isfinite(cc)) and np.all(cc - rad[:, None] >= -margin) and np.all(cc + rad[:, None] <= upper + margin)
        if ok:
            break
        margin *= 2.0
    else:  # pragma: no cover - only for pathological inputs
        raise InputError(f"{what}: could not certify the periodic Delaunay triangulation of the centroids")
    missing = np.ones(n, bool)
    missing[simp[simp < n]] = False
    return CentroidVoronoi(pts, space, tiled, tid, tsh, simp, cc, missing, np.zeros(n, bool), h, margin)


def _ccw(p: np.ndarray, simp: np.ndarray) -> np.ndarray:
    a, b, c = p[simp[:, 0]], p[simp[:, 1]], p[simp[:, 2]]
    cw = ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])) < 0
    simp = simp.copy()
    simp[cw, 1], simp[cw, 2] = simp[cw, 2], simp[cw, 1].copy()
    return simp


def _ghost_ring(points: np.ndarray) -> np.ndarray:
    """Fixed points about two spacings around ``points``, strictly convex (a bulged rectangle).

    With them as the triangulated domain's boundary, the generators' Delaunay triangles near
    the hull stay well shaped (an empty circumcircle cannot reach past the ring), so a small
    move does not turn a sliver over.
    """
    lo, hi = points.min(axis=0), points.max(axis=0)
    span = np.maximum(hi - lo, 1e-300)
    s = max(float(np.sqrt(span.prod() / len(points))), float(span.max()) / len(points))
    lo, hi = lo - 2.0 * s, hi + 2.0 * s
    ring = []
    for axis in (0, 1):
        m = max(int(np.ceil((hi[axis] - lo[axis]) / s)), 2)
        u = np.linspace(-1.0, 1.0, m + 1)[:-1]  # each side without its last corner
        for side in (0, 1):
            w = u if side != axis else -u  # counter-clockwise: each corner once
            along = 0.5 * (lo[axis] + hi[axis]) + 0.5 * (hi[axis] - lo[axis]) * w
            across = (lo if side == 0 else hi)[1 - axis] + (-1.0 if side == 0 else 1.0) * 0.5 * s * (1.0 - w**2)
            ring.append(np.stack([along, across], 1) if axis == 0 else np.stack([across, along], 1))
    return np.concatenate(ring)


def _flip_base(vor: CentroidVoronoi) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The Delaunay triangulation of the diagram's points inside a ring of ghosts, to move by flips.

    Returns ``(points with the ghosts last, ccw triangles, neighbours)``, cached on ``vor``; None
    where Qhull left a point out (exact duplicates), which :func:`perturbed_polar` then rebuilds.
    The ghosts (:func:`_ghost_ring`) do not move, so every generator is interior to a fixed
    domain and a small move of the generators changes the triangulation by edge flips alone.
    """
    if "_flips" in vor.__dict__:
        return vor.__dict__["_flips"]
    ext = np.ascontiguousarray(np.concatenate([vor.tiled, _ghost_ring(vor.tiled)]))
    tri = triangulate(ext, "eq_steepness")
    simp = np.ascontiguousarray(tri.simplices, dtype=np.int64)
    nbr = np.ascontiguousarray(tri.neighbors, dtype=np.int64)
    base = None
    if np.unique(simp).size == len(ext):
        ccw = _ccw(ext, simp)
        cw = ccw[:, 1] != simp[:, 1]  # swapped corners 1 and 2: swap the triangles opposite them too
        nbr[cw, 1], nbr[cw, 2] = nbr[cw, 2], nbr[cw, 1].copy()
        base = (ext, ccw, nbr)
    object.__setattr__(vor, "_flips", base)
    return base


def _near_and_unsure(pts: np.ndarray, simp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Generators ``pts`` of an open diagram that touch a ghost (index >= n) in ``simp``, and those
    of them that are not strict hull vertices (their regions are not certified)."""
    from cvtinfer.geometry import _voronoi_kernels as K

    n = len(pts)
    corners = simp[(simp >= n).any(axis=1)]
    near = np.zeros(n, bool)
    near[corners[corners < n]] = True
    # every strict hull vertex touches a ghost, so the hull of those generators is the hull of all
    idx = np.flatnonzero(near)
    sub = pts[idx]
    unsure = near.copy()
    unsure[idx[K.strict_hull(sub, np.lexsort((sub[:, 1], sub[:, 0])))]] = False
    return near, unsure


def _unsure_at_rest(vor: CentroidVoronoi) -> np.ndarray | None:
    """The unsure generators of the unmoved open diagram (cached): regions flips will almost
    never certify."""
    if "_unsure0" not in vor.__dict__:
        base = _flip_base(vor)
        object.__setattr__(vor, "_unsure0", None if base is None else _near_and_unsure(vor.points, base[1])[1])
    return vor.__dict__["_unsure0"]


def _flipped(vor: CentroidVoronoi, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """Moved points (ghosts last) and their Delaunay triangles by Lawson flips, or None to rebuild.

    A move that turns a triangle over is retried in 2, then 4 steps, flipping after each: a
    triangle can only turn over after it has gone flat, and a flat triangle is no longer Delaunay.
    """
    from cvtinfer.geometry import _voronoi_kernels as K

    base = _flip_base(vor)
    if base is None:
        return None
    ext, simp0, nbr0 = base
    p = len(vor.tiled)
    step = delta[vor.tiled_id]
    for parts in (1, 2, 4):
        simp, nbr = simp0, nbr0
        moved = ext.copy()
        for k in range(1, parts + 1):
            moved[:p] = ext[:p] + step * (k / parts)
            status, simp, nbr = K.lawson_flips(moved, simp, nbr, 4 * len(simp))
            if status:
                break
        if status == 0:
            return moved, simp
    return None


def perturbed_polar(vor: CentroidVoronoi, delta: np.ndarray, need: np.ndarray | None = None) -> np.ndarray:
    """Polar moments of the Voronoi regions of ``vor.points + delta`` (NaN where unbounded).

    ``need`` (n,) bool marks the regions the caller uses (default all); of an open diagram, a
    region outside it may come out NaN where its flipped star cannot be certified (a generator
    just inside the hull next to a ghost), instead of rebuilding the diagram for it.

    The diagram's triangulation (inside a fixed ring of ghost points, see :func:`_flip_base`)
    is moved with its generators and made Delaunay again by edge flips, which costs a few
    percent of a new Qhull triangulation. The result is certified and the diagram rebuilt from
    scratch where it is not: periodic, every triangle around an original generator must have
    its circumcircle inside the tiled margin; open, every generator next to a ghost must be a
    strict convex-hull vertex (the hull's regions are the unbounded ones). The circumcentres and
    moments run in compiled kernels (:mod:`cvtinfer.geometry._voronoi_kernels`).
    """
    from cvtinfer.geometry import _voronoi_kernels as K

    n = vor.n_points
    if need is not None:
        need = np.asarray(need, dtype=bool)
        if need.shape != (n,):
            raise InputError(f"perturbed_polar: need must be a ({n},) mask, got shape {need.shape}")
    flipped = None
    if np.all(np.isfinite(delta)):
        rest = None if vor.space.periodic else _unsure_at_rest(vor)
        # open, with every region needed: generators just inside the hull touch the ring in almost
        # every sample, so the flips would only be thrown away
        if rest is None or not (rest if need is None else rest & need).any():
            flipped = _flipped(vor, np.asarray(delta, dtype=np.float64))
    if not vor.space.periodic:
        if flipped is not None:
            moved, simp = flipped
            # near: the hull's (unbounded) regions and the unsure ones, which may reach past the ring
            near, unsure = _near_and_unsure(moved[:n], simp)
            if not (unsure if need is None else unsure & need).any():
                simp, cc = K.ccw_circumcentres(moved, np.ascontiguousarray(simp[~(simp >= n).any(axis=1)]))
                return K.region_polar(moved, simp, cc, n, near)
        pts = np.ascontiguousarray(vor.points + delta, dtype=np.float64)
        if not np.all(np.isfinite(pts)):
            raise InputError("network: generators must be finite")
        tri = triangulate(pts, "network")
        simp, cc = K.ccw_circumcentres(pts, np.ascontiguousarray(tri.simplices, dtype=np.int64))
        bad = np.ones(n, bool)
        bad[simp.ravel()] = False
        bad[tri.convex_hull.ravel()] = True
        return K.region_polar(pts, simp, cc, n, bad)
    simp = None
    if flipped is not None:
        tiled, simp = flipped
        simp = simp[(simp < n).any(axis=1)]
        if (simp >= len(vor.tiled)).any():  # a ghost next to a generator: rebuild
            simp = None
    if simp is None:
        tiled = np.ascontiguousarray(vor.tiled + delta[vor.tiled_id])
        tri = triangulate(tiled, "eq_steepness")
        simp = np.ascontiguousarray(tri.simplices, dtype=np.int64)
        simp = simp[(simp < n).any(axis=1)]
    simp, cc = K.ccw_circumcentres(tiled, np.ascontiguousarray(simp))
    rad = np.hypot(*(cc - tiled[simp[:, 0]]).T)
    m = vor._margin - np.abs(delta).max()  # images of points moved by delta are all present within m
    if not (np.all(np.isfinite(cc)) and np.all(cc - rad[:, None] >= -m) and np.all(cc + rad[:, None] <= np.array([vor.space.lx, vor.space.ly]) + m)):
        return voronoi_of_centroids(vor.points + delta, box=vor.space).region_moments()[2]
    missing = np.ones(n, bool)
    missing[simp[simp < n]] = False
    return K.region_polar(tiled, simp, cc, n, missing)


def voronoi_tessellation(points: Any, *, box: Any = None) -> Any:
    """The Voronoi tessellation of generators as a :class:`~cvtinfer.geometry.network.Network`.

    Parameters
    ----------
    points : (n, 2) array_like
    box : (2,) or (3,) array_like, optional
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
    return Network.from_polygons([polys[i] for i in keep], box=vor.box, meta={"generator": keep}, tol=tol)
