"""Ground truth: draw a polygon network as a synthetic junction micrograph.

:func:`render_network` turns a :class:`~cvtinfer.geometry.network.Network` (periodic or open) into

* ``image`` -- a float32 junction stain: every junction a bright line of width
  ``junction_width_px`` blurred by a Gaussian of s.d. ``blur_px``, with a per-junction
  brightness, a smooth uneven illumination and noise; optionally the nuisances of real
  micrographs (curved junctions, uneven stain along junctions, bright tricellular junctions,
  cytoplasm and nuclei, a camera offset, an anisotropic point-spread function);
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

    I(r) = offset + L(r) * (background + A * S(r)) + noise,     A = 1 - background
    S(r) = T(r) * max_j  b_j * g(d_j(r)) / g(0)  +  V(r) + C(r)

where ``d_j`` is the distance to junction ``j`` (a straight segment between its vertices, or
a curve through them with ``junction_curvature`` / ``junction_angle_relax``), ``g`` the box
profile of width ``w`` blurred by a Gaussian of s.d. ``s``
(``g(d) = [erf((w/2 - d)/(s sqrt2)) + erf((w/2 + d)/(s sqrt2))]/2``; with an anisotropic
point-spread function ``s`` is its s.d. along the junction's normal), ``b_j`` a lognormal
brightness of mean 1 and coefficient of variation ``intensity_cv``, ``T`` a smooth lognormal
texture of mean 1 (``junction_texture``), ``V`` Gaussian spots on the vertices
(``vertex_brightness``), ``C`` the blurred cytoplasm and nuclei (``cytoplasm``, ``nuclei``),
and ``L`` a smooth illumination field ``1 + illumination * u`` with ``max |u| = 1`` built from
three random plane waves of at most one period per image side. The signal-to-noise ratio
is ``snr = A / sigma_noise``: the height of an average junction's peak above the background,
at mean illumination, over the noise s.d. With ``noise="poisson"`` the noise s.d. scales as
``sqrt(I_clean / (background + A))`` (shot-noise-like; equal to ``A / snr`` on a junction peak;
``I_clean`` without the offset, which carries no shot noise).

Every nuisance defaults to off, and with all of them off the output is what it was before they
existed, bit for bit (same seed, same image). They draw their random numbers from a child of the
seed's generator (``Generator.spawn``), so switching one on leaves the junction brightness,
illumination and noise draws as they were.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple, Sequence

import numpy as np

from cvtinfer.errors import InputError
from cvtinfer.geometry.network import Network

__all__ = ["Rendered", "render_network", "voronoi_network", "NUISANCES"]

#: The nuisance options of :func:`render_network` and the value that switches each off.
NUISANCES = {
    "junction_curvature": 0.0,
    "junction_angle_relax": 0.0,
    "junction_texture": 0.0,
    "vertex_brightness": 0.0,
    "cytoplasm": 0.0,
    "nuclei": 0.0,
    "offset": 0.0,
    "psf_anisotropy": 0.0,
}


@dataclass(frozen=True)
class Rendered:
    """A rendered network: image, exact labels, skeleton and the network drawn.

    Attributes
    ----------
    image : (H, W) ndarray of float32
        Synthetic junction stain, background near ``offset + background``, junction peaks near
        ``offset + 1`` (not clipped: noise may leave [0, 1]).
    labels : (H, W) ndarray of int32
        Exact label image: pixel centres inside cell ``k`` of :attr:`network` carry ``k + 1``;
        pixels within ``max(junction_width_px, 1) / 2`` of a junction, and pixels outside the
        tissue, carry 0. With curved junctions the cells are bounded by the curves drawn.
    skeleton : (H, W) ndarray of bool
        One-pixel, 8-connected rasterisation of every junction in view (curved ones as drawn).
    network : Network
        The open network drawn, in pixel coordinates (x = col, y = row), one cell per label,
        ``border`` set for cells cut by the image edge or touching background. Its edges are
        the straight segments between the vertices (the vertex model's polygons), also when
        the junctions were drawn curved.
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


class _Imaging(NamedTuple):
    """Validated rendering parameters (see :func:`render_network`)."""

    cell_diameter_px: float
    junction_width_px: float
    blur_px: float
    intensity_cv: float
    illumination: float
    snr: float | None
    background: float
    noise: str
    junction_curvature: float
    junction_angle_relax: float
    junction_texture: float
    junction_texture_px: float
    vertex_brightness: float
    cytoplasm: float
    cytoplasm_cv: float
    nuclei: float
    nucleus_radius: float
    offset: float
    psf_anisotropy: float
    psf_angle_deg: float

    @property
    def curved(self) -> bool:
        return self.junction_curvature > 0 or self.junction_angle_relax > 0

    @property
    def nuisance(self) -> bool:
        return any(getattr(self, k) != v for k, v in NUISANCES.items())

    def psf_cov(self) -> np.ndarray:
        """(2, 2) covariance of the point-spread function in (x, y), px²."""
        major = self.blur_px * (1.0 + self.psf_anisotropy)
        t = math.radians(self.psf_angle_deg)
        u = np.array([math.cos(t), math.sin(t)])
        v = np.array([-u[1], u[0]])
        return major**2 * np.outer(u, u) + self.blur_px**2 * np.outer(v, v)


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
    cell_offsets over merged vertices, the source cell of every copy, the new vertex
    positions and the source vertex of every new vertex.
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
    return xy, inverse.astype(np.int64), offsets, copy_cells, xy[first], vid[first]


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


def _validated(kw: dict) -> _Imaging:
    """Check every rendering parameter once; the steps below trust them."""
    for name in ("cell_diameter_px", "junction_width_px", "blur_px", "junction_texture_px"):
        kw[name] = _check_positive(name, kw[name])
    for name in ("intensity_cv", "illumination", "background", "junction_curvature", "junction_angle_relax",
                 "junction_texture", "vertex_brightness", "cytoplasm", "cytoplasm_cv", "nucleus_radius",
                 "offset", "psf_anisotropy"):
        kw[name] = _check_positive(name, kw[name], allow_zero=True)
    kw["nuclei"] = float(kw["nuclei"])
    kw["psf_angle_deg"] = float(kw["psf_angle_deg"])
    for name in ("nuclei", "psf_angle_deg"):
        if not math.isfinite(kw[name]):
            raise ValueError(f"{name} must be a finite number, got {kw[name]!r}")
    if kw["illumination"] >= 1:
        raise ValueError(f"illumination must be < 1 (it is a relative amplitude), got {kw['illumination']}")
    if kw["background"] >= 1:
        raise ValueError(f"background must be < 1 (junction peaks sit at 1), got {kw['background']}")
    if kw["junction_angle_relax"] > 1:
        raise ValueError(f"junction_angle_relax must be in [0, 1] (1: junctions meet at 120 degrees), "
                         f"got {kw['junction_angle_relax']}")
    if kw["junction_curvature"] > 0.25:
        raise ValueError(f"junction_curvature must be <= 0.25 (sagitta / chord; more makes junctions cross), "
                         f"got {kw['junction_curvature']}")
    if kw["nucleus_radius"] >= 1:
        raise ValueError(f"nucleus_radius must be < 1 (a fraction of the cell radius), got {kw['nucleus_radius']}")
    if kw["nuclei"] < -kw["cytoplasm"]:
        raise ValueError(f"nuclei must be >= -cytoplasm (a dark nucleus cannot be darker than the background), "
                         f"got nuclei={kw['nuclei']}, cytoplasm={kw['cytoplasm']}")
    snr = kw["snr"]
    if snr is not None and not (float(snr) > 0):
        raise ValueError(f"snr must be > 0 (or None for no noise), got {snr!r}")
    kw["snr"] = None if snr is None or not math.isfinite(float(snr)) else float(snr)
    if kw["noise"] not in ("gaussian", "poisson"):
        raise ValueError(f"noise must be 'gaussian' or 'poisson', got {kw['noise']!r}")
    return _Imaging(**kw)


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
    junction_curvature: float = 0.0,
    junction_angle_relax: float = 0.0,
    junction_texture: float = 0.0,
    junction_texture_px: float = 3.0,
    vertex_brightness: float = 0.0,
    cytoplasm: float = 0.0,
    cytoplasm_cv: float = 0.3,
    nuclei: float = 0.0,
    nucleus_radius: float = 0.45,
    offset: float = 0.0,
    psf_anisotropy: float = 0.0,
    psf_angle_deg: float = 0.0,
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
        Randomness of brightness, illumination, noise and the nuisances; the same seed gives
        the same image.
    window : (x0, y0, x1, y1), optional
        Region of the input network to draw, in its own units. Defaults to the periodic box,
        or to the bounding box of an open network's vertices.
    junction_curvature : float, default 0 (straight junctions)
        S.d. of every junction's bow: its sagitta (largest distance from the chord) over its
        length is drawn from a normal distribution with this s.d., ``<= 0.25``. The same
        junction bows the same way in every periodic image.
    junction_angle_relax : float, default 0
        In [0, 1]: at every 3-fold vertex the junctions leave in directions pulled this far from
        their chords towards three directions 120 degrees apart (tension balance, Plateau's
        rule), so that junctions between vertices whose chords meet at other angles curve;
        1 = they meet at exactly 120 degrees. Combines with ``junction_curvature``.
    junction_texture : float, default 0
        Coefficient of variation of a smooth lognormal texture (mean 1) multiplying the junction
        signal: uneven, punctate stain along and across junctions.
    junction_texture_px : float, default 3
        Correlation length (Gaussian s.d., px) of that texture.
    vertex_brightness : float, default 0
        Extra brightness of tricellular junctions: a Gaussian spot of this peak (in units of an
        average junction's peak) on every vertex where three or more junctions meet, as wide as
        a blurred junction (variance ``junction_width_px**2 / 12`` plus the blur's).
    cytoplasm : float, default 0
        Mean cytoplasmic signal, in units of the junction amplitude, filling every cell and
        blurred by the point-spread function.
    cytoplasm_cv : float, default 0.3
        Cell-to-cell coefficient of variation (lognormal) of the cytoplasm and nucleus levels.
    nuclei : float, default 0
        Signal of a nucleus, a disk on every cell's centroid, added to the cytoplasm (units of
        the junction amplitude); negative values make nuclei darker than the cytoplasm, down to
        ``-cytoplasm``.
    nucleus_radius : float, default 0.45
        Radius of a nucleus over its cell's equivalent radius ``sqrt(area / pi)``, ``< 1``.
    offset : float, default 0
        Camera offset added to every pixel; it is not illuminated and carries no shot noise.
    psf_anisotropy : float, default 0
        Anisotropic point-spread function: its s.d. is ``blur_px * (1 + psf_anisotropy)`` along
        ``psf_angle_deg`` and ``blur_px`` across it.
    psf_angle_deg : float, default 0
        Direction of the long axis of the point-spread function, degrees from the x (column)
        axis towards y (rows).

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
    >>> real = render_network(voronoi_network(64, seed=1, lloyd=5), cell_diameter_px=16, seed=2,
    ...                       junction_angle_relax=0.8, junction_texture=0.4, vertex_brightness=0.5)
    >>> bool((real.image != r.image).any()), real.network.n_cells == r.network.n_cells
    (True, True)
    """
    if not isinstance(net, Network):
        raise TypeError(f"net must be a cvtinfer.Network, got {type(net).__name__}")
    p = _validated(dict(
        cell_diameter_px=cell_diameter_px, junction_width_px=junction_width_px, blur_px=blur_px,
        intensity_cv=intensity_cv, illumination=illumination, snr=snr, background=background, noise=noise,
        junction_curvature=junction_curvature, junction_angle_relax=junction_angle_relax,
        junction_texture=junction_texture, junction_texture_px=junction_texture_px,
        vertex_brightness=vertex_brightness, cytoplasm=cytoplasm, cytoplasm_cv=cytoplasm_cv, nuclei=nuclei,
        nucleus_radius=nucleus_radius, offset=offset, psf_anisotropy=psf_anisotropy, psf_angle_deg=psf_angle_deg))
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    # the nuisances draw from a child stream, so that the draws below stay those of the defaults
    aux = rng.spawn(1)[0] if p.nuisance else None

    scene = _layout(net, p, window)
    paths = _junction_paths(net, scene, p, aux)
    if p.intensity_cv > 0:
        s2 = math.log1p(p.intensity_cv**2)
        brightness = rng.lognormal(-0.5 * s2, math.sqrt(s2), size=scene.edges.shape[0])
    else:
        brightness = np.ones(scene.edges.shape[0])
    from cvtinfer.front import _render_kernels as K

    dist, signal = K.junction_field(np.array([scene.height, scene.width], np.int64), paths.segments,
                                    np.ascontiguousarray(brightness[paths.segment_edge]), p.junction_width_px,
                                    _segment_sigma(paths.segments, p), scene.reach)
    filled, labels, keep = _exact_labels(scene, paths, dist, p)
    drawn = _drawn_network(net, scene, labels, keep, p, seed)
    if p.nuisance:
        signal = _nuisance_signal(signal, scene, filled, keep, p, aux)
    image = _image(signal, p, rng)
    return Rendered(
        image=image.astype(np.float32),
        labels=labels,
        skeleton=_skeleton((scene.height, scene.width), paths.segments),
        network=drawn,
        scale=scene.scale,
        meta={k: v for k, v in drawn.meta.items() if k != "source_cell"},
    )


class _Scene(NamedTuple):
    """Where the network lands on the pixel grid (the geometry of one rendering)."""

    scale: float
    window: tuple[float, float, float, float]
    height: int
    width: int
    reach: float
    label_half: float
    verts_px: np.ndarray  # (V', 2) vertices of the copies in view, px
    vertex_source: np.ndarray  # (V',) vertex of the input network each is a copy of
    cell_vertices: np.ndarray  # (M',) copies' loops over verts_px
    offsets: np.ndarray  # (C'+1,)
    source_cell: np.ndarray  # (C',) input cell of every copy
    edges: np.ndarray  # (E', 2) distinct edges of the copies


def _layout(net: Network, p: _Imaging, window: Sequence[float] | None) -> _Scene:
    """Scale, window, image size and the copies of cells (periodic images) that reach the image."""
    area = net.cell_area()
    mean_area = float(np.mean(area))
    if not mean_area > 0:
        raise InputError(f"cannot render a network whose mean cell area is {mean_area}")
    scale = p.cell_diameter_px / (2.0 * math.sqrt(mean_area / math.pi))
    win = _window(net, window)
    width = max(1, int(round((win[2] - win[0]) * scale)))
    height = max(1, int(round((win[3] - win[1]) * scale)))
    blur = p.blur_px * (1.0 + p.psf_anisotropy)
    reach = 0.5 * p.junction_width_px + 3.5 * blur + 0.5  # g < 3e-4 g(0) beyond
    label_half = 0.5 * max(p.junction_width_px, 1.0)
    reach = max(reach, label_half + 1.0)
    xy, cv, offsets, src, verts, vsrc = _place_copies(net, win, (reach + 1.0) / scale)
    if src.size == 0:
        raise ValueError(f"window {list(win)} holds no cell of the network")
    verts_px = (verts - np.array([win[0], win[1]])) * scale - 0.5
    edges = Network(verts_px, cv, offsets).edge_vertices
    return _Scene(scale, win, height, width, reach, label_half, verts_px, vsrc, cv, offsets, src, edges)


class _Paths(NamedTuple):
    """The junctions as drawn: straight segments, or polylines along curves."""

    segments: np.ndarray  # (S, 4) x0, y0, x1, y1 of every piece, px
    segment_edge: np.ndarray  # (S,) edge of the scene each piece belongs to
    points: np.ndarray  # (P, 2) polyline points of every edge, edge after edge
    point_offsets: np.ndarray  # (E'+1,) edge e is points[point_offsets[e]:point_offsets[e+1]]


def _junction_paths(net: Network, scene: _Scene, p: _Imaging, aux: np.random.Generator | None) -> _Paths:
    """Junction polylines: each edge's chord, bent by ``junction_curvature`` / ``junction_angle_relax``."""
    v = scene.verts_px
    ev = scene.edges
    n_e = ev.shape[0]
    if not p.curved:
        segments = np.ascontiguousarray(np.concatenate([v[ev[:, 0]], v[ev[:, 1]]], axis=1))
        pts = np.stack([v[ev[:, 0]], v[ev[:, 1]]], axis=1).reshape(-1, 2)
        return _Paths(segments, np.arange(n_e), pts, 2 * np.arange(n_e + 1))
    bow, slope = _source_bends(net, p, aux)
    # Each drawn edge in the direction of its source edge (lower source vertex first), so every
    # periodic copy of a junction bends the same way.
    sa, sb = scene.vertex_source[ev[:, 0]], scene.vertex_source[ev[:, 1]]
    flip = sa > sb
    a = np.where(flip, ev[:, 1], ev[:, 0])
    b = np.where(flip, ev[:, 0], ev[:, 1])
    src_edge = _source_edge_index(net, np.minimum(sa, sb), np.maximum(sa, sb))
    kappa = bow[src_edge]
    m0, m1 = slope[src_edge, 0], slope[src_edge, 1]
    chord = v[b] - v[a]
    length = np.hypot(chord[:, 0], chord[:, 1])
    n_sub = np.clip(np.ceil(length / 2.0), 2, 64).astype(np.int64)  # pieces of <= 2 px
    offs = np.concatenate([[0], np.cumsum(n_sub + 1)])
    edge_of = np.repeat(np.arange(n_e), n_sub + 1)
    s = (np.arange(offs[-1]) - offs[:-1][edge_of]) / n_sub[edge_of]
    # y(s): bow 4 kappa s (1 - s) plus the cubic Hermite term with end slopes m0, m1 (y(0) = y(1) = 0)
    y = (4.0 * kappa[edge_of] * s * (1.0 - s) + m0[edge_of] * (s**3 - 2 * s**2 + s) + m1[edge_of] * (s**3 - s**2))
    normal = np.stack([-chord[:, 1], chord[:, 0]], axis=1)  # left normal, length L
    pts = v[a][edge_of] + s[:, None] * chord[edge_of] + y[:, None] * normal[edge_of]
    # back in the drawn edge's own direction
    rev = flip[edge_of]
    idx = np.arange(offs[-1])
    idx[rev] = offs[:-1][edge_of[rev]] + offs[1:][edge_of[rev]] - 1 - idx[rev]
    pts = pts[idx]
    last = np.zeros(offs[-1], bool)
    last[offs[1:] - 1] = True
    start = np.flatnonzero(~last)
    segments = np.ascontiguousarray(np.concatenate([pts[start], pts[start + 1]], axis=1))
    return _Paths(segments, edge_of[start], pts, offs)


def _source_edge_index(net: Network, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Index into ``net.edge_vertices`` of the edge joining source vertices ``lo < hi``."""
    ev = net.edge_vertices
    key = np.minimum(ev[:, 0], ev[:, 1]) * np.int64(net.n_vertices) + np.maximum(ev[:, 0], ev[:, 1])
    order = np.argsort(key, kind="stable")
    pos = np.searchsorted(key[order], lo * np.int64(net.n_vertices) + hi)
    return order[np.minimum(pos, order.size - 1)]


def _source_bends(net: Network, p: _Imaging, aux: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Per edge of the input network (from its lower vertex to its higher one): bow and end slopes.

    Returns ``bow`` (E,), the sagitta over the length, and ``slope`` (E, 2), the tangent of the
    angle between the curve and its chord at the lower and at the higher vertex.
    """
    ev = net.edge_vertices
    lo, hi = np.minimum(ev[:, 0], ev[:, 1]), np.maximum(ev[:, 0], ev[:, 1])
    n_e = ev.shape[0]
    bow = aux.normal(0.0, p.junction_curvature, n_e) if p.junction_curvature > 0 else np.zeros(n_e)
    slope = np.zeros((n_e, 2))
    if p.junction_angle_relax > 0:
        # outgoing chord direction at each end: (edge, end) with end 0 at lo, 1 at hi
        d = net.minimum_image(net.vertices[hi] - net.vertices[lo])
        ang = np.stack([np.arctan2(d[:, 1], d[:, 0]), np.arctan2(-d[:, 1], -d[:, 0])], axis=1)
        vert = np.stack([lo, hi], axis=1)
        turn = _tension_balance_turn(vert.ravel(), ang.ravel(), net.n_vertices).reshape(n_e, 2)
        turn = np.clip(p.junction_angle_relax * turn, -np.radians(40), np.radians(40))
        # at the lower end the outgoing tangent turns by t0 from the chord: y'(0) = tan t0;
        # at the higher end the outgoing tangent (towards lo) turns by t1: y'(1) = tan t1 as well
        slope = np.tan(turn)
    return bow, slope


def _tension_balance_turn(vertex: np.ndarray, angle: np.ndarray, n_vertices: int) -> np.ndarray:
    """Angle (rad) that turns every outgoing chord onto the nearest 120-degree star at its vertex.

    ``vertex`` (K,) and ``angle`` (K,) list every (vertex, outgoing junction direction). At a
    vertex with exactly three junctions sorted counter-clockwise, the star is ``alpha + 2 pi i / 3``
    with ``alpha`` the circular mean of ``angle_i - 2 pi i / 3``; elsewhere the turn is 0.
    """
    order = np.lexsort((angle, vertex))
    vs, a = vertex[order], angle[order]
    count = np.bincount(vertex, minlength=n_vertices)
    start = np.searchsorted(vs, np.arange(n_vertices))
    rank = np.arange(vs.size) - start[vs]
    three = count[vs] == 3
    phase = a - 2 * np.pi * rank / 3
    c = np.bincount(vs, np.cos(phase), n_vertices)
    s = np.bincount(vs, np.sin(phase), n_vertices)
    alpha = np.arctan2(s, c)
    ideal = alpha[vs] + 2 * np.pi * rank / 3
    turn = np.where(three, np.angle(np.exp(1j * (ideal - a))), 0.0)
    out = np.empty_like(turn)
    out[order] = turn
    return out


def _segment_sigma(segments: np.ndarray, p: _Imaging) -> np.ndarray:
    """Blur s.d. across every segment: the point-spread function's s.d. along the segment's normal."""
    if p.psf_anisotropy == 0:
        return np.full(segments.shape[0], p.blur_px)
    d = segments[:, 2:] - segments[:, :2]
    n = np.stack([-d[:, 1], d[:, 0]], axis=1)
    n /= np.maximum(np.hypot(n[:, 0], n[:, 1]), 1e-300)[:, None]
    cov = p.psf_cov()
    return np.sqrt(np.einsum("ij,jk,ik->i", n, cov, n))


def _exact_labels(scene: _Scene, paths: _Paths, dist: np.ndarray, p: _Imaging):
    """Label image of the copies in view (pixel centres inside each, minus the junction band).

    Returns the filled copies before the band is cut out (copy ``i`` is ``i + 1``), the
    final labels (visible copies renumbered 1..K) and the visible copies' indices.
    """
    from cvtinfer.front import _render_kernels as K

    n_copies = scene.source_cell.size
    filled = np.zeros((scene.height, scene.width), np.int32)
    xy, offsets = _cell_outlines(scene, paths, p)
    K.fill_polygons(filled, xy, offsets, np.arange(1, n_copies + 1, dtype=np.int32))
    labels = filled.copy()
    labels[dist <= scene.label_half] = 0
    present = np.bincount(labels.ravel(), minlength=n_copies + 1)[1:] > 0
    keep = np.flatnonzero(present)
    if keep.size == 0:
        raise ValueError(f"no cell is visible in window {list(scene.window)} at {p.cell_diameter_px} px per cell")
    lut = np.zeros(n_copies + 1, np.int32)
    lut[keep + 1] = np.arange(1, keep.size + 1, dtype=np.int32)
    return filled, lut[labels], keep


def _cell_outlines(scene: _Scene, paths: _Paths, p: _Imaging) -> tuple[np.ndarray, np.ndarray]:
    """Every copy's outline, (M'', 2) px and offsets: its polygon, or its curved junctions in turn."""
    cv, offsets = scene.cell_vertices, scene.offsets
    if not p.curved:
        return np.ascontiguousarray(scene.verts_px[cv]), offsets
    # the edge of every loop entry (u -> w), and whether it runs along the edge's polyline
    nxt = np.arange(1, cv.size + 1)
    nxt[offsets[1:] - 1] = offsets[:-1]
    u, w = cv, cv[nxt]
    nv = np.int64(scene.verts_px.shape[0])
    ev = scene.edges
    ekey = np.minimum(ev[:, 0], ev[:, 1]) * nv + np.maximum(ev[:, 0], ev[:, 1])
    order = np.argsort(ekey, kind="stable")
    e = order[np.searchsorted(ekey[order], np.minimum(u, w) * nv + np.maximum(u, w))]
    forward = ev[e, 0] == u
    po = paths.point_offsets
    n_pts = po[e + 1] - po[e] - 1  # points of the entry: its polyline less the end vertex
    entry_of = np.repeat(np.arange(cv.size), n_pts)
    k = np.arange(entry_of.size) - np.repeat(np.cumsum(n_pts) - n_pts, n_pts)
    idx = np.where(forward[entry_of], po[e][entry_of] + k, po[e + 1][entry_of] - 1 - k)
    cell_of = np.repeat(np.arange(offsets.size - 1), np.diff(offsets))
    per_cell = np.bincount(cell_of, n_pts, minlength=offsets.size - 1).astype(np.int64)
    return np.ascontiguousarray(paths.points[idx]), np.concatenate([[0], np.cumsum(per_cell)])


def _drawn_network(net: Network, scene: _Scene, labels: np.ndarray, keep: np.ndarray, p: _Imaging, seed) -> Network:
    """The visible copies as an open network in pixels, with border flags and the rendering's meta."""
    cv, offsets = scene.cell_vertices, scene.offsets
    height, width = scene.height, scene.width
    entries = np.concatenate([np.arange(offsets[c], offsets[c + 1]) for c in keep])
    used, new_cv = np.unique(cv[entries], return_inverse=True)
    new_off = np.concatenate([[0], np.cumsum(np.diff(offsets)[keep])]).astype(np.int64)
    vxy = scene.verts_px[used]
    out = np.zeros(len(used), bool)
    out |= (vxy[:, 0] < -0.5 - 1e-9) | (vxy[:, 0] > width - 0.5 + 1e-9)
    out |= (vxy[:, 1] < -0.5 - 1e-9) | (vxy[:, 1] > height - 0.5 + 1e-9)
    border = np.zeros(keep.size, bool)
    np.logical_or.at(border, np.repeat(np.arange(keep.size), np.diff(new_off)), out[new_cv])
    edge_px = np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]])
    border[np.unique(edge_px[edge_px > 0]) - 1] = True
    if net.border.any():
        border |= net.border[scene.source_cell[keep]]
    meta = {
        "renderer": "cvtinfer.front.render",
        "scale": scene.scale,
        "window": list(scene.window),
        "cell_diameter_px": p.cell_diameter_px,
        "junction_width_px": p.junction_width_px,
        "blur_px": p.blur_px,
        "intensity_cv": p.intensity_cv,
        "illumination": p.illumination,
        "snr": p.snr,
        "background": p.background,
        "noise": p.noise,
        "seed": seed if isinstance(seed, (int, np.integer)) else None,
    }
    if p.nuisance:  # the defaults leave meta as it always was
        meta.update({k: getattr(p, k) for k in _Imaging._fields if k not in meta})
    meta.update({
        "pixel_centres": "integer (x = col, y = row)",
        "source_cell": scene.source_cell[keep].tolist(),
        "source": dict(net.meta),
    })
    drawn = Network(vxy, new_cv.astype(np.int64), new_off, meta=meta)
    free = drawn.edge_cells[:, 1] < 0
    if free.any():
        border[np.unique(drawn.edge_cells[free, 0])] = True
    return drawn.with_border(border)


def _nuisance_signal(signal: np.ndarray, scene: _Scene, filled: np.ndarray, keep: np.ndarray, p: _Imaging,
                     aux: np.random.Generator) -> np.ndarray:
    """The junction signal with texture, bright vertices, cytoplasm and nuclei (``S`` of the image model)."""
    from cvtinfer.front import _render_kernels as K

    shape = signal.shape
    if p.junction_texture > 0:
        signal = signal * _lognormal_field(shape, p.junction_texture, p.junction_texture_px, aux)
    cov = p.psf_cov()
    if p.vertex_brightness > 0:
        degree = np.bincount(scene.edges.ravel(), minlength=scene.verts_px.shape[0])
        xy = np.ascontiguousarray(scene.verts_px[degree >= 3])
        spot = cov + np.eye(2) * p.junction_width_px**2 / 12.0
        reach = 4.0 * math.sqrt(float(np.linalg.eigvalsh(spot).max()))
        signal = K.add_spots(signal.copy(), xy, np.full(xy.shape[0], p.vertex_brightness),
                             np.array([spot[0, 0], spot[0, 1], spot[1, 1]]), reach)
    if p.cytoplasm > 0 or p.nuclei != 0:
        signal = signal + _psf_blur(_cell_interiors(scene, filled, keep, p, aux), cov)
    return signal


def _cell_interiors(scene: _Scene, filled: np.ndarray, keep: np.ndarray, p: _Imaging,
                    aux: np.random.Generator) -> np.ndarray:
    """Cytoplasm (a level per cell) plus nuclei (a disk on each cell's centroid), unblurred."""
    from cvtinfer.geometry.polygon import polygon_moments

    n_copies = scene.source_cell.size
    s2 = math.log1p(p.cytoplasm_cv**2)
    level = aux.lognormal(-0.5 * s2, math.sqrt(s2), size=(2, n_copies)) if p.cytoplasm_cv > 0 else np.ones((2, n_copies))
    lut = np.concatenate([[0.0], p.cytoplasm * level[0]])
    out = lut[filled]
    if p.nuclei != 0:
        area, centroid, _ = polygon_moments(scene.verts_px[scene.cell_vertices], scene.offsets)
        radius = p.nucleus_radius * np.sqrt(np.abs(area) / np.pi)
        rows, cols = np.arange(scene.height), np.arange(scene.width)
        for c in keep:  # visible cells only; a nucleus stays inside its cell
            x, y = centroid[c]
            r = radius[c]
            r0, r1 = max(0, int(y - r - 1)), min(scene.height, int(y + r + 2))
            c0, c1 = max(0, int(x - r - 1)), min(scene.width, int(x + r + 2))
            if r0 >= r1 or c0 >= c1:
                continue
            disk = (((rows[r0:r1, None] - y) ** 2 + (cols[None, c0:c1] - x) ** 2 <= r * r)
                    & (filled[r0:r1, c0:c1] == c + 1))
            out[r0:r1, c0:c1][disk] += p.nuclei * level[1, c]
    return out


def _lognormal_field(shape: tuple[int, int], cv: float, corr_px: float, rng: np.random.Generator) -> np.ndarray:
    """A smooth lognormal random field of mean 1 and coefficient of variation ``cv``."""
    import cv2

    z = rng.standard_normal(shape).astype(np.float32)
    z = cv2.GaussianBlur(z, (0, 0), sigmaX=corr_px, sigmaY=corr_px, borderType=cv2.BORDER_REFLECT)
    z = z.astype(np.float64) * (2.0 * math.sqrt(math.pi) * corr_px)  # unit variance (white noise blurred)
    s2 = math.log1p(cv * cv)
    return np.exp(math.sqrt(s2) * z - 0.5 * s2)


def _psf_blur(img: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """Convolve with a Gaussian of covariance ``cov`` (x, y), px²."""
    import cv2

    img = np.ascontiguousarray(img, dtype=np.float64)
    if cov[0, 1] == 0 and cov[0, 0] == cov[1, 1]:
        s = math.sqrt(cov[0, 0])
        return cv2.GaussianBlur(img, (0, 0), sigmaX=s, sigmaY=s, borderType=cv2.BORDER_REFLECT)
    r = int(math.ceil(4.0 * math.sqrt(float(np.linalg.eigvalsh(cov).max()))))
    yy, xx = np.mgrid[-r:r + 1, -r:r + 1].astype(np.float64)
    inv = np.linalg.inv(cov)
    k = np.exp(-0.5 * (inv[0, 0] * xx * xx + 2 * inv[0, 1] * xx * yy + inv[1, 1] * yy * yy))
    return cv2.filter2D(img, -1, k / k.sum(), borderType=cv2.BORDER_REFLECT)


def _image(signal: np.ndarray, p: _Imaging, rng: np.random.Generator) -> np.ndarray:
    """Illumination x (background + amplitude x signal) + noise (+ offset)."""
    amplitude = 1.0 - p.background
    clean = _illumination(signal.shape, p.illumination, rng) * (p.background + amplitude * signal)
    if p.snr is None:
        image = clean
    else:
        sd = amplitude / p.snr
        z = rng.standard_normal(signal.shape)
        if p.noise == "poisson":
            image = clean + sd * np.sqrt(np.maximum(clean, 0) / (p.background + amplitude)) * z
        else:
            image = clean + sd * z
    return image + p.offset if p.offset else image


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
        pts = np.mod(_centroids(polys), box)
    return Network.from_polygons(polys, box=box, tol=1e-7, meta={"tissue": "voronoi", "lloyd": int(lloyd)})


def _centroids(polys: list[np.ndarray]) -> np.ndarray:
    """(n, 2) area centroids of the polygons (:func:`cvtinfer.geometry.polygon.polygon_moments`)."""
    from cvtinfer.geometry.polygon import polygon_moments

    offsets = np.concatenate([[0], np.cumsum([len(p) for p in polys])])
    return polygon_moments(np.concatenate(polys), offsets)[1]
