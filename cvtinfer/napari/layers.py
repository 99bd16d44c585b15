"""An analysis as napari layer data: labels, the junction network, per-cell features, the inference.

No napari import here: the functions return napari's *layer data tuples*
``(data, kwargs, layer_type)``, which a reader or a widget hands to napari as they are.
Coordinates are napari's (row, column), i.e. (y, x) of the network.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

__all__ = ["cell_features", "cell_elongation", "result_layers", "network_layers", "inference_text"]

#: Colour range of the shape index (as the overlay's).
P_RANGE = (3.5, 4.6)


def cell_elongation(net: Any) -> np.ndarray:
    """Aspect ratio ``sqrt(λ_max / λ_min)`` of every cell's second-moment (inertia) tensor.

    1 for a regular polygon, larger for elongated cells; NaN for degenerate cells.

    Parameters
    ----------
    net : Network (open; periodic networks are unwrapped cell by cell)

    Returns
    -------
    (C,) ndarray of float

    Examples
    --------
    >>> from cvtinfer.geometry.network import Network
    >>> rect = Network(np.array([[0, 0], [4, 0], [4, 1], [0, 1]], float), np.arange(4), np.array([0, 4]))
    >>> float(np.round(cell_elongation(rect)[0], 6))
    4.0
    """
    out = np.full(net.n_cells, np.nan)
    for c in range(net.n_cells):
        p = net.cell_coordinates(c)
        x, y = p[:, 0] - p[:, 0].mean(), p[:, 1] - p[:, 1].mean()
        xn, yn = np.roll(x, -1), np.roll(y, -1)
        cr = x * yn - xn * y
        a = cr.sum() / 2
        if not a > 0:
            continue
        cx, cy = ((x + xn) * cr).sum() / (6 * a), ((y + yn) * cr).sum() / (6 * a)
        ixx = (cr * (y * y + y * yn + yn * yn)).sum() / 12 - a * cy * cy
        iyy = (cr * (x * x + x * xn + xn * xn)).sum() / 12 - a * cx * cx
        ixy = (cr * (x * yn + 2 * x * y + 2 * xn * yn + xn * y)).sum() / 24 - a * cx * cy
        lam = np.linalg.eigvalsh(np.array([[ixx, ixy], [ixy, iyy]]))
        if lam[0] > 0:
            out[c] = float(np.sqrt(lam[1] / lam[0]))
    return out


def cell_features(result: Any) -> Any:
    """Per-cell features for napari layers: ``label, p, n_sides, elongation, area, border, used``."""
    import pandas as pd

    from cvtinfer.io.cell_labels import cell_labels

    cells = result.cells
    return pd.DataFrame({
        "label": cell_labels(result),
        "p": cells["shape_index"].to_numpy(float),
        "n_sides": cells["n_sides"].to_numpy(int),
        "elongation": cell_elongation(result.network),
        "area": cells["area"].to_numpy(float),
        "border": cells["border"].to_numpy(bool),
        "used": cells["used"].to_numpy(bool) if "used" in cells else ~cells["border"].to_numpy(bool),
    })


def network_layers(net: Any, features: Any = None, *, name: str = "cells") -> list[tuple]:
    """The network as two Shapes layers: cell polygons (features, coloured by ``p``) and junctions."""
    polys = [net.cell_coordinates(c)[:, ::-1] for c in range(net.n_cells)]  # (x, y) -> (row, col)
    ev = net.edge_vertices
    lines = np.stack([net.vertices[ev[:, 0]][:, ::-1], net.vertices[ev[:, 1]][:, ::-1]], axis=1)
    size = float(np.sqrt(np.nanmedian(np.abs(net.cell_area())))) if net.n_cells else 10.0
    cell_kw: dict[str, Any] = {"name": f"{name} (p)", "shape_type": "polygon", "edge_width": max(0.5, size / 25),
                               "opacity": 0.6, "blending": "translucent"}
    if features is not None:
        cell_kw.update(features=features, face_color="p", face_colormap="viridis",
                       face_contrast_limits=P_RANGE, edge_color="border",
                       edge_color_cycle=["transparent", "gray"])
    junction_kw = {"name": f"{name}: junction network", "shape_type": "line", "edge_color": "yellow",
                   "edge_width": max(0.3, size / 30), "blending": "additive"}
    return [(polys, cell_kw, "shapes"), (list(lines), junction_kw, "shapes")]


def inference_text(result: Any) -> str:
    """The observables and inference in a few lines (for napari's text overlay)."""
    obs, inf = result.observables or {}, result.inference or {}

    def f(v, nd=3):
        try:
            return f"{float(v):.{nd}f}"
        except (TypeError, ValueError):
            return "–"

    lines = [f"{obs.get('n_cells', '?')} cells  <p> = {f(obs.get('mean_p'))}  P(6) = {f(obs.get('p6'))}  "
             f"Δ_CVT = {f(obs.get('delta_cvt'), 4)}"]
    if inf:
        def q(key):
            v = inf.get(key) or {}
            return f"{key} = {f(v.get('value'), 2)} [{f(v.get('low'), 2)}, {f(v.get('high'), 2)}]"

        lines.append(f"{q('e')}   {q('p0_eff')}   {inf.get('phase', '?')} (P(solid) = {f(inf.get('p_solid'), 2)})")
        if inf.get("in_distribution") is False:
            lines.append("OUT OF DISTRIBUTION: " + str(inf.get("why_out_of_distribution") or "do not trust"))
        adequacy = inf.get("adequacy") if isinstance(inf.get("adequacy"), Mapping) else None
        if adequacy is not None and adequacy.get("ok") is False:
            lines.append("model inadequate: " + str(adequacy.get("verdict", "")))
        ident = inf.get("identifiable") if isinstance(inf.get("identifiable"), Mapping) else {}
        missing = [k for k in ("e", "p0", "p0_eff", "phase") if ident.get(k) is False]
        if missing:
            lines.append("not identified: " + ", ".join(missing))
    return "\n".join(lines)


def result_layers(result: Any, *, name: str | None = None) -> list[tuple]:
    """Every layer of an analysis: the label image (features attached), the cell polygons
    coloured by ``p`` (switch to ``n_sides`` or ``elongation`` in napari's layer controls) and the
    junction network.

    Returns
    -------
    list of (data, kwargs, layer_type)
    """
    from cvtinfer.io.cell_labels import label_image

    name = name or result.stem
    feats = cell_features(result)
    layers: list[tuple] = []
    lab = label_image(result, feats["label"].to_numpy())
    if lab is not None:
        lab_features = feats.rename(columns={"label": "index"})
        layers.append((lab, {"name": f"{name} labels", "features": lab_features, "opacity": 0.35,
                             "metadata": {"cvtinfer": result.to_dict()}}, "labels"))
    layers += network_layers(result.network, feats, name=name)
    return layers
