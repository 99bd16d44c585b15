"""Δ_CVT: how far a polygon network is from the Voronoi diagram of its own centroids.

:func:`delta_cvt` — per cell ``Δ_a = (1 / (N_a √A_a)) Σ_i |r_i − r_i^v|``, network vertex ``r_i``
against the Voronoi vertex ``r_i^v`` of the same cells (the diagram is
:func:`cvtinfer.geometry.voronoi.voronoi_of_centroids`), with the swapped-junction convention
written out in ``docs/observables.md`` (and below).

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
from cvtinfer.geometry.voronoi import CentroidVoronoi, voronoi_of_centroids

__all__ = ["DeltaCVT", "delta_cvt"]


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
    ctx = _Entries.build(net, used, centroids, area)
    _three_fold(ctx)
    _four_fold(ctx)
    _higher_fold(ctx)
    _fallback(ctx)
    return ctx.result()


@dataclass
class _Entries:
    """What the rules of the convention share: the cells, their Voronoi diagram and the
    (cell, vertex) entries to resolve, with a displacement and a rule (1 matched, 2 swapped,
    3 fallback; 0 not yet) each."""

    net: Any
    area: np.ndarray
    eligible: np.ndarray
    with_neighbour: Any
    sites: np.ndarray
    cell_site: np.ndarray
    vor: CentroidVoronoi
    verts: np.ndarray
    nvc: np.ndarray
    vc_cells: np.ndarray
    vc_off: np.ndarray
    e_vert: np.ndarray
    e_cell: np.ndarray
    disp: np.ndarray
    rule: np.ndarray

    @classmethod
    def build(cls, net, used, centroids, area) -> "_Entries":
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
        eligible[ec[ec[:, 1] < 0, 0]] = False  # an edge facing nothing: an unbounded Voronoi region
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
        nvc = np.asarray(net.vertex_n_cells)
        vc_cells, vc_off = _vertex_cells(net)
        cv = np.asarray(net.cell_vertices)
        coe = np.asarray(net.cell_of_entry)
        entries = np.flatnonzero(eligible[coe] & (nvc[cv] >= 3))
        return cls(net=net, area=area, eligible=eligible, with_neighbour=with_neighbour, sites=sites,
                   cell_site=cell_site, vor=vor, verts=vor.space.wrap(np.asarray(net.vertices, dtype=np.float64)),
                   nvc=nvc, vc_cells=vc_cells, vc_off=vc_off, e_vert=cv[entries], e_cell=coe[entries],
                   disp=np.full(entries.size, np.nan), rule=np.zeros(entries.size, np.int8))

    def slot_shift(self, points_at: np.ndarray, cells: np.ndarray) -> np.ndarray:
        """Lattice image of each cell's centroid nearest to ``points_at`` (zeros when open)."""
        rel = points_at[:, None, :] - self.vor.points[self.cell_site[cells]]
        return np.round(self.vor.space.fractional(rel)).astype(np.int64)

    def distance(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        d = self.vor.minimum_image(a - b)
        return np.hypot(d[:, 0], d[:, 1])

    def result(self) -> "DeltaCVT":
        C = self.net.n_cells
        total = np.bincount(self.e_cell, weights=self.disp, minlength=C)
        count = np.bincount(self.e_cell, minlength=C)
        per_cell = np.full(C, np.nan)
        ok = self.eligible & (count > 0) & np.isfinite(total)
        per_cell[ok] = total[ok] / (count[ok] * np.sqrt(self.area[ok]))
        if not ok.any():
            raise InputError(f"Δ_CVT of {C} cells: no eligible cell has a finite displacement (degenerate centroids)")
        rules = self.rule[ok[self.e_cell]]
        return DeltaCVT(float(per_cell[ok].mean()), per_cell, ok, int(np.sum(rules == 1)), int(np.sum(rules == 2)),
                        int(np.sum(rules == 3)), self.vor, self.sites)


def _three_fold(ctx: _Entries) -> None:
    """Rules 1 and 2 at three-fold vertices: the Voronoi vertex of the same three cells, else the
    midpoint of a swapped edge. Also looked up for the neighbours of eligible cells, so that both
    ends of a swapped edge are known."""
    net, vor, cell_site, verts, nvc = ctx.net, ctx.vor, ctx.cell_site, ctx.verts, ctx.nvc
    cv, coe = np.asarray(net.cell_vertices), np.asarray(net.cell_of_entry)
    jmask = np.zeros(net.n_vertices, bool)
    jmask[cv[(ctx.eligible | ctx.with_neighbour(ctx.eligible))[coe]]] = True
    three = np.flatnonzero(jmask & (nvc == 3))
    if not three.size:
        return
    vdisp = np.full(net.n_vertices, np.nan)
    vmatched = np.zeros(net.n_vertices, bool)
    cells3 = ctx.vc_cells[ctx.vc_off[three][:, None] + np.arange(3)]
    ok3 = np.all(cell_site[cells3] >= 0, axis=1)
    t = np.full(three.size, -1)
    t[ok3] = vor.find_triangles(cell_site[cells3[ok3]], ctx.slot_shift(verts[three[ok3]], cells3[ok3]))
    hit = t >= 0
    vdisp[three[hit]] = ctx.distance(verts[three[hit]], vor.circumcentres[t[hit]])
    vmatched[three[hit]] = True
    unmatched = np.zeros(net.n_vertices, bool)
    unmatched[three[~hit]] = True
    _swapped(ctx, unmatched, vdisp)
    e_vert = ctx.e_vert
    have = (nvc[e_vert] == 3) & np.isfinite(vdisp[e_vert])
    ctx.disp[have] = vdisp[e_vert[have]]
    ctx.rule[have] = np.where(vmatched[e_vert[have]], 1, 2)


def _swapped(ctx: _Entries, unmatched: np.ndarray, vdisp: np.ndarray) -> None:
    """Rule 2: an edge a|b whose both ends are unmatched three-fold vertices, where the Voronoi
    diagram has the edge c|d instead; both ends take |midpoint of a|b − midpoint of c|d| (the mean
    over several such edges)."""
    net, vor, cell_site, verts = ctx.net, ctx.vor, ctx.cell_site, ctx.verts
    ev, ec = np.asarray(net.edge_vertices), np.asarray(net.edge_cells)
    sw = unmatched[ev[:, 0]] & unmatched[ev[:, 1]] & (ec[:, 1] >= 0) & (ec[:, 0] != ec[:, 1])
    if not sw.any():
        return
    vi, vj = ev[sw, 0], ev[sw, 1]
    a, b = ec[sw, 0], ec[sw, 1]
    ci = ctx.vc_cells[ctx.vc_off[vi][:, None] + np.arange(3)]
    cj = ctx.vc_cells[ctx.vc_off[vj][:, None] + np.arange(3)]
    c = ci.sum(axis=1) - a - b
    d = cj.sum(axis=1) - a - b
    good = (np.any(ci == c[:, None], axis=1) & np.any(cj == d[:, None], axis=1) & (c != d)
            & np.all(cell_site[ci] >= 0, axis=1) & np.all(cell_site[cj] >= 0, axis=1))
    vi, vj, a, b, c, d = vi[good], vj[good], a[good], b[good], c[good], d[good]
    if not vi.size:
        return
    mid = verts[vi] + 0.5 * vor.minimum_image(verts[vj] - verts[vi])
    acd = np.stack([a, c, d], axis=1)
    bcd = np.stack([b, c, d], axis=1)
    t1 = vor.find_triangles(cell_site[acd], ctx.slot_shift(mid, acd))
    t2 = vor.find_triangles(cell_site[bcd], ctx.slot_shift(mid, bcd))
    res = (t1 >= 0) & (t2 >= 0)
    c1 = vor.circumcentres[t1[res]]
    vmid = c1 + 0.5 * vor.minimum_image(vor.circumcentres[t2[res]] - c1)
    dsw = ctx.distance(mid[res], vmid)
    ends = np.concatenate([vi[res], vj[res]])
    ssum = np.bincount(ends, weights=np.concatenate([dsw, dsw]), minlength=net.n_vertices)
    scnt = np.bincount(ends, minlength=net.n_vertices)
    got = scnt > 0
    vdisp[got] = ssum[got] / scnt[got]


def _four_fold(ctx: _Entries) -> None:
    """Rule 1 at four-fold vertices: the mean of the Voronoi vertices of the triangles t with
    a ∈ t ⊂ S (the four cells meeting there)."""
    vor, cell_site, verts = ctx.vor, ctx.cell_site, ctx.verts
    four = np.flatnonzero(ctx.nvc[ctx.e_vert] == 4)
    if not four.size:
        return
    v, a = ctx.e_vert[four], ctx.e_cell[four]
    S = ctx.vc_cells[ctx.vc_off[v][:, None] + np.arange(4)]
    other = S != a[:, None]
    simple4 = (other.sum(axis=1) == 3) & np.all(cell_site[S] >= 0, axis=1)
    v, a, S, other, idx4 = v[simple4], a[simple4], S[simple4], other[simple4], four[simple4]
    if not idx4.size:
        return
    o = S[other].reshape(-1, 3)
    combos = np.stack([np.stack([a, o[:, i], o[:, j]], axis=1) for i, j in ((0, 1), (0, 2), (1, 2))],
                      axis=1)  # (n, 3 triangles, 3 cells)
    flat = combos.reshape(-1, 3)
    at = np.repeat(verts[v], 3, axis=0)
    tt = vor.find_triangles(cell_site[flat], ctx.slot_shift(at, flat)).reshape(-1, 3)
    found = tt >= 0
    rel = np.zeros(tt.shape + (2,))
    rel[found] = vor.minimum_image(vor.circumcentres[tt[found]] - at[found.ravel()])
    nf = found.sum(axis=1)
    got = nf > 0
    mean = rel.sum(axis=1)[got] / nf[got, None]
    ctx.disp[idx4[got]] = np.hypot(mean[:, 0], mean[:, 1])
    ctx.rule[idx4[got]] = 1


def _higher_fold(ctx: _Entries) -> None:
    """Rule 1 at five-fold and higher vertices (rare: a Python loop)."""
    vor, cell_site, verts = ctx.vor, ctx.cell_site, ctx.verts
    for k in np.flatnonzero((ctx.nvc[ctx.e_vert] >= 5) & (ctx.rule == 0)):
        v, a = ctx.e_vert[k], ctx.e_cell[k]
        S = ctx.vc_cells[ctx.vc_off[v] : ctx.vc_off[v + 1]]
        if np.any(cell_site[S] < 0):
            continue
        others = [x for x in S if x != a]
        combos = np.array([[a, x, y] for x, y in combinations(others, 2)], dtype=np.int64)
        if combos.size == 0:
            continue
        tt = vor.find_triangles(cell_site[combos], ctx.slot_shift(np.repeat(verts[v][None], len(combos), 0), combos))
        tt = np.unique(tt[tt >= 0])
        if tt.size:
            rel = vor.minimum_image(vor.circumcentres[tt] - verts[v])
            ctx.disp[k] = np.hypot(*rel.mean(axis=0))
            ctx.rule[k] = 1


def _fallback(ctx: _Entries) -> None:
    """Rule 3: the distance to the nearest vertex of the cell's own Voronoi region."""
    fb = np.flatnonzero(ctx.rule == 0)
    if not fb.size:
        return
    vor = ctx.vor
    tri, off = vor.incident()
    s = ctx.cell_site[ctx.e_cell[fb]]
    cnt = off[s + 1] - off[s]
    idx = np.repeat(off[s], cnt) + (np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt))
    dist = ctx.distance(np.repeat(ctx.verts[ctx.e_vert[fb]], cnt, axis=0), vor.circumcentres[tri[idx]])
    ctx.disp[fb] = np.fmin.reduceat(dist, np.concatenate([[0], np.cumsum(cnt)[:-1]]))
    ctx.rule[fb] = 3
