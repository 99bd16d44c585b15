"""How a junction micrograph was imaged, measured from the image: the renderer's knobs, estimated.

:func:`estimate_imaging` segments a raw junction image, then reads from it the quantities
that :func:`cvtinfer.front.render.render_network` takes as parameters, under the same names
where the image determines them, so that a calibration library can draw its nuisances from
priors that cover real images (``benchmarks/real_image_stats.py`` runs it on real images and
validates it on rendered ones of known settings).

How each is measured
--------------------
Junctions are sampled on the network of the segmentation (vertices refined from the image,
:func:`cvtinfer.front.vertices.refine_vertices`): every edge between two complete cells, at
least 8 px long, gets intensity profiles across its chord every pixel along its middle 70 %
(``u`` in [0.15, 0.85] of the chord). In each profile the junction's centre is the sub-pixel
maximum near the chord.

* ``cell_diameter_px`` -- ``2 sqrt(mean area / pi)`` of the complete cells (the renderer's
  definition).
* ``profile_sd_px`` -- s.d. of a Gaussian fitted to every edge's mean profile (profiles
  aligned on their centres), median over edges. For the renderer's box of width ``w``
  blurred by ``s`` it is about ``sqrt(w**2 / 12 + s**2)``.
* ``junction_width_px``, ``blur_px`` -- the renderer's box width and blur fitted to the median
  profile. Only their combination ``profile_sd_px`` is well determined when ``w < 2 s``.
* ``background`` -- median intensity of cell interiors (farther than ``3 profile_sd + 1`` px
  from any junction) over that plus the junction height (the renderer's ``background`` when
  there is neither cytoplasm nor a camera offset; see ``dark_fraction``).
* ``dark_fraction`` -- the 0.5th percentile of the image smoothed by 2 px, over the junction
  peak: the darkest background, an upper bound of a camera offset.
* ``noise_sd`` -- noise s.d. from differences of neighbouring interior pixels
  (``MAD / sqrt(2)``, robust to smooth signal).
* ``illumination`` -- a cubic surface fitted to the edges' heights (the Gaussian fit's height
  above its baseline), normalised to mean 1 over the area the edges cover; its largest
  deviation from 1 there (the renderer's ``max |L - 1|``).
* ``noise_ratio_peak`` -- the noise s.d. on the junction centres over ``noise_sd``: from the
  differences of neighbouring centre samples, whose noise variance follows exactly from their
  bilinear weights, less the texture's share. About 1 for constant (Gaussian) noise,
  ``sqrt(1 / background)`` for the renderer's ``noise="poisson"``.
* ``snr`` -- the mean edge height divided by the illumination surface (the renderer's
  amplitude ``A`` at mean illumination) over the noise s.d. on the junction centres (the
  renderer's definition, for either noise model).
* ``junction_texture`` -- coefficient of variation of a texture along junctions: the spread of
  every edge's peak samples about the edge's mean, less the noise's share, divided by the
  part of a texture of correlation length 3 px (the renderer's default
  ``junction_texture_px``) that stays within an edge.
* ``intensity_cv`` -- coefficient of variation of the edges' heights after dividing by the
  illumination surface, less what the texture contributes to edge means.
* ``vertex_brightness`` -- median over 3-fold vertices of the height of the image there over
  the brightest incident junction's peak, minus 1.
* ``nuclei`` -- median over cells of (centre disk - ring at 0.55-0.75 of the equivalent
  radius), in units of the junction peak height.
* ``junction_curvature`` -- s.d. over edges of the bow (sagitta / length) of a parabola fitted
  to the junction centres in the chord frame, its fitting noise removed (the renderer's
  ``junction_curvature``).
* ``junction_bend_deg`` -- RMS angle between the chord and the fitted centre line at
  ``u = 0.15`` and ``0.85``, its fitting noise removed: bowed junctions
  (``junction_curvature``) and junctions leaving their vertices at other angles than their
  chords (``junction_angle_relax``) raise it (``benchmarks/results/real/imaging_stats.md``
  gives what rendered images of known settings read).
* ``psf_anisotropy``, ``psf_angle_deg`` -- from the dependence of the edges' profile width on
  their orientation, ``sd(normal)^2 = c0 + c1 cos 2phi + c2 sin 2phi``: ``sqrt((c0 + A) / (c0 - A)) - 1``
  with ``A = sqrt(c1^2 + c2^2)``, and the direction of the widest blur.

Examples
--------
>>> from cvtinfer.front.render import render_network, voronoi_network
>>> r = render_network(voronoi_network(150, seed=1, lloyd=20), cell_diameter_px=30, snr=8, seed=0)
>>> est = estimate_imaging(r.image)
>>> abs(est["cell_diameter_px"] - 30) < 3, abs(est["snr"] - 8) < 2
(True, True)
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np

from cvtinfer.errors import InputError

__all__ = ["estimate_imaging", "IMAGING_KEYS"]

#: The keys of :func:`estimate_imaging`'s result, in order.
IMAGING_KEYS = (
    "cell_diameter_px", "profile_sd_px", "junction_width_px", "blur_px", "snr", "noise_sd", "noise_ratio_peak",
    "background", "dark_fraction", "illumination", "intensity_cv", "junction_texture", "vertex_brightness",
    "nuclei", "junction_curvature", "junction_bend_deg", "psf_anisotropy", "psf_angle_deg", "n_cells", "n_edges",
)


def estimate_imaging(image: Any, *, cell_diameter: float | None = None) -> dict:
    """Estimate the imaging characteristics of a raw junction micrograph.

    Parameters
    ----------
    image : (H, W) array_like of float
        Raw intensities, bright junctions (one channel, one plane).
    cell_diameter : float, optional
        Passed to the segmentation (px); estimated when not given.

    Returns
    -------
    dict
        The keys of :data:`IMAGING_KEYS`, as plain floats (``nan`` where the image gave too
        little to measure), plus ``n_cells`` (complete cells) and ``n_edges`` (edges sampled).
        Their definitions are in the module docstring; those named after a parameter of
        :func:`cvtinfer.front.render.render_network` estimate it.

    Raises
    ------
    InputError
        The image is not 2-D, is constant, or yields fewer than 10 complete cells.
    """
    from cvtinfer.front.labels import network_from_labels
    from cvtinfer.front.segmentation import segment_raw
    from cvtinfer.front.vertices import refine_vertices

    img = np.asarray(image, dtype=np.float64)
    if img.ndim != 2:
        raise InputError(f"image must be 2-D, got shape {img.shape}")
    if not np.all(np.isfinite(img)) or not img.max() > img.min():
        raise InputError("image must be finite and not constant")
    labels, info = segment_raw(img.astype(np.float32), cell_diameter=cell_diameter)
    net = network_from_labels(labels, vertex_exclusion=info["vertex_exclusion"])
    net = refine_vertices(net, img, line_sigma=info["ridge_sigma"])
    inner = ~net.border
    if inner.sum() < 10:
        raise InputError(f"only {int(inner.sum())} complete cells found; too few to measure the imaging")
    out: dict[str, float] = {k: math.nan for k in IMAGING_KEYS}
    out["n_cells"] = int(inner.sum())
    out["cell_diameter_px"] = float(2.0 * math.sqrt(net.cell_area()[inner].mean() / math.pi))
    sigma0 = float(info["ridge_sigma"])
    samples = _junction_samples(img, net, sigma0)
    out["n_edges"] = int(samples["n_edges"])
    if samples["n_edges"] < 5:
        return out
    interior, dist = _interior_mask(img.shape, net, samples["profile_sd"])
    from scipy import ndimage as ndi

    level = float(np.median(img[interior])) if interior.any() else math.nan
    out.update(profile_sd_px=samples["profile_sd"], **_box_blur(samples["mean_profile"], samples["offsets"]))
    noise = _noise_sd(img, interior)
    out["noise_sd"] = noise
    surface, rel, fit = _illumination(img.shape, samples["edge_xy"], samples["edge_height"])
    out["illumination"] = surface
    # the height of an average junction at mean illumination: the renderer's amplitude A
    height = float(np.nanmean(samples["edge_height"] / fit))
    peak = level + height
    out["background"] = level / peak if peak > 0 else math.nan
    dark = float(np.percentile(ndi.gaussian_filter(img, 2.0), 0.5))
    out["dark_fraction"] = dark / peak if peak > 0 else math.nan
    texture, mean_corr = _texture(samples, noise, level)
    # noise on the junctions (differs from the interior's for shot noise), then the texture again with it
    step = float(np.median(0.7 * samples["length"] / (samples["n_samples"] - 1)))
    corr1 = math.exp(-step * step / (4.0 * 3.0**2))
    noise_peak = _peak_noise(samples, texture if np.isfinite(texture) else 0.0, corr1, level)
    if np.isfinite(noise_peak):
        texture, mean_corr = _texture(samples, noise_peak, level)
        noise_peak = _peak_noise(samples, texture if np.isfinite(texture) else 0.0, corr1, level)
    out["noise_ratio_peak"] = noise_peak / noise if noise > 0 else math.nan
    out["snr"] = height / noise_peak if noise_peak > 0 else math.inf
    out["junction_texture"] = texture
    cv_all = float(np.nanstd(rel) / np.nanmean(rel)) if rel.size > 2 else math.nan
    # between-junction brightness: the edges' spread less what the texture leaves in edge means
    out["intensity_cv"] = math.sqrt(max(0.0, cv_all**2 - texture**2 * mean_corr))
    out["vertex_brightness"] = _vertex_brightness(img, net, samples, level)
    out["nuclei"] = _nuclei(img, net, dist, samples["profile_sd"], height)
    out["junction_curvature"], out["junction_bend_deg"] = _curvature(samples)
    out["psf_anisotropy"], out["psf_angle_deg"] = _anisotropy(samples)
    return {k: (float(v) if k not in ("n_cells", "n_edges") else int(v)) for k, v in out.items()}


def _junction_samples(img: np.ndarray, net, sigma0: float) -> dict:
    """Profiles across the middle of every edge between complete cells, and their centres."""
    from scipy import ndimage as ndi

    ev = net.edge_vertices
    ec = net.edge_cells
    inner = ~net.border
    both = (ec[:, 1] >= 0) & inner[ec[:, 0]] & inner[np.maximum(ec[:, 1], 0)]
    a, b = net.vertices[ev[:, 0]], net.vertices[ev[:, 1]]
    length = np.hypot(*(b - a).T)
    use = np.flatnonzero(both & (length >= 8.0))
    half = 3.0 * sigma0 + 3.0
    offsets = np.arange(-half, half + 1e-9, 0.25)
    res: dict[str, Any] = {"n_edges": use.size, "offsets": offsets}
    if use.size < 5:
        return res
    a, b, length = a[use], b[use], length[use]
    t = (b - a) / length[:, None]
    n = np.stack([-t[:, 1], t[:, 0]], axis=1)
    n_s = np.maximum(2, np.floor(0.7 * length).astype(int))
    edge_of = np.repeat(np.arange(use.size), n_s)
    k = np.arange(edge_of.size) - np.repeat(np.cumsum(n_s) - n_s, n_s)
    u = 0.15 + 0.7 * k / (n_s[edge_of] - 1)
    centre = a[edge_of] + (u * length[edge_of])[:, None] * t[edge_of]
    pts = centre[:, None, :] + offsets[None, :, None] * n[edge_of][:, None, :]
    prof = ndi.map_coordinates(img, [pts[..., 1], pts[..., 0]], order=1, mode="nearest")
    # centre: sub-pixel maximum of the lightly smoothed profile, within a quarter edge of the chord
    sm = ndi.uniform_filter1d(prof, 3, axis=1)
    allowed = np.abs(offsets)[None, :] <= np.minimum(half - 1.0, 0.25 * length[edge_of])[:, None]
    j = np.argmax(np.where(allowed, sm, -np.inf), axis=1)
    j = np.clip(j, 1, offsets.size - 2)
    rows = np.arange(j.size)
    ym, y0, yp = sm[rows, j - 1], sm[rows, j], sm[rows, j + 1]
    den = ym - 2 * y0 + yp
    frac = np.where(den < 0, 0.5 * (ym - yp) / np.where(den < 0, den, -1.0), 0.0)
    pos = offsets[j] + np.clip(frac, -1, 1) * 0.25
    peak = prof[rows, j]
    peak_xy = centre + offsets[j][:, None] * n[edge_of]
    # every edge's mean profile, aligned on the centres; its Gaussian width
    step = offsets[1] - offsets[0]
    shift = np.rint(pos / step).astype(int)
    idx = np.clip(np.arange(offsets.size)[None, :] + shift[:, None], 0, offsets.size - 1)
    aligned = prof[rows[:, None], idx]
    sums = np.zeros((use.size, offsets.size))
    np.add.at(sums, edge_of, aligned)
    mean_prof = sums / n_s[:, None]
    fits = np.array([_gauss_fit(offsets, p) for p in mean_prof])
    edge_peak = np.array([np.median(q) for q in np.split(peak, np.cumsum(n_s)[:-1])])
    res.update(
        edge_xy=0.5 * (a + b), length=length, normal=n, edge_of=edge_of, u=u, pos=pos, peak=peak, n_samples=n_s,
        edge_peak=edge_peak, peak_xy=peak_xy,
        edge_sd=fits[:, 2], edge_height=fits[:, 0], profile_sd=float(np.nanmedian(fits[:, 2])), mean_profile=np.nanmedian(mean_prof - mean_prof.min(1)[:, None],
                                                                                axis=0),
        vertex_ends=(ev[use, 0], ev[use, 1]),
    )
    return res


def _gauss_fit(x: np.ndarray, p: np.ndarray) -> tuple[float, float, float]:
    """Height ``a``, baseline ``b`` and s.d. ``s`` of ``b + a exp(-x^2 / (2 s^2))`` fitted to a profile (nan if it fails)."""
    from scipy.optimize import OptimizeWarning, curve_fit

    def model(x, a, b, s):
        return b + a * np.exp(-0.5 * (x / s) ** 2)

    try:
        with warnings.catch_warnings():
            # a flat profile leaves the covariance undetermined; the fit's values are checked below
            warnings.simplefilter("ignore", OptimizeWarning)
            popt, _ = curve_fit(model, x, p, p0=(p.max() - p.min(), p.min(), 1.5), maxfev=400)
    except (RuntimeError, ValueError):
        return math.nan, math.nan, math.nan
    s = abs(float(popt[2]))
    if popt[0] > 0 and 0.2 < s < x.max():
        return float(popt[0]), float(popt[1]), s
    return math.nan, math.nan, math.nan


def _box_blur(profile: np.ndarray, x: np.ndarray) -> dict:
    """The renderer's junction width and blur fitted to a median profile (box blurred by a Gaussian)."""
    from scipy.optimize import OptimizeWarning, curve_fit
    from scipy.special import erf

    def model(x, a, b, w, s):
        s2 = math.sqrt(2.0) * abs(s)
        return b + a * 0.5 * (erf((abs(w) / 2 - x) / s2) + erf((abs(w) / 2 + x) / s2))

    top = float(profile.max())
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", OptimizeWarning)  # width and blur are degenerate for thin lines
            popt, _ = curve_fit(model, x, profile, p0=(top, 0.0, 1.5, 1.0), maxfev=4000,
                                bounds=([0.0, -top, 0.0, 0.2], [10 * top + 1e-9, top, 3 * x.max(), x.max()]))
    except (RuntimeError, ValueError):
        return {"junction_width_px": math.nan, "blur_px": math.nan}
    return {"junction_width_px": float(popt[2]), "blur_px": float(popt[3])}


def _interior_mask(shape, net, profile_sd: float) -> tuple[np.ndarray, np.ndarray]:
    """Pixels of complete cells farther than ``3 sd + 1`` px from every junction, and the distance map."""
    import cv2
    from scipy import ndimage as ndi

    lines = np.zeros(shape, np.uint8)
    ev = net.edge_vertices
    pts = np.rint(np.concatenate([net.vertices[ev[:, 0]], net.vertices[ev[:, 1]]], axis=1) * 16).astype(np.int32)
    cv2.polylines(lines, list(pts.reshape(-1, 2, 2)), False, 1, thickness=1, lineType=cv2.LINE_8, shift=4)
    dist = ndi.distance_transform_edt(lines == 0)
    inside = np.zeros(shape, bool)
    from cvtinfer.front import _render_kernels as K

    lab = np.zeros(shape, np.int32)
    inner = np.flatnonzero(~net.border)
    coords = [net.cell_coordinates(c) for c in inner]
    if coords:
        off = np.concatenate([[0], np.cumsum([len(c) for c in coords])]).astype(np.int64)
        K.fill_polygons(lab, np.ascontiguousarray(np.concatenate(coords)), off,
                        np.arange(1, len(coords) + 1, dtype=np.int32))
        inside = lab > 0
    sd = profile_sd if np.isfinite(profile_sd) else 1.5
    return inside & (dist > 3.0 * sd + 1.0), dist


def _noise_sd(img: np.ndarray, interior: np.ndarray) -> float:
    """Noise s.d. from neighbouring interior pixels: ``1.4826 MAD(difference) / sqrt 2``."""
    d = []
    for axis in (0, 1):
        diff = np.diff(img, axis=axis)
        ok = interior[1:, :] & interior[:-1, :] if axis == 0 else interior[:, 1:] & interior[:, :-1]
        d.append(diff[ok])
    d = np.concatenate(d)
    if d.size < 50:
        return math.nan
    return float(1.4826 * np.median(np.abs(d - np.median(d))) / math.sqrt(2.0))


def _illumination(shape, xy: np.ndarray, height: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """A cubic surface fitted to the edges' peak heights, normalised to mean 1 over the area they cover.

    Returns its largest deviation from 1 there, the heights divided by it, and the surface at
    every edge.
    """
    h, w = shape
    x = xy[:, 0] / max(w, 1) * 2 - 1
    y = xy[:, 1] / max(h, 1) * 2 - 1

    def design(x, y):
        return np.stack([x**i * y**j for i in range(4) for j in range(4 - i)], axis=1)

    ok = np.isfinite(height) & (height > 0)
    if ok.sum() < 30:
        return math.nan, height, np.ones_like(height)
    X = design(x[ok], y[ok])
    coef, *_ = np.linalg.lstsq(X, height[ok], rcond=None)
    # evaluate on the part of a grid that the sampled edges cover (no extrapolation to empty corners)
    gy, gx = np.mgrid[-1:1:33j, -1:1:33j]
    from scipy.spatial import cKDTree

    near = cKDTree(np.stack([x[ok], y[ok]], 1)).query(np.stack([gx.ravel(), gy.ravel()], 1))[0] < 0.15
    G = design(gx.ravel()[near], gy.ravel()[near])
    surf = G @ coef
    mean = surf.mean() if surf.size else math.nan
    if not mean > 0:
        return math.nan, height, np.ones_like(height)
    # the junctions' own spread makes the fitted surface wavy: shrink it by the share of its
    # variance that the fit's noise explains (predictive variance s^2 g^T (X^T X)^-1 g)
    resid = height[ok] - X @ coef
    s2 = float(resid @ resid) / max(1, ok.sum() - X.shape[1])
    pred = np.einsum("ij,jk,ik->i", G, np.linalg.pinv(X.T @ X), G) * s2
    dev = surf / mean - 1.0
    var = float(np.mean(dev**2))
    shrink = math.sqrt(max(0.0, 1.0 - float(np.mean(pred)) / mean**2 / var)) if var > 0 else 0.0
    fit = 1.0 + shrink * (design(x, y) @ coef / mean - 1.0)
    return float(shrink * np.abs(dev).max()), height[ok] / np.maximum(fit[ok], 1e-6), np.maximum(fit, 1e-6)


def _texture(s: dict, noise: float, level: float, corr_px: float = 3.0) -> tuple[float, float]:
    """CV of a smooth texture along junctions (the renderer's ``junction_texture``), and its mean correlation within an edge.

    The peak samples of an edge vary about the edge's own mean by the texture's variance
    times ``1 - mean correlation`` of the samples (a field of Gaussian-smoothed noise of s.d.
    ``corr_px`` correlates as ``exp(-r^2 / (4 corr_px^2))``) plus the noise's share; inverted.
    """
    e = s["edge_of"]
    n_s = s["n_samples"]
    peak = s["peak"] - level  # the texture modulates the junction signal, not the background
    mean = np.bincount(e, peak, s["n_edges"]) / n_s
    rel = peak / mean[e] - 1.0
    within = np.bincount(e, rel * rel, s["n_edges"]) / np.maximum(n_s - 1, 1)
    # noise variance of every sample: a bilinear mean of up to four pixels
    factor = np.bincount(e, _bilinear_noise_factor(s["peak_xy"]), s["n_edges"]) / n_s
    noise_rel = factor * (noise / mean) ** 2 if np.isfinite(noise) else np.zeros_like(mean)
    step = 0.7 * s["length"] / (n_s - 1)
    corr = np.array([_mean_corr(int(k), float(d), corr_px) for k, d in zip(n_s, step)])
    ok = (mean > 0) & (n_s >= 6)
    if ok.sum() < 5:
        return math.nan, math.nan
    frac = 1.0 - corr[ok]
    var = float(np.sum(within[ok] - noise_rel[ok]) / np.sum(frac))
    return math.sqrt(max(0.0, var)), float(np.mean(corr[ok]))


def _bilinear_weights(xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, 4) pixel indices (row * 2**20 + col) and weights of bilinear interpolation at ``xy``."""
    x0 = np.floor(xy[:, 0]).astype(np.int64)
    y0 = np.floor(xy[:, 1]).astype(np.int64)
    fx = xy[:, 0] - x0
    fy = xy[:, 1] - y0
    idx = np.stack([y0 * 2**20 + x0, y0 * 2**20 + x0 + 1, (y0 + 1) * 2**20 + x0, (y0 + 1) * 2**20 + x0 + 1], 1)
    wts = np.stack([(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy], 1)
    return idx, wts


def _bilinear_noise_factor(xy: np.ndarray) -> np.ndarray:
    """Noise variance of a bilinear sample at ``xy`` over that of one pixel (white noise)."""
    _, w = _bilinear_weights(xy)
    return (w * w).sum(axis=1)


def _peak_noise(s: dict, texture: float, mean_corr_1px: float, level: float) -> float:
    """Noise s.d. on junction centres, from differences of neighbouring centre samples.

    For white noise of s.d. ``sigma`` the difference of two bilinear samples has variance
    ``sigma^2 sum_p (w1_p - w2_p)^2``, computed exactly from their positions; the texture's
    share of the differences (its variance times ``2 (1 - correlation at the step)``) is removed.
    """
    e = s["edge_of"]
    same = np.flatnonzero(e[1:] == e[:-1])
    if same.size < 50:
        return math.nan
    i1, w1 = _bilinear_weights(s["peak_xy"][same])
    i2, w2 = _bilinear_weights(s["peak_xy"][same + 1])
    # sum over the union of the two pixel sets of the squared weight differences
    idx = np.concatenate([i1, i2], axis=1)
    wts = np.concatenate([w1, -w2], axis=1)
    order = np.argsort(idx, axis=1)
    idx = np.take_along_axis(idx, order, 1)
    wts = np.take_along_axis(wts, order, 1)
    factor = np.zeros(same.size)
    run = wts[:, 0].copy()
    for k in range(1, 8):
        new = idx[:, k] != idx[:, k - 1]
        factor += np.where(new, run * run, 0.0)
        run = np.where(new, wts[:, k], run + wts[:, k])
    factor += run * run
    height = s["peak"] - level
    diff = np.diff(s["peak"])[same]
    tex = (texture * 0.5 * (height[same] + height[same + 1])) ** 2 * 2.0 * (1.0 - mean_corr_1px)
    ok = factor > 0.05
    var = float(np.mean(np.maximum(diff[ok] ** 2 - tex[ok], 0.0)) / np.mean(factor[ok]))
    return math.sqrt(var)


def _mean_corr(n: int, step: float, corr_px: float) -> float:
    """Mean correlation of ``n`` samples ``step`` px apart in a field correlated as exp(-r^2 / (4 l^2))."""
    i = np.arange(n)
    r = np.abs(i[:, None] - i[None, :]) * step
    return float(np.mean(np.exp(-(r * r) / (4.0 * corr_px * corr_px))))


def _vertex_brightness(img: np.ndarray, net, s: dict, level: float) -> float:
    """Height of the image at 3-fold vertices over the brightest incident junction's peak, minus 1."""
    from scipy import ndimage as ndi

    va, vb = s["vertex_ends"]
    best = np.full(net.n_vertices, -np.inf)
    count = np.zeros(net.n_vertices, int)
    # the edges' peaks as sampled (bilinear, like the vertex itself), above the interior level
    for ends in (va, vb):
        np.maximum.at(best, ends, s["edge_peak"] - level)
        np.add.at(count, ends, 1)
    use = np.flatnonzero((count >= 3) & (net.vertex_n_cells == 3) & (best > 0))
    if use.size < 5:
        return math.nan
    at = ndi.map_coordinates(img, [net.vertices[use, 1], net.vertices[use, 0]], order=1)
    return float(np.median((at - level) / best[use]) - 1.0)


def _nuclei(img: np.ndarray, net, dist: np.ndarray, profile_sd: float, height: float) -> float:
    """Median over cells of (centre disk - ring at 0.55-0.75 R) / junction peak height."""
    inner = np.flatnonzero(~net.border)
    if not inner.size or not height > 0:
        return math.nan
    cen = net.cell_centroid()[inner]
    rad = np.sqrt(net.cell_area()[inner] / math.pi)
    h, w = img.shape
    vals = []
    for (x, y), r in zip(cen, rad):
        r0, r1 = max(0, int(y - r)), min(h, int(y + r) + 1)
        c0, c1 = max(0, int(x - r)), min(w, int(x + r) + 1)
        yy, xx = np.mgrid[r0:r1, c0:c1]
        d = np.hypot(xx - x, yy - y) / r
        far = dist[r0:r1, c0:c1] > 3.0 * profile_sd + 1.0
        patch = img[r0:r1, c0:c1]
        centre = patch[(d < 0.35) & far]
        ring = patch[(d > 0.55) & (d < 0.75) & far]
        if centre.size >= 5 and ring.size >= 5:
            vals.append(np.median(centre) - np.median(ring))
    return float(np.median(vals) / height) if vals else math.nan


def _curvature(s: dict) -> tuple[float, float]:
    """S.d. of the junction bow (sagitta / length), fitting noise removed; RMS bend angle at u = 0.15, 0.85."""
    e, u, pos, length = s["edge_of"], s["u"] - 0.5, s["pos"], s["length"]
    bows, noise_var, bends = [], [], []
    for k in range(s["n_edges"]):
        sel = e == k
        if sel.sum() < 6:
            continue
        uu, hh = u[sel], pos[sel]
        x = np.stack([np.ones_like(uu), uu, uu * uu], axis=1)
        coef, *_ = np.linalg.lstsq(x, hh, rcond=None)
        resid = hh - x @ coef
        dof = max(1, uu.size - 3)
        cov = np.linalg.pinv(x.T @ x) * float(resid @ resid) / dof
        L = length[k]
        bows.append(-coef[2] / (4.0 * L))
        noise_var.append(cov[2, 2] / (4.0 * L) ** 2)
        for ue in (-0.35, 0.35):
            grad = np.array([0.0, 1.0, 2 * ue]) / L  # slope of the centre line there, and its variance
            slope = float(grad @ coef)
            bends.append((slope * slope, float(grad @ cov @ grad)))
    if len(bows) < 5:
        return math.nan, math.nan
    bows = np.asarray(bows)
    lo, hi = np.percentile(bows, [2.5, 97.5])
    keep = (bows >= lo) & (bows <= hi)
    var = float(np.var(bows[keep]) / 0.9) - float(np.mean(np.asarray(noise_var)[keep]))  # 0.9: trimmed normal
    b = np.asarray(bends)
    bend = math.degrees(math.atan(math.sqrt(max(0.0, float(np.mean(b[:, 0] - b[:, 1]))))))
    return math.sqrt(max(0.0, var)), bend


def _anisotropy(s: dict) -> tuple[float, float]:
    """PSF anisotropy and long-axis angle from the profile width against the edges' orientation."""
    sd = s["edge_sd"]
    n = s["normal"]
    ok = np.isfinite(sd)
    if ok.sum() < 20:
        return math.nan, math.nan
    phi = np.arctan2(n[ok, 1], n[ok, 0])
    x = np.stack([np.ones(phi.size), np.cos(2 * phi), np.sin(2 * phi)], axis=1)
    c, *_ = np.linalg.lstsq(x, sd[ok] ** 2, rcond=None)
    amp = math.hypot(c[1], c[2])
    if not c[0] > amp:
        return math.nan, math.nan
    angle = 0.5 * math.degrees(math.atan2(c[2], c[1])) % 180.0
    return math.sqrt((c[0] + amp) / (c[0] - amp)) - 1.0, angle
