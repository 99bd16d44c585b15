"""Label image -> polygon network, with sub-pixel vertices.

:func:`network_from_labels` turns a label image (cells 1..K; 0 = junction lines or
background) into an open :class:`~cvtinfer.geometry.network.Network` in pixel coordinates,
x = column and y = row, pixel (r, c) covering ``[c - 0.5, c + 0.5] x [r - 0.5, r + 0.5]``.

Method
------
1. **Gaps.** 0 pixels within a few pixels of a cell (junction lines, 1 px or thicker) take
   the label of the nearest cell pixel; 0 pixels farther away are *background* (outside the
   tissue). Every filled pixel remembers the pixel it copied, so boundary points can later
   be placed on the junction's mid-line instead of on one side of it.
2. **Vertices.** The image gets a one-pixel ring of four "outside" labels (one per side).
   Every pixel corner whose 2x2 window holds three or more labels is a vertex (three cells,
   or four and more); where junction gaps were filled, 8-connected candidates form one
   vertex cluster. On touching labels adjacent candidates stay apart (they are the ends of a
   1-px edge, which ``min_edge`` may then collapse).
3. **Cells.** Each cell's outer boundary is walked crack by crack (4-connected cells,
   counter-clockwise in x/y); the clusters passed, in order, are its polygon, and the
   cracks between two clusters are the boundary points of that edge.
4. **Sub-pixel positions.** For every vertex, a line is fitted (total least squares) to
   the boundary points of each incident edge (the whole edge, leaving out the points next to
   either vertex); where the edge is curved (a parabola fits significantly better) its
   tangent at the vertex replaces the line. The vertex is the least-squares intersection of
   those lines. This removes the pixel-corner floor that vertices on the pixel grid put under
   Δ_CVT (about 0.5 px / √A). The cells stay straight-edged polygons through these vertices,
   the geometry the vertex model describes. (For raw images,
   :func:`cvtinfer.front.vertices.refine_vertices` refines them further from the image.)
5. **Short edges.** Edges shorter than ``min_edge * sqrt(<A>)`` (default 0.05) are collapsed (their
   vertices merged, positions refitted); 4-fold vertices are kept and counted, or split.
6. **Border.** Cells touching the image edge or the background are flagged ``border``, as
   are cells whose polygon area is off their pixel area by more than a factor of two.

Examples
--------
>>> import numpy as np
>>> from cvtinfer.front.labels import network_from_labels
>>> lab = np.ones((40, 40), dtype=int); lab[:, 20:] = 2; lab[20:, :20] = 3
>>> net = network_from_labels(lab)
>>> net.n_cells, bool(net.border.all())
(3, True)
"""

from __future__ import annotations

import math

import os
from typing import Any, NamedTuple

import numpy as np

from cvtinfer.errors import InputError, NetworkError
from cvtinfer.geometry.network import Network

__all__ = ["network_from_labels", "fill_junctions", "label_vertices"]

_EXCLUDE_NEAR_VERTEX = 0.5  # px: boundary points closer than this to a vertex are not fitted
# An edge's boundary points are fitted by a parabola instead of a line where it fits better by
# an F statistic above this (about 4 sigma): curved junctions then meet at their own angle,
# while straight ones keep the lower noise of the line (benchmarks/results/real/FINDINGS.md).
_CURVE_F = 16.0


def network_from_labels(
    labels: Any,
    *,
    min_edge: float = 0.05,
    split_4fold: bool = False,
    junction_radius: float | None = None,
    subpixel: bool = True,
    vertex_exclusion: float | None = None,
    curvature: bool = True,
    path: str | os.PathLike | None = None,
) -> Network:
    """Build the polygon network of a label image.

    Parameters
    ----------
    labels : (H, W) array_like of int
        Cells > 0; 0 = junction pixels or background. Labels need not be consecutive.
        Each label should be one 4-connected region (only the region holding its first
        pixel in raster order is traced).
    min_edge : float, default 0.05
        Edges shorter than ``min_edge * sqrt(A)`` (A: median area in px² of the complete
        cells off the border) are collapsed.
        0 keeps every edge. (0.15 collapses real short edges of disordered tissues and biases
        P(6) by -0.03 on rendered vertex-model tissues; on the MDCK images 0.05 matches the
        published polygon sides best: 76-84 % of cells exact, vs 72 % with 0.15.)
    split_4fold : bool, default False
        Split vertices where four or more cells meet into 3-fold vertices joined by short
        edges (along the shorter diagonal pair), instead of keeping them.
    junction_radius : float, optional
        0 pixels farther than this from any cell are background. Default: twice the median
        distance of 0 pixels to the nearest cell, clipped to [2, 8] px.
    subpixel : bool, default True
        Refine vertices by intersecting lines fitted to the junctions; False keeps the
        centres of the pixel-corner clusters.
    vertex_exclusion : float, optional
        Boundary points closer than this (px) to a vertex are left out of the line fits.
        Default 0.5 (exact rasterised labels). For labels from :func:`cvtinfer.front.segmentation.segment`
        of a raw image pass ``info["vertex_exclusion"]`` (``0.5 + ridge sigma``): the ridge
        filter rounds the corners of the watershed boundaries within about one sigma of a
        vertex, which otherwise shortens perimeters (Δ⟨p⟩ ≈ -0.02 on fluid tissues at 40 px).
    curvature : bool, default True
        Let an edge's boundary points bend: where a parabola fits them significantly better
        than a line (F > 16), its tangents at the two ends are intersected instead of the line,
        so that the vertices of curved junctions are found where the junctions meet (on
        rendered tissues with curved junctions and 40 px cells, median vertex error 1.3 -> 0.5
        px; straight ones unchanged). False: always a line.
    path : path-like, optional
        File the labels came from, named in error messages.

    Returns
    -------
    Network
        Open network (x = column, y = row, pixels). ``border`` flags cells touching the
        image edge or background, and cells whose polygon area is under half or over twice
        their pixel area (``meta["area_mismatch"]``: thin or tangled regions whose outline
        meets few junctions). ``meta`` also holds ``n_4fold``, ``merged_short_edges``,
        ``typical_area_px`` (the area behind the ``min_edge`` threshold),
        ``split_4fold``, ``dropped_cells``, ``junction_radius``, ``n_labels``, ``label``
        (the input label of every cell) and ``image_shape``.

    Raises
    ------
    InputError
        Labels not 2-D integers, fewer than two labels, or no cell with a closed polygon.
    """
    where = path if path is not None else "<labels>"
    lab = _as_labels(labels, where)
    h, w = lab.shape
    present = np.bincount(lab.ravel() if lab.dtype.kind in "iu" else lab.ravel().astype(np.int64))
    present[0] = 0
    ids = np.flatnonzero(present)
    if ids.size == 0:
        raise InputError("label image has no cells (every pixel is 0)", path=where)
    if ids.size == 1:
        raise InputError(f"label image has a single label ({int(ids[0])}); a network needs many cells",
                         path=where)
    # consecutive labels 1..K
    if ids[-1] != ids.size:
        lut = np.zeros(int(ids[-1]) + 1, dtype=np.int32)
        lut[ids] = np.arange(1, ids.size + 1, dtype=np.int32)
        lab = lut[lab]
    else:
        lab = lab.astype(np.int32, copy=False)
    k = int(ids.size)

    filled, src, r_j = fill_junctions(lab, junction_radius=junction_radius)
    excl = _EXCLUDE_NEAR_VERTEX if vertex_exclusion is None else float(vertex_exclusion)
    if not (np.isfinite(excl) and excl >= 0):
        raise InputError(f"vertex_exclusion must be a non-negative number of pixels, got {vertex_exclusion!r}",
                         path=where)
    cells, vertices, cell_vertices, cell_offsets, border, meta = _build(
        filled, src, k, min_edge=min_edge, subpixel=subpixel, split_4fold=split_4fold, where=where,
        exclusion=excl, curvature=bool(curvature))
    if cell_offsets.size < 2:
        raise InputError("no closed cells found: no cell is surrounded by at least three vertices", path=where)
    meta.update(
        junction_radius=float(r_j),
        n_labels=k,
        label=ids[cells].astype(np.int64).tolist(),
        image_shape=[int(h), int(w)],
    )
    try:
        return Network(vertices, cell_vertices, cell_offsets, border=border, meta=meta)
    except NetworkError as exc:
        raise NetworkError(f"could not build a consistent network from the labels: {exc.message}",
                           path=where) from None


def _as_labels(labels: Any, where: Any) -> np.ndarray:
    lab = np.asarray(labels)
    if lab.ndim != 2:
        raise InputError(f"labels must be a 2-D image, got shape {lab.shape}", path=where)
    if lab.shape[0] < 2 or lab.shape[1] < 2:
        raise InputError(f"label image is {lab.shape[0]}x{lab.shape[1]}; too small", path=where)
    if lab.dtype == bool or lab.dtype.kind not in "iuf":
        raise InputError(f"labels must be integers, got dtype {lab.dtype}", path=where)
    if lab.dtype.kind == "f":
        if not np.all(np.isfinite(lab)) or not np.all(lab == np.round(lab)):
            raise InputError("labels must be integers, got non-integer floats", path=where)
        lab = lab.astype(np.int64)
    if lab.size and lab.min() < 0:
        raise InputError(f"labels must be >= 0, got {int(lab.min())}", path=where)
    if lab.max() > np.iinfo(np.int32).max - 8:
        raise InputError(f"label values up to {int(lab.max())} are too large", path=where)
    return np.ascontiguousarray(lab)


def fill_junctions(labels: np.ndarray, *, junction_radius: float | None = None
                   ) -> tuple[np.ndarray, np.ndarray | None, float]:
    """Assign 0 pixels near cells (junction lines) to the nearest cell; leave background at 0.

    Parameters
    ----------
    labels : (H, W) ndarray of int32
        Cells > 0.
    junction_radius : float, optional
        Maximum distance (px) of a junction pixel from a cell; see :func:`network_from_labels`.

    Returns
    -------
    filled : (H, W) int32
    src : (H, W, 2) int32 or None
        Source pixel (row, col) of every pixel; None when nothing was filled.
    radius : float
        The junction radius used (0 when there were no 0 pixels).
    """
    lab = np.ascontiguousarray(labels, dtype=np.int32)
    zero = lab == 0
    if not zero.any():
        return lab, None, 0.0
    from cvtinfer.front._seg_kernels import fill_gaps

    rmax = 8 if junction_radius is None else int(np.ceil(junction_radius))
    rmax = max(1, rmax)
    filled, src, d2 = fill_gaps(lab, rmax)
    if junction_radius is None:
        dz = d2[zero]
        found = dz[(dz > 0) & (dz <= 16)]  # thin structures only: far background does not count
        med = float(np.sqrt(np.median(found))) if found.size else 1.0
        radius = float(np.clip(2.0 * med, 2.0, 8.0))
    else:
        radius = float(junction_radius)
    far = zero & ((d2 < 0) | (d2 > radius * radius))
    if far.any():
        far = _background(far, d2 < 0, radius)
    if far.any():
        filled[far] = 0
        src[far, 0] = np.nonzero(far)[0]
        src[far, 1] = np.nonzero(far)[1]
    return filled, src, radius


def _background(far: np.ndarray, beyond_reach: np.ndarray, radius: float) -> np.ndarray:
    """The 0 pixels beyond the junction radius that are background, not a wide junction gap.

    A gap wider than the radius inside the tissue (where three thick junctions meet, or where a
    cell of a few pixels vanished in the rasterisation) is a small island enclosed by cells;
    background touches the image edge, reaches beyond the gap filler's range, or is larger
    than a disc of twice the junction radius. Calling an island background would make every
    cell around it a border cell (on polydisperse label images, most cells).
    """
    from scipy import ndimage as ndi

    comp, n = ndi.label(far, structure=np.ones((3, 3), bool))
    if n == 0:
        return far
    size = np.bincount(comp.ravel(), minlength=n + 1)
    big = size > math.pi * (2.0 * radius) ** 2
    edge = np.zeros(n + 1, bool)
    for side in (comp[0], comp[-1], comp[:, 0], comp[:, -1]):
        edge[side] = True
    out_of_reach = np.zeros(n + 1, bool)
    out_of_reach[comp[beyond_reach & far]] = True
    keep = big | edge | out_of_reach
    keep[0] = False
    return keep[comp]


def label_vertices(filled: np.ndarray, *, merge: bool = True) -> tuple[np.ndarray, np.ndarray, int]:
    """Pixel-corner vertex clusters of a gap-free label image.

    Parameters
    ----------
    filled : (H, W) int
        Label image without junction gaps (0 only as background).
    merge : bool, default True
        Merge 8-connected candidate corners into one vertex. Needed where junction gaps were
        filled (ties of the nearest-label fill leave ragged clusters); on labels that touched
        already, two adjacent corners are the two ends of a real 1-px edge and stay apart.

    Returns
    -------
    corner_cluster : (H+3, W+3) int32
        Cluster id of every corner of the *padded* image (-1 = none).
    padded : (H+2, W+2) int32
        The image with its ring of outside labels (K+1 top, K+2 bottom, K+3 left, K+4 right).
    n_clusters : int
    """
    from scipy import ndimage as ndi

    k = int(filled.max())
    hp, wp = filled.shape[0] + 2, filled.shape[1] + 2
    padded = np.empty((hp, wp), dtype=np.int32)
    padded[1:-1, 1:-1] = filled
    padded[0, :] = k + 1
    padded[-1, :] = k + 2
    padded[1:-1, 0] = k + 3
    padded[1:-1, -1] = k + 4
    from cvtinfer.front._seg_kernels import corner_mask

    inner = corner_mask(padded)  # (hp-1, wp-1): corner (i+1, j+1)
    structure = np.ones((3, 3), dtype=bool) if merge else np.array([[0, 0, 0], [0, 1, 0], [0, 0, 0]], dtype=bool)
    cl, n_clusters = ndi.label(inner, structure=structure)
    corner = np.full((hp + 1, wp + 1), -1, dtype=np.int32)
    corner[1:-1, 1:-1] = cl.astype(np.int32) - 1
    return corner, padded, int(n_clusters)


class _Loops(NamedTuple):
    """Every cell's boundary walk: the vertex clusters it passes and the boundary points between them."""

    ids: np.ndarray  # (L,) vertex of every loop entry, cell after cell
    offsets: np.ndarray  # (K+1,)
    crack_xy: np.ndarray  # (N, 2) boundary points (x, y), on the junction mid-line where gaps were filled
    crack_cell: np.ndarray  # (N,) cell walking each point
    crack_seg: np.ndarray  # (N,) loop segment of each point (-2: inside a vertex cluster)
    touches: np.ndarray  # (K,) cell touches the background or the image edge
    simple: np.ndarray  # (K,) loop is a polygon: >= 3 vertices, none repeated


def _build(filled: np.ndarray, src: np.ndarray | None, k: int, *, min_edge: float, subpixel: bool,
           split_4fold: bool, where: Any, exclusion: float, curvature: bool):
    """Vertices and cells of a gap-free label image: the steps 2-6 of the module docstring."""
    corner, padded, n_clusters = label_vertices(filled, merge=src is not None)
    if n_clusters < 3:
        raise InputError("no closed cells found: fewer than three points where three labels meet", path=where)
    loops = _trace(padded, src, corner, k)
    f_curve = _CURVE_F if curvature else 0.0
    vpos = _cluster_centres(corner, n_clusters)
    if subpixel:
        vpos = _refine(vpos, loops, exclusion, f_curve)
    cells_area = np.bincount(filled.ravel(), minlength=k + 1)[1:].astype(np.float64)  # pixel area of every label
    typical_area = _typical_area(cells_area, loops)
    merged = 0
    if min_edge > 0:
        loops, vpos, merged = _collapse_short_edges(loops, vpos, min_edge * np.sqrt(typical_area))
        if merged and subpixel:
            vpos = _refine(vpos, loops, exclusion, f_curve)
    cells, vertices, cell_vertices, offsets = _compact(loops, vpos)
    border = loops.touches[cells].astype(bool)
    n_cells_at = np.bincount(cell_vertices, minlength=vertices.shape[0])
    meta: dict[str, Any] = {
        "n_4fold": int((n_cells_at >= 4).sum()),
        "merged_short_edges": merged,
        "dropped_cells": int(k - cells.size),
        "min_edge": float(min_edge),
        "subpixel": bool(subpixel),
        "vertex_exclusion": float(exclusion),
        "curvature": bool(curvature),
        "typical_area_px": typical_area,
        "split_4fold": 0,
    }
    if split_4fold and meta["n_4fold"]:
        vertices, cell_vertices, offsets, meta["split_4fold"] = _split_4fold(vertices, cell_vertices, offsets,
                                                                             typical_area)
    mismatch = _area_mismatch(vertices, cell_vertices, offsets, cells_area[cells])
    meta["area_mismatch"] = int((mismatch & ~border).sum())
    return cells, vertices, cell_vertices, offsets, border | mismatch, meta


def _trace(padded: np.ndarray, src: np.ndarray | None, corner: np.ndarray, k: int) -> _Loops:
    """Walk every cell's outer boundary (step 3), boundary points on the junction mid-lines."""
    from cvtinfer.front._seg_kernels import first_pixels, trace_cells

    hp, wp = padded.shape
    if src is not None:
        # source pixel of every padded pixel, in padded coordinates (the ring is its own source)
        psrc = np.empty((hp, wp, 2), dtype=np.int32)
        psrc[..., 0] = np.arange(hp)[:, None]
        psrc[..., 1] = np.arange(wp)[None, :]
        psrc[1:-1, 1:-1] = src + 1
    else:
        psrc = np.zeros((1, 1, 2), dtype=np.int32)
    starts = first_pixels(padded, k)
    n_diff = int((padded[:, 1:] != padded[:, :-1]).sum() + (padded[1:, :] != padded[:-1, :]).sum())
    loop_ids, loop_off, crack_xy, crack_cell, crack_seg, touches, _ = trace_cells(
        padded, psrc, src is not None, corner, starts, k, 2 * n_diff + 8)
    crack_xy -= 1.0  # padded pixel centres -> image pixel centres (x = col, y = row)
    # cells whose loop repeats a vertex (spikes, non-simple walks) cannot be polygons
    simple = (np.diff(loop_off) >= 3) & ~_has_repeats(loop_ids, loop_off)
    return _Loops(loop_ids, loop_off, crack_xy, crack_cell, crack_seg, touches, simple)


def _cluster_centres(corner: np.ndarray, n_clusters: int) -> np.ndarray:
    """(n, 2) centre of every corner cluster (corner (i, j) of the padded image at x = j - 1.5, y = i - 1.5)."""
    ci, cj = np.nonzero(corner >= 0)
    cid = corner[ci, cj]
    cnt = np.bincount(cid, minlength=n_clusters).astype(np.float64)
    return np.stack([np.bincount(cid, cj - 1.5, n_clusters) / cnt, np.bincount(cid, ci - 1.5, n_clusters) / cnt], 1)


def _typical_area(cells_area: np.ndarray, loops: _Loops) -> float:
    """Median pixel area of the complete cells off the border (robust to a huge background-like cell)."""
    inner = loops.simple & ~loops.touches.astype(bool)
    pool = cells_area[inner] if inner.any() else (cells_area[loops.simple] if loops.simple.any() else cells_area)
    return float(np.median(pool))


def _collapse_short_edges(loops: _Loops, vpos: np.ndarray, min_length: float) -> tuple[_Loops, np.ndarray, int]:
    """Merge the vertices of every edge shorter than ``min_length`` px (step 5)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    n_clusters = vpos.shape[0]
    a, b = _loop_edges(loops.ids, loops.offsets, loops.simple)
    length = np.hypot(*(vpos[a] - vpos[b]).T)
    short = length < min_length
    if not short.any():
        return loops, vpos, 0
    g = coo_matrix((np.ones(int(short.sum())), (a[short], b[short])), shape=(n_clusters, n_clusters))
    _, root = connected_components(g, directed=False)
    merged = int(np.unique(np.stack([np.minimum(a[short], b[short]), np.maximum(a[short], b[short])]),
                           axis=1).shape[1])
    n_roots = int(root.max()) + 1
    cnt = np.bincount(root, minlength=n_roots).astype(np.float64)
    vmerged = np.stack([np.bincount(root, vpos[:, 0], n_roots), np.bincount(root, vpos[:, 1], n_roots)], 1)
    vmerged /= cnt[:, None]
    ids, off, crack_seg, keep = _relabel_loops(root, loops.ids, loops.offsets, loops.crack_cell, loops.crack_seg)
    loops = loops._replace(ids=ids, offsets=off, crack_seg=crack_seg, simple=loops.simple & keep)
    return loops, vmerged, merged


def _compact(loops: _Loops, vpos: np.ndarray):
    """The polygon cells and only the vertices they use, renumbered."""
    cells = np.flatnonzero(loops.simple)
    sides = np.diff(loops.offsets)[cells]
    cell_of_entry = np.repeat(np.arange(loops.offsets.size - 1), np.diff(loops.offsets))
    cv = loops.ids[loops.simple[cell_of_entry]].astype(np.int64)
    used = np.unique(cv)
    remap = np.full(vpos.shape[0], -1, dtype=np.int64)
    remap[used] = np.arange(used.size)
    offsets = np.concatenate([[0], np.cumsum(sides)]).astype(np.int64)
    return cells, vpos[used], remap[cv], offsets


def _area_mismatch(vertices: np.ndarray, cell_vertices: np.ndarray, offsets: np.ndarray,
                   pixel_area: np.ndarray) -> np.ndarray:
    """Cells whose polygon area is under half or over twice their pixel area (step 6).

    Such a polygon has lost vertices (a thin or tangled region whose outline visits few
    junctions): the cell is kept, but out of the statistics.
    """
    from cvtinfer.geometry.polygon import polygon_moments

    if not pixel_area.size:
        return np.zeros(0, dtype=bool)
    area, _, _ = polygon_moments(vertices[cell_vertices], offsets)
    ratio = np.abs(area) / np.maximum(pixel_area, 1.0)
    return (ratio < 0.5) | (ratio > 2.0)


def _loop_edges(loop_ids: np.ndarray, loop_off: np.ndarray, keep: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(from, to) vertex pairs of the loop segments of kept cells."""
    m = loop_ids.size
    nxt = np.arange(1, m + 1)
    ends = loop_off[1:] - 1
    nonempty = np.diff(loop_off) > 0
    nxt[ends[nonempty]] = loop_off[:-1][nonempty]
    cell_of = np.repeat(np.arange(loop_off.size - 1), np.diff(loop_off))
    sel = keep[cell_of]
    return loop_ids[sel].astype(np.int64), loop_ids[nxt[sel]].astype(np.int64)


def _has_repeats(loop_ids: np.ndarray, loop_off: np.ndarray) -> np.ndarray:
    """(C,) bool: True for cells whose loop lists a vertex twice."""
    n_cells = loop_off.size - 1
    cell_of = np.repeat(np.arange(n_cells), np.diff(loop_off))
    order = np.lexsort((loop_ids, cell_of))
    sc, sv = cell_of[order], loop_ids[order]
    dup = (sc[1:] == sc[:-1]) & (sv[1:] == sv[:-1])
    out = np.zeros(n_cells, dtype=bool)
    out[sc[1:][dup]] = True
    return out


def _relabel_loops(root, loop_ids, loop_off, crack_cell, crack_seg):
    """Apply a vertex merge to the loops; drop repeated vertices and re-index crack segments."""
    n_cells = loop_off.size - 1
    sides = np.diff(loop_off)
    cell_of = np.repeat(np.arange(n_cells), sides)
    ids = root[loop_ids]
    nxt = np.arange(1, ids.size + 1)
    nonempty = sides > 0
    nxt[loop_off[1:][nonempty] - 1] = loop_off[:-1][nonempty]
    survive = ids != ids[nxt]  # entry j starts a segment whose ends differ
    new_sides = np.bincount(cell_of[survive], minlength=n_cells)
    new_off = np.concatenate([[0], np.cumsum(new_sides)]).astype(np.int64)
    # new index of every surviving entry within its cell
    rank = np.cumsum(survive) - 1
    base = np.concatenate([[0], np.cumsum(survive)])[loop_off[:-1]]
    seg_map_all = np.where(survive, rank - base[cell_of], -2)
    loop_ids_new = ids[survive].astype(np.int32)
    keep = (new_sides >= 3) & ~_has_repeats(loop_ids_new, new_off)
    valid = crack_seg >= 0
    glob = np.where(valid, loop_off[crack_cell] + np.maximum(crack_seg, 0), 0)
    crack_seg_new = np.where(valid, seg_map_all[glob] if glob.size else glob, -2)
    return loop_ids_new, new_off, crack_seg_new.astype(np.int32), keep


def _refine(v0: np.ndarray, loops: _Loops, exclusion: float, f_curve: float) -> np.ndarray:
    """Least-squares intersection of the lines (or curve tangents) fitted to the edges around every vertex."""
    from cvtinfer.front._seg_kernels import refine_normal_equations

    if loops.crack_xy.shape[0] == 0:
        return v0
    eq = refine_normal_equations(np.ascontiguousarray(v0, dtype=np.float64), loops.ids.astype(np.int64),
                                 loops.offsets.astype(np.int64), loops.crack_xy, loops.crack_cell, loops.crack_seg,
                                 np.ascontiguousarray(loops.simple, dtype=np.bool_), exclusion, f_curve)
    a11, a12, a22, b1, b2 = eq.T
    # weak pull towards the cluster centre keeps the system regular when lines are parallel
    lam = 1e-3 * (a11 + a22) + 1e-9
    a11 = a11 + lam
    a22 = a22 + lam
    b1 = b1 + lam * v0[:, 0]
    b2 = b2 + lam * v0[:, 1]
    det = a11 * a22 - a12 * a12
    x = (a22 * b1 - a12 * b2) / det
    y = (a11 * b2 - a12 * b1) / det
    # need two well-separated directions: smallest eigenvalue of A relative to its trace
    tr_a = a11 + a22
    lam_min = 0.5 * (tr_a - np.sqrt((a11 - a22) ** 2 + 4 * a12**2))
    good = (lam_min > 0.05 * tr_a) & np.isfinite(x) & np.isfinite(y)
    good &= np.hypot(x - v0[:, 0], y - v0[:, 1]) < 3.0
    out = v0.copy()
    out[good, 0] = x[good]
    out[good, 1] = y[good]
    return out


def _split_4fold(vertices, cell_vertices, offsets, mean_area):
    """Split every vertex shared by four or more cells into 3-fold vertices.

    For a vertex shared by cells around it in angular order, the two cells of the pair
    whose centroids are closer become neighbours: the vertex is replaced by two vertices
    a short distance (0.05 sqrt(<A>) in all) apart along the line joining those two centroids.
    Only exactly 4-fold vertices are split; higher orders are kept.
    """
    vertices = vertices.copy()
    n_v = vertices.shape[0]
    cell_of = np.repeat(np.arange(offsets.size - 1), np.diff(offsets))
    counts = np.bincount(cell_vertices, minlength=n_v)
    # centroids of the polygons (vertex means are enough to choose the pair)
    cx = np.bincount(cell_of, vertices[cell_vertices, 0]) / np.diff(offsets)
    cy = np.bincount(cell_of, vertices[cell_vertices, 1]) / np.diff(offsets)
    cv = cell_vertices.copy()
    new_vertices = [vertices]
    n_split = 0
    eps = 0.025 * np.sqrt(mean_area)
    lists = {}
    for e in np.flatnonzero(counts[cv] == 4):
        lists.setdefault(int(cv[e]), []).append(e)
    insert: dict[int, tuple[int, int]] = {}
    for v, ents in lists.items():
        cells = cell_of[ents]
        p = vertices[v]
        ang = np.arctan2(cy[cells] - p[1], cx[cells] - p[0])
        o = np.argsort(ang)
        ents = [ents[i] for i in o]
        cells = cells[o]
        d02 = np.hypot(cx[cells[0]] - cx[cells[2]], cy[cells[0]] - cy[cells[2]])
        d13 = np.hypot(cx[cells[1]] - cx[cells[3]], cy[cells[1]] - cy[cells[3]])
        near = (0, 2) if d02 < d13 else (1, 3)
        far = (1, 3) if near == (0, 2) else (0, 2)
        # the two far cells keep one new vertex each; the near pair gets both (a new edge)
        u = np.array([cx[cells[far[0]]] - p[0], cy[cells[far[0]]] - p[1]])
        nu = np.linalg.norm(u)
        u = u / nu if nu > 0 else np.array([1.0, 0.0])
        va = n_v + 2 * n_split
        vb = va + 1
        new_vertices.append(np.array([p + eps * u, p - eps * u]))
        cv[ents[far[0]]] = va
        cv[ents[far[1]]] = vb
        insert[ents[near[0]]] = (va, vb)
        insert[ents[near[1]]] = (vb, va)
        n_split += 1
    if not n_split:
        return vertices, cell_vertices, offsets, 0
    verts = np.concatenate(new_vertices)
    out_cv = []
    out_off = [0]
    for c in range(offsets.size - 1):
        loop = []
        for e in range(offsets[c], offsets[c + 1]):
            if e in insert:
                loop.extend(insert[e])
            else:
                loop.append(int(cv[e]))
        out_cv.extend(loop)
        out_off.append(len(out_cv))
    # order of the inserted pair must follow the loop: fix by choosing the order that keeps
    # the polygon simple (the one whose first vertex is closer to the previous loop vertex)
    out_cv = np.asarray(out_cv, dtype=np.int64)
    out_off = np.asarray(out_off, dtype=np.int64)
    for c in range(out_off.size - 1):
        s, t = out_off[c], out_off[c + 1]
        loop = out_cv[s:t]
        for idx in range(loop.size):
            a, b = loop[idx], loop[(idx + 1) % loop.size]
            if a >= n_v and b >= n_v and abs(a - b) == 1 and min(a, b) % 2 == n_v % 2:
                prev = loop[idx - 1]
                nxt = loop[(idx + 2) % loop.size]
                d_keep = np.linalg.norm(verts[prev] - verts[a]) + np.linalg.norm(verts[b] - verts[nxt])
                d_swap = np.linalg.norm(verts[prev] - verts[b]) + np.linalg.norm(verts[a] - verts[nxt])
                if d_swap < d_keep:
                    loop[idx], loop[(idx + 1) % loop.size] = b, a
        out_cv[s:t] = loop
    return verts, out_cv, out_off, n_split
