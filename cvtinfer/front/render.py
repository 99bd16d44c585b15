"""Ground truth: draw a polygon network as a synthetic junction micrograph.

:func:`render_network` turns a :class:`~cvtinfer.geometry.network.Network` (periodic or open) into

* ``image`` -- a float32 junction stain: every junction a bright line of width
  ``junction_width_px`` blurred by a Gaussian of s.d. ``blur_px``, with a per-junction
  brightness, a smooth uneven illumination and noise;
* ``labels`` -- the exact label image (cell ``k`` of the returned network is label ``k + 1``,
  0 on the junction band and outside the tissue);
* ``skeleton`` -- a one-pixel, 8-connected junction mask (cells are closed under
  4-connectivity of the background, like Tissue Analyzer or ForSys skeletons);
* ``network`` -- the exact open network drawn, in pixel coordinates, with ``border`` flags.

Conventions
-----------
Pixel ``(row, col)`` has its centre at ``(x, y) = (col, row)`` and covers
``[col - 0.5, col + 0.5] x [row - 0.5, row + 0.5]``; network ``x`` runs along columns
and ``y`` along rows, so shown with ``origin="upper"`` the image is the tissue mirrored
top to bottom (no observable changes under a mirror). A point ``(x, y)`` of the input
network maps to ``((x - x0) * scale - 0.5, (y - y0) * scale - 0.5)`` in pixels, where
``(x0, y0)`` is the lower corner of the window.

The image model, at pixel centre ``r``::

    I(r) = L(r) * (background + A * S(r)) + noise,     A = 1 - background
    S(r) = max_j  b_j * g(d_j(r)) / g(0)

where ``d_j`` is the distance to junction ``j``, ``g`` the box profile of width ``w``
blurred by a Gaussian of s.d. ``s`` (``g(d) = [erf((w/2 - d)/(s sqrt2)) + erf((w/2 + d)/(s sqrt2))]/2``),
``b_j`` a lognormal brightness of mean 1 and coefficient of variation ``intensity_cv``,
``L`` a smooth illumination field ``1 + illumination * u`` with ``max |u| = 1`` built from
three random plane waves of at most one period per image side. The signal-to-noise ratio
is ``snr = A / sigma_noise``: the height of an average junction's peak above the background,
at mean illumination, over the noise s.d. With ``noise="poisson"`` the noise s.d. scales as
``sqrt(I_clean / (background + A))`` (shot-noise-like; equal to ``A / snr`` on a junction peak).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from cvtinfer.errors import InputError
from cvtinfer.geometry.network import Network

__all__ = ["Rendered", "render_network", "voronoi_network"]


@dataclass(frozen=True)
class Rendered:
    """A rendered network: image, exact labels, skeleton and the network drawn.

    Attributes
    ----------
    image : (H, W) ndarray of float32
        Synthetic junction stain, background near ``background``, junction peaks near 1
        (not clipped: noise may leave [0, 1]).
    labels : (H, W) ndarray of int32
        Exact label image: pixel centres inside cell ``k`` of :attr:`network` carry ``k + 1``;
        pixels within ``max(junction_width_px, 1) / 2`` of a junction, and pixels outside the
        tissue, carry 0.
    skeleton : (H, W) ndarray of bool
        One-pixel, 8-connected rasterisation of every junction in view.
    network : Network
        The open network drawn, in pixel coordinates (x = col, y = row), one cell per label,
        ``border`` set for cells cut by the image edge or touching background.
    scale : float
        Pixels per unit length of the input network.
    meta : dict
        The rendering parameters, the window and the input network's metadata.
    """

    image: np.ndarray
    labels: np.ndarray
    skeleton: np.ndarray
    network: Network
    scale: float
    meta: dict = field(default_factory=dict)


def _check_positive(name: str, value: float, *, allow_zero: bool = False) -> float:
    value = float(value)
    ok = value >= 0 if allow_zero else value > 0
    if not (math.isfinite(value) and ok):
        raise ValueError(f"{name} must be a finite number {'>= 0' if allow_zero else '> 0'}, got {value!r}")
    return value


def _window(net: Network, window: Sequence[float] | None) -> tuple[float, float, float, float]:
    if window is None:
        if net.periodic:
            return 0.0, 0.0, float(net.box[0]), float(net.box[1])
        lo, hi = net.vertices.min(axis=0), net.vertices.max(axis=0)
        return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])
    w = np.asarray(window, dtype=np.float64).reshape(-1)
    if w.shape != (4,) or not np.all(np.isfinite(w)) or w[2] <= w[0] or w[3] <= w[1]:
        raise ValueError(f"window must be (x0, y0, x1, y1) with x1 > x0 and y1 > y0, got {np.asarray(window).tolist()}")
    return tuple(float(v) for v in w)  # type: ignore[return-value]


def _unwrapped_entries(net: Network) -> np.ndarray:
    """(M, 2) coordinates of every cell entry, each cell unwrapped from its first vertex."""
    d = net.edge_vectors
    csum = np.cumsum(d, axis=0)
    before = np.concatenate([np.zeros((1, 2)), csum[:-1]])  # sum of vectors before each entry
    start = net.cell_offsets[:-1]
    base = np.repeat(before[start], net.cell_sides, axis=0)
    first = np.repeat(net.vertices[net.cell_vertices[start]], net.cell_sides, axis=0)
    return first + before - base


def _place_copies(net: Network, win: tuple[float, float, float, float], pad: float):
    """Every (cell, periodic image) whose bounding box meets the padded window.

    Returns the copies' coordinates (M', 2) in network units, their new cell_vertices /
    cell_offsets over merged vertices, the source cell of every copy and the new vertex
    positions.
    """
    pos = _unwrapped_entries(net)
    cell = net.cell_of_entry
    nc = net.n_cells
    lo = np.full((nc, 2), np.inf)
    hi = np.full((nc, 2), -np.inf)
    np.minimum.at(lo, cell, pos)
    np.maximum.at(hi, cell, pos)
    x0, y0, x1, y1 = win[0] - pad, win[1] - pad, win[2] + pad, win[3] + pad
    if net.periodic:
        lx, ly = net.box
        kx = range(int(math.floor((x0 - hi[:, 0].max()) / lx)), int(math.ceil((x1 - lo[:, 0].min()) / lx)) + 1)
        ky = range(int(math.floor((y0 - hi[:, 1].max()) / ly)), int(math.ceil((y1 - lo[:, 1].min()) / ly)) + 1)
        shifts = [(i, j) for i in kx for j in ky]
    else:
        shifts = [(0, 0)]
    box = np.asarray(net.box if net.periodic else (1.0, 1.0))
    copy_cells, copy_shift = [], []
    for i, j in shifts:
        s = np.array([i, j]) * box
        meet = (hi[:, 0] + s[0] >= x0) & (lo[:, 0] + s[0] <= x1) & (hi[:, 1] + s[1] >= y0) & (lo[:, 1] + s[1] <= y1)
        idx = np.flatnonzero(meet)
        copy_cells.append(idx)
        copy_shift.append(np.repeat(s[None, :], idx.size, axis=0))
    copy_cells = np.concatenate(copy_cells)
    copy_shift = np.concatenate(copy_shift) if copy_cells.size else np.zeros((0, 2))
    order = np.argsort(copy_cells, kind="stable")  # deterministic: by source cell, then shift
    copy_cells, copy_shift = copy_cells[order], copy_shift[order]

    sides = net.cell_sides[copy_cells]
    offsets = np.concatenate([[0], np.cumsum(sides)]).astype(np.int64)
    entry = np.concatenate([np.arange(net.cell_offsets[c], net.cell_offsets[c + 1]) for c in copy_cells]) if copy_cells.size else np.zeros(0, np.int64)
    xy = pos[entry] + np.repeat(copy_shift, sides, axis=0)
    vid = net.cell_vertices[entry]
    # A vertex of a copy is (original vertex, periodic image): exact identity, no tolerance.
    k = np.rint((xy - net.vertices[vid]) / box).astype(np.int64)
    kmin = k.min(axis=0) if k.size else np.zeros(2, np.int64)
    span = (k.max(axis=0) - kmin + 1) if k.size else np.ones(2, np.int64)
    key = (vid * span[0] + (k[:, 0] - kmin[0])) * span[1] + (k[:, 1] - kmin[1])
    _, first, inverse = np.unique(key, return_index=True, return_inverse=True)
    return xy, inverse.astype(np.int64), offsets, copy_cells, xy[first]


def _illumination(shape: tuple[int, int], amplitude: float, rng: np.random.Generator) -> np.ndarray:
    h, w = shape
    if amplitude == 0:
        return np.ones(shape)
    rows = np.arange(h) / max(h, 1)
    cols = np.arange(w) / max(w, 1)
    u = np.zeros(shape)
    for _ in range(3):
        fy, fx = rng.uniform(-1.0, 1.0, size=2)
        a, phase = rng.standard_normal(), rng.uniform(0, 2 * np.pi)
        # a cos(kx x + ky y + phase), as two outer products (separable, cheap)
        cy, sy = np.cos(2 * np.pi * fy * rows + phase), np.sin(2 * np.pi * fy * rows + phase)
        cx, sx = np.cos(2 * np.pi * fx * cols), np.sin(2 * np.pi * fx * cols)
        u += a * (np.outer(cy, cx) - np.outer(sy, sx))
    u -= u.mean()
    m = np.abs(u).max()
    return 1.0 + amplitude * (u / m if m > 0 else u)


def render_network(
    net: Network,
    *,
    cell_diameter_px: float = 24.0,
    junction_width_px: float = 1.5,
    blur_px: float = 1.0,
    intensity_cv: float = 0.25,
    illumination: float = 0.3,
    snr: float | None = 10.0,
    background: float = 0.1,
    noise: str = "gaussian",
    seed: int | np.random.Generator = 0,
    window: Sequence[float] | None = None,
) -> Rendered:
    """Render a network as a synthetic junction micrograph with its exact labels and skeleton.

    Parameters
    ----------
    net : Network
        Periodic networks are drawn as a seamless crop of their tiling (cells near the
        window edges appear as their periodic images); open networks as they are.
    cell_diameter_px : float, default 24
        Equivalent diameter ``2 sqrt(mean area / pi)`` of a cell, in pixels; fixes the scale.
    junction_width_px : float, default 1.5
        Width of a junction line before blur (and of the zero band of ``labels``, at least 1).
    blur_px : float, default 1.0
        Gaussian blur s.d. in pixels (optical point-spread function); > 0.
    intensity_cv : float, default 0.25
        Coefficient of variation of the lognormal per-junction brightness (0: all equal).
    illumination : float, default 0.3
        Amplitude of the smooth illumination field, ``0 <= illumination < 1``.
    snr : float or None, default 10
        ``(junction peak - background) / noise s.d.``; ``None`` or ``inf`` for no noise.
    background : float, default 0.1
        Intensity between junctions, ``0 <= background < 1``; junction peaks sit at 1.
    noise : {"gaussian", "poisson"}, default "gaussian"
        Constant noise s.d., or one growing as the square root of the clean intensity.
    seed : int or numpy.random.Generator, default 0
        Randomness of brightness, illumination and noise; the same seed gives the same image.
    window : (x0, y0, x1, y1), optional
        Region of the input network to draw, in its own units. Defaults to the periodic box,
        or to the bounding box of an open network's vertices.

    Returns
    -------
    Rendered

    Raises
    ------
    ValueError
        If a parameter is out of range or the window holds no cell.

    Examples
    --------
    >>> from cvtinfer.front.render import render_network, voronoi_network
    >>> r = render_network(voronoi_network(64, seed=1, lloyd=5), cell_diameter_px=16, seed=2)
    >>> r.image.dtype.name, int(r.labels.max()) == r.network.n_cells
    ('float32', True)
    """
    if not isinstance(net, Network):
        raise TypeError(f"net must be a cvtinfer.Network, got {type(net).__name__}")
    cell_diameter_px = _check_positive("cell_diameter_px", cell_diameter_px)
    junction_width_px = _check_positive("junction_width_px", junction_width_px)
    blur_px = _check_positive("blur_px", blur_px)
    intensity_cv = _check_positive("intensity_cv", intensity_cv, allow_zero=True)
    illumination = _check_positive("illumination", illumination, allow_zero=True)
    background = _check_positive("background", background, allow_zero=True)
    if illumination >= 1:
        raise ValueError(f"illumination must be < 1 (it is a relative amplitude), got {illumination}")
    if background >= 1:
        raise ValueError(f"background must be < 1 (junction peaks sit at 1), got {background}")
    if snr is not None and not (float(snr) > 0):
        raise ValueError(f"snr must be > 0 (or None for no noise), got {snr!r}")
    if noise not in ("gaussian", "poisson"):
        raise ValueError(f"noise must be 'gaussian' or 'poisson', got {noise!r}")
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)

    from cvtinfer.front import _render_kernels as K

    area = net.cell_area()
    mean_area = float(np.mean(area))
    if not mean_area > 0:
        raise InputError(f"cannot render a network whose mean cell area is {mean_area}")
    scale = cell_diameter_px / (2.0 * math.sqrt(mean_area / math.pi))
    win = _window(net, window)
    width = max(1, int(round((win[2] - win[0]) * scale)))
    height = max(1, int(round((win[3] - win[1]) * scale)))
    reach = 0.5 * junction_width_px + 3.5 * blur_px + 0.5  # g < 3e-4 g(0) beyond
    label_half = 0.5 * max(junction_width_px, 1.0)
    reach = max(reach, label_half + 1.0)

    xy, cv, offsets, src, verts = _place_copies(net, win, (reach + 1.0) / scale)
    if src.size == 0:
        raise ValueError(f"window {list(win)} holds no cell of the network")
    origin = np.array([win[0], win[1]])
    to_px = lambda p: (p - origin) * scale - 0.5  # noqa: E731
    verts_px = to_px(verts)
    cand = Network(verts_px, cv, offsets)

    # Junctions: every distinct edge of every copy in view, each with its own brightness.
    ev = cand.edge_vertices
    segments = np.ascontiguousarray(np.concatenate([verts_px[ev[:, 0]], verts_px[ev[:, 1]]], axis=1))
    if intensity_cv > 0:
        s2 = math.log1p(intensity_cv**2)
        brightness = rng.lognormal(-0.5 * s2, math.sqrt(s2), size=len(ev))
    else:
        brightness = np.ones(len(ev))
    dist, signal = K.junction_field(
        np.array([height, width], np.int64), segments, brightness, junction_width_px, blur_px, reach
    )

    # Exact labels: pixel centres inside each copy, minus the junction band.
    labels = np.zeros((height, width), np.int32)
    K.fill_polygons(labels, np.ascontiguousarray(verts_px[cv]), offsets, np.arange(1, src.size + 1, dtype=np.int32))
    labels[dist <= label_half] = 0
    present = np.bincount(labels.ravel(), minlength=src.size + 1)[1:] > 0
    keep = np.flatnonzero(present)
    if keep.size == 0:
        raise ValueError(f"no cell is visible in window {list(win)} at {cell_diameter_px} px per cell")
    lut = np.zeros(src.size + 1, np.int32)
    lut[keep + 1] = np.arange(1, keep.size + 1, dtype=np.int32)
    labels = lut[labels]

    # The network drawn: the visible copies, with vertices renumbered.
    entries = np.concatenate([np.arange(offsets[c], offsets[c + 1]) for c in keep])
    used, new_cv = np.unique(cv[entries], return_inverse=True)
    new_off = np.concatenate([[0], np.cumsum(np.diff(offsets)[keep])]).astype(np.int64)
    vxy = verts_px[used]
    out = np.zeros(len(used), bool)
    out |= (vxy[:, 0] < -0.5 - 1e-9) | (vxy[:, 0] > width - 0.5 + 1e-9)
    out |= (vxy[:, 1] < -0.5 - 1e-9) | (vxy[:, 1] > height - 0.5 + 1e-9)
    border = np.zeros(keep.size, bool)
    np.logical_or.at(border, np.repeat(np.arange(keep.size), np.diff(new_off)), out[new_cv])
    edge_px = np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]])
    border[np.unique(edge_px[edge_px > 0]) - 1] = True
    if net.border.any():
        border |= net.border[src[keep]]
    meta = {
        "renderer": "cvtinfer.front.render",
        "scale": scale,
        "window": list(win),
        "cell_diameter_px": cell_diameter_px,
        "junction_width_px": junction_width_px,
        "blur_px": blur_px,
        "intensity_cv": intensity_cv,
        "illumination": illumination,
        "snr": None if snr is None or not math.isfinite(float(snr)) else float(snr),
        "background": background,
        "noise": noise,
        "seed": seed if isinstance(seed, (int, np.integer)) else None,
        "pixel_centres": "integer (x = col, y = row)",
        "source_cell": src[keep].tolist(),
        "source": dict(net.meta),
    }
    drawn = Network(vxy, new_cv.astype(np.int64), new_off, meta=meta)
    free = drawn.edge_cells[:, 1] < 0
    if free.any():
        border[np.unique(drawn.edge_cells[free, 0])] = True
    drawn = drawn.with_border(border)

    # Image: illumination x (background + amplitude x signal) + noise.
    amplitude = 1.0 - background
    clean = _illumination((height, width), illumination, rng) * (background + amplitude * signal)
    if snr is None or not math.isfinite(float(snr)):
        image = clean
    else:
        sd = amplitude / float(snr)
        z = rng.standard_normal((height, width))
        if noise == "poisson":
            image = clean + sd * np.sqrt(np.maximum(clean, 0) / (background + amplitude)) * z
        else:
            image = clean + sd * z

    skeleton = _skeleton((height, width), segments)
    return Rendered(
        image=image.astype(np.float32),
        labels=labels,
        skeleton=skeleton,
        network=drawn,
        scale=scale,
        meta={k: v for k, v in meta.items() if k != "source_cell"},
    )


def _skeleton(shape: tuple[int, int], segments: np.ndarray) -> np.ndarray:
    """One-pixel, 8-connected lines through every segment (sub-pixel endpoints)."""
    import cv2

    canvas = np.zeros(shape, np.uint8)
    if len(segments):
        pts = np.rint(segments * 16.0).astype(np.int32).reshape(-1, 2, 2)
        # Keep coordinates in a range cv2 accepts; segments far outside are clipped anyway.
        np.clip(pts, -(1 << 26), 1 << 26, out=pts)
        cv2.polylines(canvas, list(pts), False, 1, thickness=1, lineType=cv2.LINE_8, shift=4)
    return canvas.astype(bool)


def voronoi_network(
    n_cells: int,
    *,
    seed: int | np.random.Generator = 0,
    lloyd: int = 0,
    aspect: float = 1.0,
) -> Network:
    """A periodic Voronoi tessellation of random points (unit mean cell area).

    A stand-in tissue for tests and benchmarks: ``lloyd`` steps of Lloyd's algorithm move
    the seeds towards their cells' centroids, so ``lloyd=0`` is a Poisson-Voronoi tiling
    and large ``lloyd`` approaches a centroidal Voronoi tessellation.

    Parameters
    ----------
    n_cells : int
        Number of cells (>= 4).
    seed : int or numpy.random.Generator, default 0
        Seed points' randomness.
    lloyd : int, default 0
        Lloyd iterations.
    aspect : float, default 1
        Box aspect ratio Lx / Ly (the box area is ``n_cells``).

    Returns
    -------
    Network
        Periodic network in a box of area ``n_cells``.

    Examples
    --------
    >>> net = voronoi_network(50, seed=3, lloyd=10)
    >>> net.n_cells, round(float(net.cell_area().sum()), 9)
    (50, 50.0)
    """
    from scipy.spatial import Voronoi

    n_cells = int(n_cells)
    if n_cells < 4:
        raise ValueError(f"n_cells must be at least 4, got {n_cells}")
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    ly = math.sqrt(n_cells / aspect)
    box = np.array([aspect * ly, ly])
    pts = rng.uniform(0, 1, size=(n_cells, 2)) * box
    shifts = np.array([(i, j) for i in (-1, 0, 1) for j in (-1, 0, 1)], float) * box
    for it in range(int(lloyd) + 1):
        tiled = (pts[None, :, :] + shifts[:, None, :]).reshape(-1, 2)
        vor = Voronoi(tiled)
        polys = []
        centre = 4 * n_cells  # shifts[4] == (0, 0)
        for i in range(n_cells):
            region = vor.regions[vor.point_region[centre + i]]
            polys.append(vor.vertices[region])
        if it == int(lloyd):
            break
        pts = np.mod([_polygon_centroid(p) for p in polys], box)
    return Network.from_polygons(polys, box=box, tol=1e-7, meta={"tissue": "voronoi", "lloyd": int(lloyd)})


def _polygon_centroid(p: np.ndarray) -> np.ndarray:
    x, y = p[:, 0], p[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    a = cross.sum() / 2
    return np.array([((x + xn) * cross).sum(), ((y + yn) * cross).sum()]) / (6 * a)
