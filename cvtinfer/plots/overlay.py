"""The overlay figure: a segmented network over its image, judged at a glance.

What it shows (see ``docs/analyze.md``):

* the image (grey), or the label mask when there is no image;
* every cell filled with a colour for its shape index ``p = P / sqrt(A)`` (colour bar,
  fixed range 3.5 to 4.6 so that figures compare; the honeycomb value 3.722 and the rigidity
  transition 3.81 are marked on it);
* cells left out of the statistics (cut by the image edge or touching background) in grey;
* the network's edges in black and the Voronoi tessellation of the cell centroids in red,
  as in the insets of Fig. 1 of the paper: where they coincide the tiling is a CVT;
* a title with the number of cells, ``<p>``, ``P(6)``, ``Delta_CVT`` and the inference.

The figure is a :class:`matplotlib.figure.Figure` on an Agg canvas: no pyplot state, no
window, safe in scripts and worker processes.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from cvtinfer.geometry.network import Network

__all__ = ["overlay_figure", "voronoi_segments", "P_RANGE"]

#: Colour range of the shape index in every overlay.
P_RANGE = (3.5, 4.6)


def voronoi_segments(points: np.ndarray, keep: np.ndarray | None = None, *, box: np.ndarray | None = None) -> np.ndarray:
    """Finite ridges of the Voronoi diagram of ``points`` as segments.

    Parameters
    ----------
    points : (N, 2) ndarray of float
        Seeds (cell centroids).
    keep : (N,) ndarray of bool, optional
        Only ridges next to at least one kept seed are returned.
    box : (2,) array_like, optional
        Periodic box: the seeds' periodic images take part, so every seed gets its whole
        periodic region, drawn next to the seed as given (which may lie outside the box).

    Returns
    -------
    (R, 2, 2) ndarray of float
        Segment end points.

    Examples
    --------
    >>> import numpy as np
    >>> g = np.array([[x, y] for x in range(4) for y in range(4)], float)
    >>> seg = voronoi_segments(g)
    >>> len(seg), sorted({float(np.hypot(*(s[1] - s[0]))) for s in seg})
    (12, [1.0])
    """
    from scipy.spatial import QhullError, Voronoi

    points = np.asarray(points, dtype=np.float64)
    ok = np.all(np.isfinite(points), axis=1)
    if ok.sum() < 3:
        return np.zeros((0, 2, 2))
    idx = np.flatnonzero(ok)
    seeds = points[idx]
    owner = idx
    if box is not None:
        box = np.asarray(box, dtype=np.float64)
        shifts = np.array([(i, j) for i in (0, -1, 1) for j in (0, -1, 1)], float) * box  # (0, 0) first
        seeds = (seeds[None, :, :] + shifts[:, None, :]).reshape(-1, 2)
        owner = np.concatenate([idx, np.full(len(seeds) - len(idx), -1)])  # images own nothing
    try:
        vor = Voronoi(seeds)
    except QhullError:
        return np.zeros((0, 2, 2))
    rv = np.asarray(vor.ridge_vertices, dtype=np.int64)
    rp = owner[np.asarray(vor.ridge_points, dtype=np.int64)]
    finite = np.all(rv >= 0, axis=1) & ((rp[:, 0] >= 0) | (rp[:, 1] >= 0))
    if keep is not None:
        keep = np.append(np.asarray(keep, bool), False)  # index -1: an image, never kept itself
        finite &= keep[rp[:, 0]] | keep[rp[:, 1]]
    return vor.vertices[rv[finite]]


def _polygons(net: Network) -> list[np.ndarray]:
    return [net.cell_coordinates(c) for c in range(net.n_cells)]


def overlay_figure(
    network: Network,
    *,
    image: np.ndarray | None = None,
    labels: np.ndarray | None = None,
    shape_index: np.ndarray | None = None,
    observables: Mapping[str, Any] | None = None,
    inference: Mapping[str, Any] | None = None,
    title: str | None = None,
    width_in: float = 8.0,
):
    """Draw the overlay of a network on its image.

    Parameters
    ----------
    network : Network
        In pixel coordinates (x = column, y = row) when ``image`` is given.
    image : (H, W) ndarray, optional
        Shown in grey under the network (percentile-stretched).
    labels : (H, W) ndarray of int, optional
        Shown (as a mask) when there is no image.
    shape_index : (C,) ndarray of float, optional
        Per-cell ``p``; computed from the network if omitted.
    observables, inference : mapping, optional
        The analysis' dictionaries, summarised in the title.
    title : str, optional
        First title line (e.g. the file name).
    width_in : float, default 8
        Figure width in inches.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import LineCollection, PolyCollection
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    net = network
    if shape_index is None:
        with np.errstate(divide="ignore", invalid="ignore"):
            shape_index = net.cell_perimeter() / np.sqrt(net.cell_area())
    shape_index = np.asarray(shape_index, dtype=np.float64)
    border = np.asarray(net.border, bool)

    backdrop = image if image is not None else (None if labels is None else (np.asarray(labels) > 0).astype(float))
    if backdrop is not None:
        h, w = backdrop.shape[:2]
        xlim, ylim = (-0.5, w - 0.5), (h - 0.5, -0.5)
    else:
        lo, hi = net.vertices.min(axis=0), net.vertices.max(axis=0)
        if net.periodic:
            lo, hi = np.zeros(2), np.asarray(net.box)
        pad = 0.02 * float(np.max(hi - lo))
        xlim, ylim = (lo[0] - pad, hi[0] + pad), (hi[1] + pad, lo[1] - pad)
    aspect = abs(ylim[0] - ylim[1]) / max(abs(xlim[1] - xlim[0]), 1e-12)

    fig = Figure(figsize=(width_in, max(2.5, width_in * 0.82 * aspect + 1.2)), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    if backdrop is not None:
        finite = backdrop[np.isfinite(backdrop)]
        vmin, vmax = (np.percentile(finite, [0.5, 99.5]) if finite.size else (0.0, 1.0))
        ax.imshow(backdrop, cmap="gray", vmin=vmin, vmax=vmax if vmax > vmin else vmin + 1, interpolation="nearest")

    polys = _polygons(net)
    cmap = _cmap()
    norm = Normalize(*P_RANGE)
    inner = ~border & np.isfinite(shape_index)
    if inner.any():
        pc = PolyCollection([polys[c] for c in np.flatnonzero(inner)], array=shape_index[inner], cmap=cmap,
                            norm=norm, alpha=0.45, edgecolors="none")
        ax.add_collection(pc)
        cb = fig.colorbar(pc, ax=ax, shrink=0.8, extend="both", pad=0.01)
        cb.set_label("cell shape index p = P/√A")
        cb.solids.set_alpha(1)
        for v, ls in ((3.722, ":"), (3.81, "--")):
            cb.ax.axhline(v, color="k", lw=1, ls=ls)
    if (~inner).any():
        ax.add_collection(PolyCollection([polys[c] for c in np.flatnonzero(~inner)], facecolors="0.6", alpha=0.55,
                                         edgecolors="none"))

    segs = [np.stack([p, np.roll(p, -1, axis=0)], axis=1) for p in polys]
    edges = np.concatenate(segs) if segs else np.zeros((0, 2, 2))
    lw = float(np.clip(400.0 / max(np.sqrt(max(net.n_cells, 1)) * 20, 1), 0.4, 1.2))
    ax.add_collection(LineCollection(edges, colors="k", linewidths=lw))
    # Periodic cells are drawn unwrapped, so their centroids must be taken the same way.
    centroids = _unwrapped_centroids(net) if net.periodic else net.cell_centroid()
    vor = voronoi_segments(centroids, keep=inner, box=net.box if net.periodic else None)
    ax.add_collection(LineCollection(vor, colors="tab:red", linewidths=lw, alpha=0.9))
    ax.plot(centroids[inner, 0], centroids[inner, 1], ".", color="tab:red", ms=1.5)
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    ax.legend(
        handles=[
            Line2D([], [], color="k", lw=1.2, label="segmented network"),
            Line2D([], [], color="tab:red", lw=1.2, label="Voronoi of centroids"),
            Patch(facecolor="0.6", alpha=0.55, label=f"left out ({int((~inner).sum())} cells)"),
        ],
        loc="upper left", bbox_to_anchor=(0, -0.01), ncol=3, frameon=False, fontsize=8,
    )
    ax.set_title(_title(title, observables, inference, int(inner.sum())), fontsize=9, loc="left")
    return fig


def _unwrapped_centroids(net: Network) -> np.ndarray:
    """Centroids of a periodic network next to the cells' drawn (unwrapped) outlines."""
    out = np.empty((net.n_cells, 2))
    for c in range(net.n_cells):
        p = net.cell_coordinates(c)
        x, y = p[:, 0], p[:, 1]
        xn, yn = np.roll(x, -1), np.roll(y, -1)
        cr = x * yn - xn * y
        a = cr.sum() / 2
        out[c] = [((x + xn) * cr).sum() / (6 * a), ((y + yn) * cr).sum() / (6 * a)] if a != 0 else p.mean(axis=0)
    return out


def _cmap():
    import matplotlib

    return matplotlib.colormaps["viridis"]


def _fmt(v: Any, nd: int = 3) -> str:
    try:
        v = float(v)
    except (TypeError, ValueError):
        return "–"
    return "–" if not np.isfinite(v) else f"{v:.{nd}f}"


def _title(first: str | None, obs: Mapping[str, Any] | None, inf: Mapping[str, Any] | None, n_inner: int) -> str:
    lines = [first] if first else []
    if obs:
        lines.append(
            f"{int(obs.get('n_cells', n_inner))} cells   ⟨p⟩ = {_fmt(obs.get('mean_p'))}   "
            f"var(p) = {_fmt(obs.get('var_p'), 4)}   P(6) = {_fmt(obs.get('p6'))}   "
            f"Δ_CVT = {_fmt(obs.get('delta_cvt'), 4)}"
        )
    if inf:
        e = inf.get("e") or {}
        p0e = inf.get("p0_eff") or {}
        ind = "" if inf.get("in_distribution", True) else "   (outside the library: do not trust)"
        lines.append(
            f"e = {_fmt(e.get('value'), 2)} [{_fmt(e.get('low'), 2)}, {_fmt(e.get('high'), 2)}]   "
            f"p0_eff = {_fmt(p0e.get('value'), 2)}   {inf.get('phase', '?')} (P(solid) = {_fmt(inf.get('p_solid'), 2)})"
            f"   scene: {inf.get('scene', '?')}{ind}"
        )
    return "\n".join(lines)
