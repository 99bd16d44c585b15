"""Segmentation: any :class:`~cvtinfer.io.images.ImageInput` -> label image.

:func:`segment` dispatches on the image kind:

* ``"labels"``: relabelled to 1..K (each label split into its 4-connected pieces, the
  largest kept), 0 kept as junction/background;
* ``"skeleton"``: cells are the 4-connected components of the non-junction pixels; a frame
  drawn around the image is recognised and the cells along it are extended to the image
  edge (so that they count as cut by it); the region outside the tissue (a huge component
  on the image edge) and tiny fragments become 0;
* ``"raw"``: a seeded watershed on a ridge-enhanced image, with no downloaded weights
  (see :func:`segment_raw`); ``cell_diameter`` (px) is the one knob, estimated from the
  image's autocorrelation when not given.

Examples
--------
>>> import numpy as np
>>> from cvtinfer.io.images import ImageInput
>>> from cvtinfer.front.segmentation import segment
>>> sk = np.zeros((30, 30), bool); sk[10, :] = sk[:, 15] = True
>>> lab = segment(ImageInput.from_array(sk.astype(np.uint8) * 255, kind="skeleton"))
>>> int(lab.max())
4
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.fft import irfft2, next_fast_len, rfft2

from cvtinfer.errors import InputError
from cvtinfer.front._order import percentile, quantile
from cvtinfer.io.images import ImageInput

__all__ = ["segment", "segment_raw", "labels_from_skeleton", "clean_labels", "estimate_cell_diameter",
           "junction_sigma"]


def segment(img: ImageInput | np.ndarray, *, cell_diameter: float | None = None, return_info: bool = False
            ) -> np.ndarray | tuple[np.ndarray, dict]:
    """Turn an image into a label image (0 = junction/background, cells 1..K).

    Parameters
    ----------
    img : ImageInput or (H, W) ndarray
        From :func:`cvtinfer.io.images.read_image`; a bare array is wrapped with
        ``kind="auto"``.
    cell_diameter : float, optional
        Typical cell diameter in pixels (raw images only). ``None``: estimate it.
    return_info : bool, default False
        Also return a dict of what was done (estimated diameter, regions removed ...).

    Returns
    -------
    labels : (H, W) ndarray of int32
    info : dict
        Only with ``return_info=True``.

    Raises
    ------
    InputError
        Fewer than two cells found (a single label, a skeleton with no closed cells ...).
    """
    if not isinstance(img, ImageInput):
        img = ImageInput.from_array(img)
    where = img.path if img.path is not None else "<array>"
    if cell_diameter is not None and not (np.isfinite(cell_diameter) and cell_diameter > 0):
        raise InputError(f"cell_diameter must be a positive number of pixels, got {cell_diameter!r}", path=where)
    if cell_diameter is not None and cell_diameter > max(img.shape):
        # a cell larger than the image cannot give a network (and filters that large ran for
        # minutes, then asked for 414 GiB at cell_diameter=1e6 on a 170-px image)
        raise InputError(f"cell_diameter {cell_diameter:g} px is larger than the image "
                         f"({img.shape[0]}x{img.shape[1]} px); give the diameter of one cell in pixels",
                         path=where)
    if img.kind == "labels":
        labels, info = clean_labels(img.data)
    elif img.kind == "skeleton":
        labels, info = labels_from_skeleton(img.data)
    elif img.kind == "raw":
        labels, info = segment_raw(img.data, cell_diameter=cell_diameter)
    else:  # pragma: no cover - ImageInput guarantees the kind
        raise InputError(f"unknown image kind {img.kind!r}", path=where)
    n = int(labels.max())
    if n == 0:
        raise InputError(f"no cells found in the {img.kind} image", path=where)
    if n == 1:
        what = {"labels": "a single label", "skeleton": "no closed cells (one region)",
                "raw": "a single region"}[img.kind]
        raise InputError(f"{img.kind} image has {what}; a network needs many cells", path=where)
    info["n_regions"] = n
    if img.kind == "raw" and cell_diameter is not None:
        _check_given_diameter(img.data, float(cell_diameter), info)
    return (labels, info) if return_info else labels


def _check_given_diameter(image: np.ndarray, given: float, info: dict) -> None:
    """Warn (in ``info["warnings"]``) when a given cell diameter is far from the image's own.

    A diameter off by more than 2x either way over- or under-segments: cells are merged or
    split, and the observables describe the segmentation, not the tissue.
    """
    estimate = estimate_cell_diameter(np.asarray(image, dtype=np.float32))
    info["cell_diameter_image_estimate"] = round(float(estimate), 2)
    ratio = given / estimate
    if ratio > 2.0 or ratio < 0.5:
        info.setdefault("warnings", []).append(
            f"cell_diameter {given:g} px is {ratio:.1f}x the image's own estimate ({estimate:.0f} px): "
            "cells may be merged or split; check the overlay")


# ---------------------------------------------------------------------------- labels
def clean_labels(labels: np.ndarray) -> tuple[np.ndarray, dict]:
    """Relabel to 1..K in the order of the original values, keeping each label's largest 4-connected piece.

    Parameters
    ----------
    labels : (H, W) ndarray of int
        0 = junction or background.

    Returns
    -------
    labels : (H, W) int32
    info : dict
        ``split_pieces``: number of label pieces set to 0 because they were not the largest
        piece of their label.
    """
    from skimage.measure import label as cc_label

    lab = np.asarray(labels)
    if lab.max() > np.iinfo(np.int32).max:
        # label values are names, not counts: compress them (0 stays background) instead of
        # refusing a 16-label image whose ids start at 2**40
        uniq, inv = np.unique(lab, return_inverse=True)
        lab = inv.reshape(lab.shape) + (0 if uniq[0] == 0 else 1)
    comp = cc_label(lab, background=0, connectivity=1)
    n_comp = int(comp.max())
    if n_comp == 0:
        return np.zeros(lab.shape, np.int32), {"split_pieces": 0}
    flat_c = comp.ravel()
    flat_l = lab.ravel()
    size = np.bincount(flat_c, minlength=n_comp + 1)
    comp_label = np.zeros(n_comp + 1, dtype=np.int64)
    comp_label[flat_c] = flat_l
    # the largest piece of every label survives
    order = np.lexsort((-size[1:], comp_label[1:]))
    ids = np.arange(1, n_comp + 1)[order]
    first = np.concatenate([[True], comp_label[ids][1:] != comp_label[ids][:-1]])
    keep = np.zeros(n_comp + 1, dtype=bool)
    keep[ids[first]] = True
    # new labels follow the order of the original values (labels 1..K stay 1..K)
    kept = np.flatnonzero(keep)
    rank = np.argsort(np.argsort(comp_label[kept], kind="stable"), kind="stable")
    lut = np.zeros(n_comp + 1, dtype=np.int32)
    lut[kept] = (rank + 1).astype(np.int32)
    return lut[comp], {"split_pieces": int(n_comp - keep.sum())}


# ---------------------------------------------------------------------------- skeletons
def labels_from_skeleton(mask: np.ndarray, *, min_area: float | None = None) -> tuple[np.ndarray, dict]:
    """Cells of a junction skeleton (True = junction): 4-connected non-junction regions.

    Parameters
    ----------
    mask : (H, W) ndarray of bool
    min_area : float, optional
        Regions smaller than this (px) become junction. Default: 2 % of the median region
        area, at least 3 px.

    Returns
    -------
    labels : (H, W) int32
    info : dict
        ``frame`` (width of the frame found on each side), ``background_regions`` (regions
        on the image edge larger than 25 median regions or a quarter of the image, set to 0;
        only when there are at least 5 regions), ``tiny_regions`` (set to 0).
    """
    from scipy import ndimage as ndi

    junc = np.asarray(mask, dtype=bool)
    frame = _frame_width(junc)
    lab, n = ndi.label(~junc)  # 4-connectivity
    info: dict[str, Any] = {"frame": frame}
    if n == 0:
        return lab.astype(np.int32), info
    area = np.bincount(lab.ravel(), minlength=n + 1)
    area[0] = 0
    med = float(np.median(area[1:]))
    if min_area is None:
        min_area = max(3.0, 0.02 * med)
    tiny = area < min_area
    tiny[0] = False
    # background: regions touching the image edge (inside the frame) that are huge
    t, b, l, r = frame
    h, w = junc.shape
    edge_ids = np.unique(np.concatenate([lab[t, :], lab[h - 1 - b, :], lab[:, l], lab[:, w - 1 - r]]))
    edge = np.zeros(n + 1, dtype=bool)
    edge[edge_ids] = True
    edge[0] = False
    big_med = float(np.median(area[1:][~tiny[1:]])) if (~tiny[1:]).any() else med
    huge = edge & ((area > 25 * big_med) | (area > 0.25 * junc.size)) & (n >= 5)
    huge[0] = False
    drop = tiny | huge
    lut = np.zeros(n + 1, dtype=np.int32)
    keep = ~drop
    keep[0] = False
    lut[keep] = np.arange(1, int(keep.sum()) + 1, dtype=np.int32)
    out = lut[lab]
    info.update(background_regions=int(huge.sum()), tiny_regions=int(tiny.sum()))
    if any(frame):
        out = _extend_over_frame(out, frame)
    return out, info


def _frame_width(junc: np.ndarray) -> tuple[int, int, int, int]:
    """Width (px) of a frame of junction pixels along the top, bottom, left and right edges."""

    def width(lines) -> int:
        k = 0
        for line in lines:
            if line.mean() >= 0.98 and k < 5:
                k += 1
            else:
                break
        return k

    return (width(junc), width(junc[::-1]), width(junc.T), width(junc.T[::-1]))


def _extend_over_frame(labels: np.ndarray, frame: tuple[int, int, int, int]) -> np.ndarray:
    """Copy the labels just inside a frame onto the frame, so that those cells reach the edge."""
    out = labels.copy()
    t, b, l, r = frame
    h, w = out.shape
    if t:
        out[:t, :] = out[t, :][None, :]
    if b:
        out[h - b:, :] = out[h - 1 - b, :][None, :]
    if l:
        out[:, :l] = out[:, l][:, None]
    if r:
        out[:, w - r:] = out[:, w - 1 - r][:, None]
    return out


# ---------------------------------------------------------------------------- raw stains
def estimate_cell_diameter(image: np.ndarray) -> float:
    """Typical cell diameter (px) of a junction image, from its radial autocorrelation.

    The ridge (junction) signal of a polygonal network is correlated with itself at the
    typical distance between opposite junctions of a cell: the first maximum of the
    radially averaged autocorrelation after its first minimum.

    Parameters
    ----------
    image : (H, W) ndarray of float
        Raw intensities (bright junctions).

    Returns
    -------
    float
        Estimated diameter, clipped to [4, min(H, W) / 2] (lags up to 256 px are searched).
    """
    return _diameter_of_normalised(_normalise(np.asarray(image, dtype=np.float32)))


def _diameter_of_normalised(x: np.ndarray) -> float:
    """:func:`estimate_cell_diameter` of an image already passed through :func:`_normalise`."""
    h, w = x.shape
    rmax = int(min(256, min(h, w) // 2))
    ridge = _ridge(x, 1.5)
    r = ridge - ridge.mean()
    # zero-padding by at least rmax keeps lags up to rmax free of wrap-around; padding on to a
    # size with small prime factors changes no lag but halves the cost (float32, one thread)
    shape = (next_fast_len(h + rmax, real=True), next_fast_len(w + rmax, real=True))
    ac = irfft2(np.abs(rfft2(r, s=shape, workers=1)) ** 2, s=shape, workers=1)
    win = np.concatenate([ac[: rmax + 1], ac[-rmax:]], axis=0)
    win = np.concatenate([win[:, : rmax + 1], win[:, -rmax:]], axis=1)
    win = np.fft.fftshift(win, axes=(0, 1))  # zero lag at (rmax, rmax)
    yy, xx = np.ogrid[-rmax:rmax + 1, -rmax:rmax + 1]
    rad = np.sqrt(yy * yy + xx * xx)
    sel = rad < rmax
    ri = np.round(rad[sel]).astype(np.int64)
    prof = np.bincount(ri, win[sel], rmax + 1) / np.maximum(np.bincount(ri, minlength=rmax + 1), 1)
    if not prof[0] > 0:  # no ridge signal at all (e.g. a plane that is flat after normalising)
        return float(np.clip(min(h, w) / 8, 4, min(h, w) / 2))
    prof = prof / prof[0]
    prof = np.convolve(prof, np.ones(3) / 3.0, mode="same")
    # first local minimum, then the highest value after it (up to 4x that radius)
    d = np.diff(prof[1:])
    mins = np.flatnonzero((d[:-1] < 0) & (d[1:] >= 0)) + 2
    if mins.size == 0:
        return float(np.clip(min(h, w) / 8, 4, min(h, w) / 2))
    m0 = int(mins[0])
    peak = m0 + int(np.argmax(prof[m0:min(rmax, 4 * m0 + 1)]))
    return float(np.clip(peak, 4, min(h, w) / 2))


def junction_sigma(image: np.ndarray, *, sigmas: tuple[float, ...] = (1.0, 1.25, 1.5, 2.0, 2.5, 3.0)) -> float:
    """Width scale (px) of the junction lines: the scale of the strongest normalised ridge response.

    For a bright line with a Gaussian profile of s.d. ``s``, the ridge strength
    ``sigma**1.5 * max(0, -λ_min)`` (Lindeberg's γ = 3/4 normalisation) peaks at
    ``sigma = s``; the response is averaged over the junction centre lines of a central crop
    (at most 512 x 512 px; the strongest 2 % of the response at sigma = 2) and the best of
    ``sigmas`` is returned.

    Parameters
    ----------
    image : (H, W) ndarray of float
        Background-corrected intensities (bright junctions).
    sigmas : tuple of float
        Candidate scales, px.

    Returns
    -------
    float
    """
    import cv2

    img = np.asarray(image, dtype=np.float32)
    h, w = img.shape
    ch, cw = min(h, 512), min(w, 512)
    crop = np.ascontiguousarray(img[(h - ch) // 2:(h - ch) // 2 + ch, (w - cw) // 2:(w - cw) // 2 + cw])
    def response(s, where=None):
        g = _blur(crop, s)
        hrr = cv2.Sobel(g, cv2.CV_32F, 0, 2, ksize=3, borderType=cv2.BORDER_REFLECT)
        hcc = cv2.Sobel(g, cv2.CV_32F, 2, 0, ksize=3, borderType=cv2.BORDER_REFLECT)
        hrc = cv2.Sobel(g, cv2.CV_32F, 1, 1, ksize=3, borderType=cv2.BORDER_REFLECT)
        if where is not None:  # elementwise, so the same values on the pixels scored only
            hrr, hcc, hrc = hrr[where], hcc[where], hrc[where]
        lam = 0.5 * (hrr + hcc) - np.sqrt(0.25 * (hrr - hcc) ** 2 + hrc * hrc)
        return np.maximum(0.0, -lam) * np.float32(s**1.5)

    # score every scale on the same pixels, the junction centre lines found at a middle
    # scale, so that noise (strongest at the smallest scale) does not pick the scale
    s_ref = min(sigmas, key=lambda v: abs(v - 2.0))
    ref = response(s_ref)
    mask = ref >= quantile(ref, 0.98)
    scores = {s: float((ref[mask] if s == s_ref else response(s, mask)).mean()) for s in sigmas}
    best_s = max(scores, key=scores.get)
    return float(best_s)


def _normalise(img: np.ndarray) -> np.ndarray:
    lo, hi = percentile(img[:: max(1, img.shape[0] // 512), :: max(1, img.shape[1] // 512)], [0.5, 99.8])
    if hi <= lo:
        hi = lo + 1.0
    return np.clip((img - lo) / (hi - lo), 0.0, 1.0).astype(np.float32)


def _blur(img: np.ndarray, sigma: float) -> np.ndarray:
    import cv2

    if sigma <= 0:
        return img
    return cv2.GaussianBlur(img, (0, 0), sigmaX=float(sigma), sigmaY=float(sigma), borderType=cv2.BORDER_REFLECT)


def _ridge(img: np.ndarray, sigma: float) -> np.ndarray:
    """Bright-ridge strength: ``max(0, -λ_min)`` of the scale-normalised Hessian at ``sigma``."""
    import cv2

    s = _blur(img, sigma)
    hrr = cv2.Sobel(s, cv2.CV_32F, 0, 2, ksize=3, borderType=cv2.BORDER_REFLECT)
    hcc = cv2.Sobel(s, cv2.CV_32F, 2, 0, ksize=3, borderType=cv2.BORDER_REFLECT)
    hrc = cv2.Sobel(s, cv2.CV_32F, 1, 1, ksize=3, borderType=cv2.BORDER_REFLECT)
    tr = 0.5 * (hrr + hcc)
    disc = np.sqrt(0.25 * (hrr - hcc) ** 2 + hrc * hrc)
    lam_min = tr - disc
    return np.maximum(0.0, -lam_min) * np.float32(sigma * sigma)


def segment_raw(image: np.ndarray, *, cell_diameter: float | None = None, seed_spacing: float = 0.25,
                seed_smoothing: float = 1.0 / 6.0, weak_boundary: float = 0.0, ridge_sigma: float | None = None
                ) -> tuple[np.ndarray, dict]:
    """Segment a raw junction micrograph by a seeded watershed on its ridge image.

    Steps: robust normalisation; illumination correction (subtract a Gaussian background of
    width ``cell_diameter`` and divide by the local contrast); ridge enhancement (Hessian at
    the junction scale, measured by :func:`junction_sigma`); seeds at the minima of the ridge image
    smoothed at ``d / 6``, at least ``d / 4`` apart; a 4-connected watershed on the ridge
    image; optionally, regions split by a boundary without ridge signal are merged; regions
    smaller than 15 % of a typical cell are merged into the neighbour they share most boundary
    with, and regions larger than 8 typical cells set to 0 (background or failure).

    Parameters
    ----------
    image : (H, W) ndarray of float
        Bright junctions on a dark background.
    cell_diameter : float, optional
        Typical cell diameter (px); estimated with :func:`estimate_cell_diameter` if None.
    ridge_sigma : float, optional
        Scale (px) of the Hessian ridge filter; default: the junction width measured by
        :func:`junction_sigma`.
    seed_spacing, seed_smoothing : float, default 1/4 and 1/6
        Minimum seed distance and smoothing of the ridge image before seeding, in units of
        the cell diameter (1/3 lost 11 % of the cells of a rendered Lloyd-1 Voronoi tiling,
        1/4 loses 5 %, with the same vertex-model and MDCK results).
    weak_boundary : float, default 0 (off)
        Merge neighbouring regions whose shared boundary has less than this fraction of the
        median boundary ridge strength (false splits). For tissues with very unequal cell
        sizes, denser seeds plus merging (``seed_spacing=0.2, seed_smoothing=0.125,
        weak_boundary=0.35``) keep more small cells; on the MDCK images the defaults match
        the published polygons better (74-80 % vs 70 % of cells with the same side count).

    Returns
    -------
    labels : (H, W) int32
        Touching cells (no junction pixels), 0 for background.
    info : dict
        ``cell_diameter``, ``cell_diameter_estimated``, ``ridge_sigma``, ``seeds``,
        ``tiny_merged``, ``huge_removed``, and ``vertex_exclusion`` (``0.5 + ridge_sigma``,
        to pass to :func:`cvtinfer.front.labels.network_from_labels`).
    """
    from cvtinfer.front._seg_kernels import watershed_levels

    img = np.asarray(image, dtype=np.float32)
    estimated = cell_diameter is None
    x = _normalise(img)
    d = _diameter_of_normalised(x) if estimated else float(cell_diameter)
    x = x - _blur_large(x, d)
    scale = np.sqrt(_blur_large(x * x, d)) + 1e-3
    x = x / scale
    sr = junction_sigma(x) if ridge_sigma is None else float(ridge_sigma)
    ridge = _ridge(x, sr)
    ridge /= max(float(percentile(ridge, 99.5)), 1e-6)
    np.clip(ridge, 0, 1, out=ridge)
    smooth = _blur(ridge, d * seed_smoothing)
    seeds = _local_minima(smooth, max(2, int(round(d * seed_spacing))))
    n_levels = 1024
    elev = np.ascontiguousarray((_blur(ridge, 0.5 * sr) * (n_levels - 1)).clip(0, n_levels - 1).astype(np.int32))
    labels = watershed_levels(elev, seeds.copy(), n_levels)
    a_cell = np.pi * d * d / 4.0
    n_weak = 0
    if weak_boundary > 0:
        labels, n_weak = _merge_weak(labels, ridge, weak_boundary)
    labels, n_tiny = _merge_tiny(labels, 0.15 * a_cell)
    area = np.bincount(labels.ravel())
    huge = np.flatnonzero(area > 8 * a_cell)
    huge = huge[huge > 0]
    # relabel 1..K (watershed basins grow from one seed pixel, so each is one 4-connected piece)
    keep = area > 0
    keep[0] = False
    keep[huge] = False
    lut = np.zeros(area.size, dtype=np.int32)
    lut[keep] = np.arange(1, int(keep.sum()) + 1, dtype=np.int32)
    labels = lut[labels]
    info = {"cell_diameter": round(d, 2), "cell_diameter_estimated": estimated, "ridge_sigma": round(sr, 2),
            "vertex_exclusion": round(0.5 + sr, 2),
            "seeds": int(seeds.max()), "weak_merged": n_weak, "tiny_merged": n_tiny, "huge_removed": int(huge.size)}
    return labels, info


def _blur_large(img: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian blur at a large ``sigma``, computed on a copy downsampled by ~sigma/4."""
    import cv2

    f = int(max(1, sigma // 4))
    if f == 1:
        return _blur(img, sigma)
    h, w = img.shape
    small = cv2.resize(img, (max(1, w // f), max(1, h // f)), interpolation=cv2.INTER_AREA)
    small = _blur(small, sigma / f)
    return cv2.resize(small, (w, h), interpolation=cv2.INTER_LINEAR)


def _merge_weak(labels: np.ndarray, ridge: np.ndarray, fraction: float) -> tuple[np.ndarray, int]:
    """Merge neighbouring regions whose shared boundary carries little ridge signal.

    The strength of a boundary is the mean, over its pixel pairs, of the larger ridge value
    of the two pixels; boundaries weaker than ``fraction`` times the median boundary strength
    are false splits (no junction there) and their two regions are merged.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    n = int(labels.max()) + 1
    a = np.concatenate([labels[:, 1:].ravel(), labels[1:, :].ravel()])
    b = np.concatenate([labels[:, :-1].ravel(), labels[:-1, :].ravel()])
    r = np.maximum(np.concatenate([ridge[:, 1:].ravel(), ridge[1:, :].ravel()]),
                   np.concatenate([ridge[:, :-1].ravel(), ridge[:-1, :].ravel()]))
    sel = (a != b) & (a > 0) & (b > 0)
    a, b, r = a[sel], b[sel], r[sel]
    if a.size == 0:
        return labels, 0
    lo, hi = np.minimum(a, b).astype(np.int64), np.maximum(a, b).astype(np.int64)
    key = lo * n + hi
    uk, inv, cnt = np.unique(key, return_inverse=True, return_counts=True)
    strength = np.bincount(inv, r) / cnt
    # short contacts (a few pixels at a vertex) say nothing about a junction
    long_enough = cnt >= 4
    if not long_enough.any():
        return labels, 0
    weak = long_enough & (strength < fraction * np.median(strength[long_enough]))
    if not weak.any():
        return labels, 0
    g = coo_matrix((np.ones(int(weak.sum())), (uk[weak] // n, uk[weak] % n)), shape=(n, n))
    _, comp = connected_components(g, directed=False)
    # representative: the smallest label of each component; 0 stays 0
    rep = np.full(comp.max() + 1, n, dtype=np.int64)
    np.minimum.at(rep, comp, np.arange(n))
    lut = rep[comp].astype(labels.dtype)
    lut[0] = 0
    return lut[labels], int(weak.sum())


def _merge_tiny(labels: np.ndarray, min_area: float) -> tuple[np.ndarray, int]:
    """Give every region smaller than ``min_area`` to the neighbour it shares most boundary with."""
    area = np.bincount(labels.ravel())
    tiny = (area < min_area) & (area > 0)
    tiny[0] = False
    n_tiny = int(tiny.sum())
    if not n_tiny:
        return labels, 0
    a = np.concatenate([labels[:, 1:].ravel(), labels[1:, :].ravel()])
    b = np.concatenate([labels[:, :-1].ravel(), labels[:-1, :].ravel()])
    diff = a != b
    a, b = a[diff], b[diff]
    sel = tiny[a] & (b > 0)
    src = np.concatenate([a[sel], b[tiny[b] & (a > 0)]])
    dst = np.concatenate([b[sel], a[tiny[b] & (a > 0)]])
    if src.size == 0:
        return labels, 0
    key = src.astype(np.int64) * (area.size + 1) + dst
    uk, cnt = np.unique(key, return_counts=True)
    s_, d_ = uk // (area.size + 1), uk % (area.size + 1)
    # for every tiny region the neighbour with the largest contact (ties: larger label)
    order = np.lexsort((d_, cnt, s_))
    s_, d_ = s_[order], d_[order]
    last = np.concatenate([s_[1:] != s_[:-1], [True]])
    lut = np.arange(area.size, dtype=labels.dtype)
    lut[s_[last]] = d_[last]
    # a tiny region may be given to another tiny one: follow the chain a few steps
    for _ in range(4):
        lut = lut[lut]
    return lut[labels], n_tiny


def _local_minima(img: np.ndarray, min_distance: int) -> np.ndarray:
    """Seeds (labelled 1..n) at local minima of ``img`` at least ``min_distance`` apart."""
    import cv2
    from scipy import ndimage as ndi

    k = 2 * min_distance + 1
    kernel = np.ones((k, k), np.uint8)
    mn = cv2.erode(img, kernel, borderType=cv2.BORDER_REFLECT)
    is_min = img <= mn
    lab, n = ndi.label(is_min, structure=np.ones((3, 3)))
    if n == 0:
        return np.zeros(img.shape, np.int32)
    # one seed pixel per plateau: its centre of mass, snapped to a plateau pixel
    idx = np.flatnonzero(lab.ravel())
    labs = lab.ravel()[idx]
    order = np.argsort(labs, kind="stable")
    idx, labs = idx[order], labs[order]
    first = np.flatnonzero(np.concatenate([[True], labs[1:] != labs[:-1]]))
    pick = idx[first]
    seeds = np.zeros(img.size, np.int32)
    seeds[pick] = np.arange(1, pick.size + 1, dtype=np.int32)
    return seeds.reshape(img.shape)
