"""Vertex positions from the image: each tricellular junction fitted as the meeting point of blurred lines.

:func:`cvtinfer.front.labels.network_from_labels` places vertices from the label image alone
(lines fitted to the boundary points of every edge, intersected). Where the raw micrograph is at
hand, :func:`refine_vertices` moves every vertex to where the image says the junctions meet:
around the vertex, within a radius that stays clear of the neighbouring vertices, the image is
modelled as ``b + a exp(-d² / (2 s²))`` with ``d`` the distance to the nearest of the straight
segments joining the vertex to its neighbours, and the vertex, the profile width ``s``, the
amplitude ``a`` and the background ``b`` are fitted by least squares. Only pixels near the
vertex enter, so curved junctions are followed where they meet, and the blur that rounds the
watershed boundaries near a vertex is part of the model instead of a bias.

On rendered near-CVT tissues of 20 px cells this halves the vertex error of the label-only
placement and most of the excess Δ_CVT it leaves (``benchmarks/results/segmentation/``).

Examples
--------
>>> from cvtinfer.front.render import render_network, voronoi_network
>>> from cvtinfer.front.segmentation import segment_raw
>>> from cvtinfer.front.labels import network_from_labels
>>> r = render_network(voronoi_network(64, seed=1, lloyd=20), cell_diameter_px=24, seed=0)
>>> labels, info = segment_raw(r.image, cell_diameter=24)
>>> net = refine_vertices(network_from_labels(labels, vertex_exclusion=info["vertex_exclusion"]), r.image,
...                       line_sigma=info["ridge_sigma"])
>>> net.meta["vertex_fit"]["fitted"] > net.n_vertices // 2  # vertices of three or more edges
True
"""

from __future__ import annotations

from typing import Any

import numpy as np

from cvtinfer.errors import InputError
from cvtinfer.geometry.network import Network

__all__ = ["refine_vertices"]


def refine_vertices(net: Network, image: Any, *, line_sigma: float = 1.5, radius: float | None = None,
                    max_shift: float = 2.0, n_iter: int = 3,
                    angle_sd: float = 0.1) -> Network:
    """Move every vertex of an image network to the meeting point of its junctions in ``image``.

    Parameters
    ----------
    net : Network
        Open network in the pixel coordinates of ``image`` (x = column, y = row), e.g. from
        :func:`cvtinfer.front.labels.network_from_labels`. Its topology is kept.
    image : (H, W) array_like of float
        The raw micrograph the network was segmented from (bright junctions; any offset,
        scale or smooth illumination).
    line_sigma : float, default 1.5
        Starting s.d. (px) of the junction profile; ``info["ridge_sigma"]`` of
        :func:`cvtinfer.front.segmentation.segment_raw`. The fit adjusts it per vertex.
    radius : float, optional
        Largest fitting radius (px). Default ``2 line_sigma + 1.5``. Every vertex also stays
        within ``0.6 L + 1`` of itself, ``L`` its shortest edge, so that the junctions of its
        neighbours (which the model leaves out) stay out of the fit.
    max_shift : float, default 2
        A fit that would move a vertex farther than this (px) is rejected (the vertex stays).
    n_iter : int, default 3
        Gauss-Newton iterations per vertex.

    Returns
    -------
    Network
        The same cells with refined vertices; ``meta["vertex_fit"]`` records the number of
        vertices fitted and the parameters.

    Raises
    ------
    InputError
        ``image`` is not 2-D, has non-finite values, or its shape does not contain the network.
    """
    img = np.asarray(image, dtype=np.float64)
    if img.ndim != 2:
        raise InputError(f"image must be 2-D, got shape {img.shape}")
    if not np.all(np.isfinite(img)):
        raise InputError("image has non-finite values (NaN or inf)")
    shape = net.meta.get("image_shape")
    if shape is not None and tuple(shape) != img.shape:
        raise InputError(f"image is {img.shape[0]}x{img.shape[1]} px but the network was built from a "
                         f"{shape[0]}x{shape[1]} image")
    for name, value in (("line_sigma", line_sigma), ("max_shift", max_shift)):
        if not (np.isfinite(value) and value > 0):
            raise InputError(f"{name} must be a positive number of pixels, got {value!r}")
    if net.periodic:
        raise InputError("refine_vertices works on image networks (open, in pixels), not periodic ones")
    cap = 2.0 * float(line_sigma) + 1.5 if radius is None else float(radius)
    nbr_off, nbr, shortest = _neighbours(net)
    rad = np.minimum(cap, 0.6 * shortest + 1.0)
    from cvtinfer.front._order import percentile
    from cvtinfer.front._vertex_kernels import fit_vertices

    # a contiguous, scale-free copy: the fit's damping and tolerances assume intensities of order 1
    lo, hi = percentile(img, [1.0, 99.5])
    scaled = np.ascontiguousarray((img - lo) / (hi - lo if hi > lo else 1.0))
    out, ok = fit_vertices(scaled, np.ascontiguousarray(net.vertices, dtype=np.float64), nbr_off, nbr,
                           float(line_sigma), rad, float(max_shift), int(n_iter), float(angle_sd))
    meta = dict(net.meta)
    meta["vertex_fit"] = {"method": "image model", "fitted": int(ok.sum()), "line_sigma": float(line_sigma),
                          "radius": cap, "max_shift": float(max_shift)}
    return Network(out, net.cell_vertices, net.cell_offsets, border=net.border, meta=meta)


def _neighbours(net: Network) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """CSR neighbour lists of the vertices and the length of every vertex's shortest edge."""
    ev = net.edge_vertices
    length = net.edge_length()
    a = np.concatenate([ev[:, 0], ev[:, 1]])
    b = np.concatenate([ev[:, 1], ev[:, 0]])
    order = np.argsort(a, kind="stable")
    a, b = a[order], b[order]
    off = np.searchsorted(a, np.arange(net.n_vertices + 1)).astype(np.int64)
    shortest = np.full(net.n_vertices, np.inf)
    np.minimum.at(shortest, ev[:, 0], length)
    np.minimum.at(shortest, ev[:, 1], length)
    return off, np.ascontiguousarray(b, dtype=np.int64), shortest
