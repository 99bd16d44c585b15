"""The overlay figure: a segmented network over its image, judged at a glance.

What it shows (see ``docs/analyze.md``):

* the image (grey), or the label mask when there is no image — kept visible: by default
  (``style="outline"``) every cell is *outlined* in the colour of its shape index
  ``p = P / sqrt(A)`` rather than filled (``style="fill"``: translucent fills); the colour bar has
  the fixed range 3.5 to 4.6 so that figures compare, with the honeycomb value 3.722 and the
  rigidity transition 3.81 marked;
* cells left out of the statistics (cut by the image edge, touching background, degenerate) in
  grey, dashed — the same count as the console's "cells left out";
* the Voronoi tessellation of the cell centroids in red, as in the insets of Fig. 1 of the
  paper: where it coincides with the outlines the tiling is a CVT;
* optionally (``cell_ids``) each cell's label at its centroid;
* the shape anisotropy (``docs/anisotropy.md``): every used cell's elongation axis as a short bar
  through its centroid (length growing with its elongation ε), the tissue's principal axes (the
  axes of the cells' mean elongation tensor, scaled by ``1 ± |Q|``) and, when the inference carries
  the stretch tensor (``e1``, ``e2``, ``theta_deg``), the inferred stretch ellipse ``(1 + e1,
  1 + e2)`` at ``theta_deg`` with the ellipses of its interval ends and the ends of the θ
  interval as rays;
* a title with the number of cells, ``<p>``, ``P(6)``, ``Delta_CVT`` and the inference, with a
  red warning when the inference should not be trusted.

Line widths and fonts scale with the image size, so a 4000 px image is as legible as a 400 px one.
:func:`library_map_figure` is the second figure: the tissue on the library's map.

The figure is a :class:`matplotlib.figure.Figure` on an Agg canvas: no pyplot state, no
window, safe in scripts and worker processes.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from cvtinfer.geometry.network import Network

__all__ = ["overlay_figure", "overlay_for_result", "library_map_figure", "voronoi_segments", "cell_axis_segments",
           "P_RANGE"]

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


def cell_axis_segments(centroids: np.ndarray, elongation: np.ndarray, axis_deg: np.ndarray, area: np.ndarray,
                       keep: np.ndarray | None = None) -> np.ndarray:
    """Short bars along every cell's elongation axis, through its centroid.

    A bar's half length is ``sqrt(A) * min(ε, 0.5)``: a round cell gets none, a cell twice as
    long as wide (ε = 0.6) one as long as the cell is wide.

    Parameters
    ----------
    centroids : (C, 2) ndarray
    elongation : (C,) ndarray
        ε = (λ1 − λ2)/(λ1 + λ2) of each cell's second-moment tensor.
    axis_deg : (C,) ndarray
        Its axis, ``atan2(dy, dx)`` in degrees.
    area : (C,) ndarray
    keep : (C,) ndarray of bool, optional
        Cells to draw (default: every cell with finite values).

    Returns
    -------
    (K, 2, 2) ndarray of float
        Segment end points.

    Examples
    --------
    >>> import numpy as np
    >>> seg = cell_axis_segments(np.array([[5.0, 5.0]]), np.array([0.25]), np.array([90.0]), np.array([16.0]))
    >>> np.round(seg, 12).tolist()
    [[[5.0, 4.0], [5.0, 6.0]]]
    """
    c = np.asarray(centroids, dtype=np.float64)
    eps, ang, a = (np.asarray(v, dtype=np.float64) for v in (elongation, axis_deg, area))
    ok = np.all(np.isfinite(c), axis=1) & np.isfinite(eps) & np.isfinite(ang) & (a > 0)
    if keep is not None:
        ok &= np.asarray(keep, bool)
    half = np.sqrt(a[ok]) * np.minimum(eps[ok], 0.5)
    t = np.radians(ang[ok])
    d = np.stack([np.cos(t), np.sin(t)], axis=1) * half[:, None]
    return np.stack([c[ok] - d, c[ok] + d], axis=1)


def _tensor_number(inf: Mapping[str, Any] | None, key: str, part: str = "value") -> float:
    try:
        return float((inf or {})[key][part])
    except (KeyError, TypeError, ValueError):
        return float("nan")


def _draw_anisotropy(ax, observables, inference, centre, radius, lw) -> list:
    """The tissue's principal axes and the inferred stretch ellipse; returns legend handles."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Ellipse

    handles = []
    obs = observables or {}
    q = complex(float(obs.get("elong_qxx", np.nan)), float(obs.get("elong_qxy", np.nan)))
    if np.isfinite(q.real) and np.isfinite(q.imag):
        t = 0.5 * np.angle(q)
        order = min(abs(q), 0.9)
        for length, angle in ((1.0 + order, t), (1.0 - order, t + np.pi / 2)):
            d = radius * length * np.array([np.cos(angle), np.sin(angle)])
            ax.plot([centre[0] - d[0], centre[0] + d[0]], [centre[1] - d[1], centre[1] + d[1]], color="deepskyblue",
                    lw=2 * lw, solid_capstyle="round", zorder=6)
        handles.append(Line2D([], [], color="deepskyblue", lw=2, label=f"principal axes (|Q| = {abs(q):.2f})"))
    e1, e2, th = (_tensor_number(inference, k) for k in ("e1", "e2", "theta_deg"))
    if np.isfinite([e1, e2, th]).all():
        style = dict(fill=False, zorder=7)
        ax.add_patch(Ellipse(centre, 2 * radius * (1 + e1), 2 * radius * (1 + e2), angle=th, ec="magenta",
                             lw=2 * lw, **style))
        for part in ("low", "high"):
            a, b = _tensor_number(inference, "e1", part), _tensor_number(inference, "e2", part)
            if np.isfinite([a, b]).all() and a > -1 and b > -1:
                ax.add_patch(Ellipse(centre, 2 * radius * (1 + a), 2 * radius * (1 + b), angle=th, ec="magenta",
                                     lw=0.8 * lw, ls="--", alpha=0.8, **style))
        lo, hi = _tensor_number(inference, "theta_deg", "low"), _tensor_number(inference, "theta_deg", "high")
        if np.isfinite([lo, hi]).all() and hi - lo < 179.0:
            for ang in (lo, hi):
                d = radius * (1 + e1) * 1.15 * np.array([np.cos(np.radians(ang)), np.sin(np.radians(ang))])
                ax.plot([centre[0] - d[0], centre[0] + d[0]], [centre[1] - d[1], centre[1] + d[1]], color="magenta",
                        lw=0.8 * lw, ls=":", zorder=7)
        handles.append(Line2D([], [], color="magenta", lw=2,
                              label="inferred stretch ellipse (90 %: dashed)"))
    return handles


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
    style: str = "outline",
    used: np.ndarray | None = None,
    cell_ids: np.ndarray | None = None,
    cell_elongation: tuple[np.ndarray, np.ndarray] | None = None,
    anisotropy: bool = True,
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
    style : {"outline", "fill"}, default "outline"
        Cells outlined in their shape-index colour (the stain stays visible), or filled.
    used : (C,) ndarray of bool, optional
        The cells in the statistics (``cells["used"]``); default: not border, finite ``p``.
    cell_ids : (C,) array_like, optional
        Written at each complete cell's centroid (e.g. the ``label`` column).
    cell_elongation : ((C,) ndarray, (C,) ndarray), optional
        Every cell's elongation ε and axis in degrees (the cell table's ``elongation``,
        ``elongation_axis_deg``); computed from the network if omitted.
    anisotropy : bool, default True
        Draw the cells' elongation bars, the tissue's principal axes (from the observables'
        ``elong_qxx``, ``elong_qxy``) and the inferred stretch ellipse (from the inference's ``e1``,
        ``e2``, ``theta_deg``, when present).

    Returns
    -------
    matplotlib.figure.Figure
    """
    if style not in ("outline", "fill"):
        raise ValueError(f"style must be 'outline' or 'fill', got {style!r}")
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
    inner = ~border & np.isfinite(shape_index) if used is None else np.asarray(used, bool) & np.isfinite(shape_index)
    # one image pixel is about `px_pt` points wide: lines and labels follow the image's scale
    extent = max(abs(xlim[1] - xlim[0]), abs(ylim[0] - ylim[1]), 1e-12)
    px_pt = 72.0 * width_in * 0.85 / extent
    lw = float(np.clip(1.2 * px_pt, 0.15, 1.6))
    if inner.any():
        idx = np.flatnonzero(inner)
        if style == "fill":
            pc = PolyCollection([polys[c] for c in idx], array=shape_index[inner], cmap=cmap, norm=norm, alpha=0.45,
                                edgecolors="none")
        else:
            pc = PolyCollection([polys[c] for c in idx], array=shape_index[inner], cmap=cmap, norm=norm,
                                facecolors="none", linewidths=max(lw * 1.4, 0.3))
            pc.set_facecolor("none")
        ax.add_collection(pc)
        cb = fig.colorbar(pc, ax=ax, shrink=0.8, extend="both", pad=0.01)
        cb.set_label("cell shape index p = P/√A" + ("  (outline colour)" if style == "outline" else ""))
        if cb.solids is not None:
            cb.solids.set_alpha(1)
        for v, ls in ((3.722, ":"), (3.81, "--")):
            cb.ax.axhline(v, color="k", lw=1, ls=ls)
    if (~inner).any():
        out = [polys[c] for c in np.flatnonzero(~inner)]
        if style == "fill":
            ax.add_collection(PolyCollection(out, facecolors="0.6", alpha=0.55, edgecolors="none"))
        else:
            ax.add_collection(PolyCollection(out, facecolors="none", edgecolors="0.55", linewidths=lw,
                                             linestyles="--"))
    if style == "fill":
        segs = [np.stack([p, np.roll(p, -1, axis=0)], axis=1) for p in polys]
        edges = np.concatenate(segs) if segs else np.zeros((0, 2, 2))
        ax.add_collection(LineCollection(edges, colors="k", linewidths=lw))
    # Periodic cells are drawn unwrapped, so their centroids must be taken the same way.
    centroids = _unwrapped_centroids(net) if net.periodic else net.cell_centroid()
    vor = voronoi_segments(centroids, keep=inner, box=net.box if net.periodic else None)
    ax.add_collection(LineCollection(vor, colors="tab:red", linewidths=lw * 0.8, alpha=0.8))
    ax.plot(centroids[inner, 0], centroids[inner, 1], ".", color="tab:red", ms=max(0.5, min(2.5, 2 * px_pt)))
    if cell_ids is not None:
        ids = np.asarray(cell_ids)
        typical = float(np.sqrt(np.nanmedian(np.abs(net.cell_area())))) if net.n_cells else 10.0
        size = float(np.clip(0.35 * typical * px_pt, 2.0, 9.0))
        for c in np.flatnonzero(inner):
            ax.text(centroids[c, 0], centroids[c, 1], str(ids[c]), fontsize=size, ha="center", va="center",
                    color="white", path_effects=_halo())
    extra_handles = []
    if anisotropy:
        if cell_elongation is None:
            from cvtinfer.observables.summary import cell_table

            t = cell_table(net)
            cell_elongation = (t["elongation"].to_numpy(float), t["elongation_axis_deg"].to_numpy(float))
        bars = cell_axis_segments(centroids, cell_elongation[0], cell_elongation[1], np.abs(net.cell_area()), inner)
        if len(bars):
            ax.add_collection(LineCollection(bars, colors="gold", linewidths=max(lw, 0.4), alpha=0.9, zorder=5))
            extra_handles.append(Line2D([], [], color="gold", lw=1.2, label="cell elongation axes"))
        centre = np.array([0.5 * (xlim[0] + xlim[1]), 0.5 * (ylim[0] + ylim[1])])
        extra_handles += _draw_anisotropy(ax, observables, inference, centre, 0.12 * extent, lw)
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    left_out = int((~inner).sum())
    ax.legend(
        handles=[
            Line2D([], [], color=cmap(0.6) if style == "outline" else "k", lw=1.2, label="segmented network"),
            Line2D([], [], color="tab:red", lw=1.2, label="Voronoi of centroids"),
            (Patch(facecolor="0.6", alpha=0.55, label=f"left out ({left_out} cells)") if style == "fill" else
             Line2D([], [], color="0.55", lw=1.2, ls="--", label=f"left out ({left_out} cells)")),
            *extra_handles,
        ],
        loc="upper left", bbox_to_anchor=(0, -0.01), ncol=3, frameon=False, fontsize=8,
    )
    ax.set_title(_title(title, observables, inference, int(inner.sum())), fontsize=9, loc="left",
                 color="firebrick" if _distrusted(inference) else "black")
    return fig


def _halo():
    from matplotlib import patheffects

    return [patheffects.withStroke(linewidth=1.5, foreground="black")]


def _distrusted(inf: Mapping[str, Any] | None) -> bool:
    """True when the inference carries a reason not to trust it (out of distribution, inadequate)."""
    if not inf:
        return False
    adequacy = inf.get("adequacy") if isinstance(inf.get("adequacy"), Mapping) else {}
    return inf.get("in_distribution") is False or adequacy.get("ok") is False or inf.get("confident") is False


def overlay_for_result(result: Any, *, width_in: float = 8.0, style: str = "outline", show_ids: bool | None = None):
    """The overlay of an :class:`~cvtinfer.pipeline.AnalysisResult`.

    Parameters
    ----------
    result : AnalysisResult
    width_in : float, default 8
    style : {"outline", "fill"}, default "outline"
    show_ids : bool, optional
        Write each cell's ``label`` at its centroid; default: when there are at most 300 cells.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from pathlib import Path

    from cvtinfer.io.cell_labels import cell_labels

    cells = result.cells
    n = result.network.n_cells
    cols = getattr(cells, "columns", ())
    shape_index = np.asarray(cells["shape_index"], dtype=np.float64) if "shape_index" in cols else None
    if shape_index is not None and shape_index.shape != (n,):
        shape_index = None
    used = np.asarray(cells["used"], bool) if "used" in cols and len(cells) == n else None
    elong = None
    if {"elongation", "elongation_axis_deg"} <= set(cols) and len(cells) == n:
        elong = (np.asarray(cells["elongation"], float), np.asarray(cells["elongation_axis_deg"], float))
    image = result.image if result.kind == "raw" else None
    labels = result.labels if result.kind != "skeleton" else None
    if result.kind == "skeleton" and result.image is not None:
        image = (~np.asarray(result.image, bool)).astype(np.float32)
    if show_ids is None:
        show_ids = n <= 300
    return overlay_figure(result.network, image=image, labels=labels, shape_index=shape_index,
                          observables=result.observables, inference=result.inference,
                          title=f"{Path(result.input).name}   ({result.kind})", width_in=width_in, style=style,
                          used=used, cell_ids=cell_labels(result) if show_ids else None, cell_elongation=elong)


def library_map_figure(observables: Mapping[str, Any], inference: Mapping[str, Any], table: Any, *,
                       title: str | None = None, width_in: float = 11.0):
    """The tissue on the calibration library's map, with the inferred point and its interval.

    Three panels: ⟨p⟩ against P(6) with the library's tissues coloured by ``e``; ⟨p⟩ against
    Δ_CVT coloured by ``p0_eff`` (the measured tissue as a star in both); and the library's
    (``p0_eff``, ``e``) grid with the inferred point and its 90 % intervals. Only the library
    rows measured like images (views other than ``exact``) are drawn.

    Parameters
    ----------
    observables, inference : mapping
        The analysis' dictionaries.
    table : pandas.DataFrame
        ``Library.table``.
    title : str, optional
    width_in : float, default 11

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    rows = table[table["view"] != "exact"] if "view" in table.columns else table
    fig = Figure(figsize=(width_in, width_in * 0.36), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 3)
    star = dict(marker="*", s=260, color="red", edgecolor="k", zorder=5, label="this tissue")
    for ax, (y, colour) in zip(axes[:2], (("p6", "e"), ("delta_cvt", "p0_eff"))):
        sc = ax.scatter(rows["mean_p"], rows[y], c=rows[colour], s=6, cmap="viridis", alpha=0.7, lw=0)
        fig.colorbar(sc, ax=ax, label=colour, shrink=0.85)
        x0, y0 = observables.get("mean_p"), observables.get(y)
        if x0 is not None and y0 is not None and np.isfinite([x0, y0]).all():
            ax.scatter([x0], [y0], **star)
        ax.set_xlabel("⟨p⟩")
        ax.set_ylabel({"p6": "P(6)", "delta_cvt": "Δ_CVT"}[y])
        ax.legend(loc="best", fontsize=7, frameon=False)
    ax = axes[2]
    grid = rows.drop_duplicates(["p0_eff", "e"]) if {"p0_eff", "e"} <= set(rows.columns) else rows
    ax.scatter(grid["p0_eff"], grid["e"], s=5, color="0.6", lw=0, label="library grid")
    pe, e = inference.get("p0_eff") or {}, inference.get("e") or {}
    try:
        x, y = float(pe["value"]), float(e["value"])
        xerr = [[x - float(pe["low"])], [float(pe["high"]) - x]]
        yerr = [[y - float(e["low"])], [float(e["high"]) - y]]
        ax.errorbar([x], [y], xerr=xerr, yerr=yerr, fmt="*", ms=14, color="red", mec="k", ecolor="red", capsize=4,
                    label="inferred (90 %)", zorder=5)
    except (KeyError, TypeError, ValueError):
        pass
    ax.axvline(3.81, color="k", ls="--", lw=0.8)
    ax.text(3.81, ax.get_ylim()[1], " solid | fluid", fontsize=7, va="top")
    ax.set_xlabel("p0_eff")
    ax.set_ylabel("e")
    ax.legend(loc="best", fontsize=7, frameon=False)
    head = title or ""
    if _distrusted(inference):
        head += "   — do not trust: " + str(inference.get("why_out_of_distribution") or "model check failed")
    fig.suptitle(head.strip(), fontsize=9, color="firebrick" if _distrusted(inference) else "black")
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
        adequacy = inf.get("adequacy") if isinstance(inf.get("adequacy"), Mapping) else None
        if adequacy is not None and adequacy.get("ok") is False:
            ind += f"   (model inadequate: {adequacy.get('verdict', '')})"
        elif inf.get("confident") is False:
            ind += "   (not confident)"
        lines.append(
            f"e = {_fmt(e.get('value'), 2)} [{_fmt(e.get('low'), 2)}, {_fmt(e.get('high'), 2)}]   "
            f"p0_eff = {_fmt(p0e.get('value'), 2)}   {inf.get('phase', '?')} (P(solid) = {_fmt(inf.get('p_solid'), 2)})"
            f"   scene: {inf.get('scene', '?')}{ind}"
        )
        if all(isinstance(inf.get(k), Mapping) for k in ("e1", "e2", "theta_deg")):
            th = inf["theta_deg"]
            lines.append(
                f"e1 = {_fmt(inf['e1'].get('value'), 2)} [{_fmt(inf['e1'].get('low'), 2)}, {_fmt(inf['e1'].get('high'), 2)}]   "
                f"e2 = {_fmt(inf['e2'].get('value'), 2)} [{_fmt(inf['e2'].get('low'), 2)}, {_fmt(inf['e2'].get('high'), 2)}]   "
                f"θ = {_fmt(th.get('value'), 0)}° [{_fmt(th.get('low'), 0)}, {_fmt(th.get('high'), 0)}]"
            )
    return "\n".join(lines)
