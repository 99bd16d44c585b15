"""Reading junction images: label masks, skeletons and raw stains, with kind detection.

:func:`read_image` turns any file the front end accepts (see ``docs/inputs.md``) into one
2-D array and says what it is:

* ``"labels"``: an integer label image (0 = junction or background, cells > 0), e.g. a
  Cellpose ``*_cp_masks.png`` or an EpiTools segmentation where every pixel is a cell;
* ``"skeleton"``: a binary junction mask (white junctions on black, 1 px or thicker,
  with or without a frame), e.g. Tissue Analyzer's ``handCorrection.tif``;
* ``"raw"``: a micrograph of a junction stain (8/16-bit or float; channels and z-stacks
  are reduced to one plane with ``channel`` and ``project``).

With ``kind="auto"`` the kind is decided from the pixel values (:func:`detect_kind`) and the
reason is kept in :attr:`ImageInput.reason` so that it can be shown to the user. Every
problem with a file raises :class:`~cvtinfer.errors.InputError` with a one-line message
that starts with the file name.

Examples
--------
>>> import numpy as np, tifffile, tempfile, os
>>> from cvtinfer.io.images import read_image
>>> lab = np.repeat(np.repeat(np.arange(1, 17, dtype=np.uint16).reshape(4, 4), 8, 0), 8, 1)
>>> path = os.path.join(tempfile.mkdtemp(), "cells.tif")
>>> tifffile.imwrite(path, lab)
>>> img = read_image(path)
>>> img.kind, img.data.shape
('labels', (32, 32))
"""

from __future__ import annotations

import contextlib
import logging
import os
import re
import struct
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cvtinfer.errors import InputError

__all__ = ["ImageInput", "read_image", "read_frames", "read_pixel_size", "probe_axes", "detect_kind", "KINDS",
           "PROJECTIONS"]

KINDS = ("raw", "labels", "skeleton")
PROJECTIONS = ("max", "mean", "none")

_TIFF_SUFFIXES = {".tif", ".tiff"}
_PIL_SUFFIXES = {".png", ".jpg", ".jpeg", ".bmp", ".gif", ".webp"}
_TA_NAMES = ("handCorrection.tif", "handCorrection.tiff", "handCorrection.png")

#: Largest image plane accepted, in pixels (8192 x 8192). Analysing a raw image takes about
#: 110 bytes per pixel at its peak (measured on 3.3 M pixels, see docs/robustness.md), so this
#: keeps one image under ~7 GiB. Override with the environment variable CVTINFER_MAX_PIXELS.
MAX_PIXELS = 8192 * 8192
#: Largest decoded file content (all planes and channels) read into memory, in bytes.
MAX_FILE_BYTES = 4 << 30


@contextlib.contextmanager
def _quiet_tifffile():
    """tifffile logs (rather than raises) about damaged headers; cvtinfer reports them itself."""
    log = logging.getLogger("tifffile")
    level = log.level
    log.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        log.setLevel(level)


def _check_size(shape: tuple[int, ...], itemsize: int, path: Any, *, planes_shape: tuple[int, ...] | None = None,
                n_items: int | None = None) -> None:
    """Refuse, before any allocation, arrays whose declared size is beyond the memory bound."""
    max_px = int(os.environ.get("CVTINFER_MAX_PIXELS", MAX_PIXELS))
    n_items = int(np.prod(shape, dtype=np.float64)) if n_items is None else n_items
    total = n_items * int(itemsize)
    plane = planes_shape if planes_shape is not None else shape[-2:]
    n_px = int(np.prod(plane, dtype=np.float64))
    if n_px > max_px or total > max(MAX_FILE_BYTES, max_px * 16):
        raise InputError(
            f"image is too large: declared shape {tuple(int(x) for x in shape)} ({total / 2**30:.1f} GiB decoded); "
            f"cvtinfer reads planes of at most {max_px} pixels (set CVTINFER_MAX_PIXELS to raise it) - "
            "crop or downsample the image first", path=path)


@dataclass(frozen=True)
class ImageInput:
    """One input image reduced to a single 2-D plane, with its kind.

    Attributes
    ----------
    data : (H, W) ndarray
        ``int64`` labels (kind ``"labels"``), ``bool`` junction mask with True on the
        junctions (kind ``"skeleton"``) or ``float32`` intensities (kind ``"raw"``).
    kind : {"raw", "labels", "skeleton"}
    path : pathlib.Path or None
        The file that was read (for a Tissue Analyzer folder: its ``handCorrection`` file).
    reason : str
        Why this kind was chosen, in words a user can check.
    info : dict
        Provenance of the plane: original dtype, shape and axes, channel and projection
        used, notes on oddities (short TIFF stacks, inverted skeletons, frames ...).
    """

    data: np.ndarray
    kind: str
    path: Path | None = None
    reason: str = ""
    info: dict = field(default_factory=dict)

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W) of the plane."""
        return tuple(self.data.shape)  # type: ignore[return-value]

    @property
    def name(self) -> str:
        """The file name, or ``"<array>"`` for in-memory images."""
        return "<array>" if self.path is None else self.path.name

    @classmethod
    def from_array(cls, data: Any, *, kind: str = "auto", path: str | os.PathLike | None = None) -> "ImageInput":
        """Wrap an in-memory 2-D array, detecting or checking its kind like :func:`read_image`.

        Parameters
        ----------
        data : (H, W) array_like
        kind : {"auto", "raw", "labels", "skeleton"}
        path : path-like, optional
            Only used to name the array in error messages.
        """
        p = None if path is None else Path(path)
        arr = np.asarray(data)
        if arr.ndim != 2:
            raise InputError(f"expected a 2-D image, got shape {arr.shape}", path=p or "<array>")
        _check_size(arr.shape, arr.itemsize, p or "<array>")
        info = {"dtype": str(arr.dtype), "shape": list(arr.shape), "axes": "YX"}
        return _finish(arr, kind, p, info, hint=None)


# ---------------------------------------------------------------------------- public entry
def read_image(
    path: str | os.PathLike,
    *,
    kind: str = "auto",
    channel: int | None = None,
    project: str = "max",
    axes: str | None = None,
    frame: int | None = None,
) -> ImageInput:
    """Read a label image, junction skeleton or raw junction micrograph.

    Parameters
    ----------
    path : str or os.PathLike
        TIFF (incl. ImageJ and OME-TIFF), PNG/JPEG/BMP, a NumPy ``.npy`` array (Cellpose
        ``*_seg.npy`` only if it is not pickled), or a Tissue Analyzer image / folder (the
        folder's ``handCorrection.tif|png`` is used as the skeleton).
    kind : {"auto", "raw", "labels", "skeleton"}, default "auto"
        What the image shows. ``"auto"`` decides from the pixel values and refuses, with
        advice, when it cannot tell.
    channel : int, optional
        Channel index for multi-channel images (C or RGB samples axis). ``None``: pick the
        channel with the most ridge-like (junction) signal, or the only non-empty one.
    project : {"max", "mean", "none"}, default "max"
        How to reduce a z-stack to one plane. ``"none"`` refuses stacks.
    axes : str, optional
        What the array's axes are, e.g. ``"TYX"`` or ``"ZCYX"`` (letters T, Z, C, S, Y, X),
        for files that do not say (``.npy``, plain multi-page TIFFs) or say it wrongly; one
        letter per axis, with or without the axes of length 1. Overrides the file's axes.
    frame : int, optional
        For a time-lapse (a T axis with several frames): the frame to read. A time-lapse
        without ``frame`` is refused (see :func:`read_frames` for all of them).

    Returns
    -------
    ImageInput
        ``info["pixel_size"]`` says what the file's metadata give as pixel size
        (:func:`read_pixel_size`).

    Raises
    ------
    InputError
        Missing, empty, truncated or non-image file; pickled ``.npy``; uniform, 1x1 or
        all-NaN image; bad ``channel``/``project``/``axes``; a stack whose extra axes the file
        does not name; ambiguous kind under ``"auto"``.
    """
    path, arr, axes_, info, hint = _open(path, kind=kind, project=project, channel=channel, axes=axes)
    arr, axes_ = _frame_of(arr, axes_, info, frame=frame, path=path)
    plane, info = _reduce(arr, axes_, info, channel=channel, project=project, path=path, kind=kind)
    return _finish(plane, kind, path, info, hint=hint)


def read_frames(
    path: str | os.PathLike,
    *,
    kind: str = "auto",
    channel: int | None = None,
    project: str = "max",
    axes: str | None = None,
) -> list[ImageInput]:
    """Read every frame of a time-lapse (a file with a T axis) as one :class:`ImageInput` each.

    The kind and the junction channel are decided on the first frame and used for all
    frames, so that the frames of one movie are read alike. A file without a T axis gives
    one frame.

    Parameters
    ----------
    path, kind, channel, project, axes
        As in :func:`read_image`.

    Returns
    -------
    list of ImageInput
        In time order; ``info["frame"]`` is the frame index.
    """
    path, arr, axes_, info, hint = _open(path, kind=kind, project=project, channel=channel, axes=axes)
    if "T" not in axes_ or arr.shape[axes_.index("T")] == 1:
        arr, axes_ = _frame_of(arr, axes_, info, frame=0 if "T" in axes_ else None, path=path)
        plane, info1 = _reduce(arr, axes_, info, channel=channel, project=project, path=path, kind=kind)
        return [_finish(plane, kind, path, dict(info1, frame=0), hint=hint)]
    n = arr.shape[axes_.index("T")]
    out: list[ImageInput] = []
    for t in range(n):
        a, ax = _frame_of(arr, axes_, info, frame=t, path=path)
        plane, info_t = _reduce(a, ax, info, channel=channel, project=project, path=path, kind=kind)
        img = _finish(plane, kind, path, dict(info_t, frame=t), hint=hint)
        if t == 0:  # later frames are read like the first
            kind = img.kind
            if "channel" in img.info:
                channel = int(img.info["channel"])
        out.append(img)
    return out


def probe_axes(path: str | os.PathLike, *, axes: str | None = None) -> dict:
    """Axes and shape of a file without decoding its pixels (for TIFF and ``.npy``).

    Returns
    -------
    dict
        ``axes`` (singleton axes dropped, unnamed ones as ``Q``), ``shape``, ``n_frames``
        (length of the T axis, 1 without one) and ``named`` (False when the file did not name
        its extra axes).
    """
    path = Path(path)
    path, _ = _resolve_tissue_analyzer(path)
    shape: tuple[int, ...] | None = None
    file_axes = None
    try:
        if path.suffix.lower() in _TIFF_SUFFIXES:
            import tifffile

            with _quiet_tifffile(), tifffile.TiffFile(path) as tf:
                series = tf.series[0]
                shape, file_axes = tuple(series.shape), series.axes
                if int(np.prod(shape, dtype=np.float64)) > int(np.prod(tf.pages[0].shape, dtype=np.float64)) * len(tf.pages):
                    shape, file_axes = tuple(tf.pages[0].shape), None  # header claims pages that do not exist
        elif path.suffix.lower() == ".npy":
            with open(path, "rb") as fh:
                version = np.lib.format.read_magic(fh)
                read_header = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                               else np.lib.format.read_array_header_2_0)
                shape = tuple(read_header(fh)[0])
    except Exception:  # noqa: BLE001 - unreadable headers are reported by read_image
        shape = None
    if shape is None or len(shape) < 2:
        return {"axes": "YX", "shape": shape, "n_frames": 1, "named": True}
    if axes is not None:
        file_axes = _user_axes(axes, shape, path)
    elif file_axes is None or len(file_axes) != len(shape):
        file_axes = _guess_axes(shape)
    keep = [i for i, a in enumerate(file_axes) if shape[i] > 1 or a in "YX"]
    ax = "".join(file_axes[i] for i in keep)
    shp = tuple(shape[i] for i in keep)
    return {"axes": ax, "shape": shp, "n_frames": shp[ax.index("T")] if "T" in ax else 1,
            "named": not any(a not in _NAMED for a in ax)}


def _open(path: Any, *, kind: str, project: str, channel: Any, axes: str | None):
    """Validate the options, read the file and name its axes (singletons dropped)."""
    if kind not in ("auto",) + KINDS:
        raise InputError(f"unknown kind {kind!r}; expected one of auto, raw, labels, skeleton", path=path)
    if project not in PROJECTIONS:
        raise InputError(f"unknown projection {project!r}; expected one of max, mean, none", path=path)
    if channel is not None and (not isinstance(channel, (int, np.integer)) or isinstance(channel, bool)):
        raise InputError(f"channel must be an integer index, got {channel!r}", path=path)
    path = Path(path)
    path, hint = _resolve_tissue_analyzer(path)
    if not path.exists():
        raise InputError("no such file", path=path)
    if path.is_dir():
        raise InputError(
            "is a folder, not an image (a Tissue Analyzer folder needs handCorrection.tif or .png inside)",
            path=path,
        )
    if path.stat().st_size == 0:
        raise InputError("file is empty (0 bytes)", path=path)
    arr, file_axes, info = _load(path)
    if hint is None:
        hint = _name_hint(path)
    if arr.ndim < 2:
        raise InputError(f"holds a {arr.ndim}-D array (shape {arr.shape}); an image needs two axes (rows, columns)",
                         path=path)
    if arr.size == 0:
        raise InputError(f"holds no pixels (array shape {arr.shape})", path=path)
    if axes is not None:
        file_axes = _user_axes(axes, arr.shape, path)
        info["axes_given"] = file_axes
    arr, file_axes = _drop_singletons(arr, file_axes.upper() if len(file_axes) == arr.ndim else _guess_axes(arr.shape))
    info["pixel_size"] = read_pixel_size(path) if path.suffix.lower() in _TIFF_SUFFIXES else _NO_PIXEL_SIZE
    return path, arr, file_axes, info, hint


def _drop_singletons(arr: np.ndarray, axes: str) -> tuple[np.ndarray, str]:
    """Drop axes of length 1, but never Y or X."""
    keep = [i for i, a in enumerate(axes) if arr.shape[i] > 1 or a in "YX"]
    return arr.reshape([arr.shape[i] for i in keep]), "".join(axes[i] for i in keep)


#: Axis letters cvtinfer knows what to do with (tifffile's codes): time, depth, channel,
#: colour sample, rows, columns. Any other letter (Q, I: unnamed) must be named by the user.
_NAMED = "TZCSYX"


def _user_axes(axes: Any, shape: tuple[int, ...], path: Any) -> str:
    """Check an ``--axes`` string against the array's shape (with or without its singletons)."""
    if not isinstance(axes, str) or not axes:
        raise InputError(f"axes must be a string such as 'TYX', got {axes!r}", path=path)
    ax = axes.strip().upper()
    bad = sorted(set(ax) - set(_NAMED))
    if bad or len(set(ax)) != len(ax) or "Y" not in ax or "X" not in ax:
        raise InputError(f"--axes {axes!r}: use each of the letters T, Z, C, S, Y, X at most once, with Y and X "
                         "(for example TYX, ZCYX, TZYX)", path=path)
    if len(ax) == len(shape):
        return ax
    non_single = [i for i, n in enumerate(shape) if n > 1]
    if len(ax) == len(non_single):  # the user named only the axes longer than 1
        full = ["Q"] * len(shape)
        for letter, i in zip(ax, non_single):
            full[i] = letter
        return "".join(full)
    raise InputError(f"--axes {axes!r} names {len(ax)} axes, but the array has {len(shape)} "
                     f"(shape {tuple(int(s) for s in shape)})", path=path)


def _frame_of(arr: np.ndarray, axes: str, info: dict, *, frame: int | None, path: Path) -> tuple[np.ndarray, str]:
    """One time point of an array with named axes (the array itself when it has no T axis)."""
    if "T" not in axes:
        if frame not in (None, 0):
            raise InputError(f"frame {frame} asked for, but the image has no time axis (axes {axes})", path=path)
        return arr, axes
    nt = arr.shape[axes.index("T")]
    if frame is None:
        raise InputError(
            f"is a time-lapse of {nt} frames (axes {axes}, shape {arr.shape}); analyse every frame with "
            "`cvtinfer analyze --timelapse` (cvtinfer.timelapse.analyze_movie), or pick one with frame=K",
            path=path)
    if not isinstance(frame, (int, np.integer)) or isinstance(frame, bool) or not -nt <= frame < nt:
        raise InputError(f"frame {frame!r} is out of range: the time-lapse has {nt} frames (0..{nt - 1})", path=path)
    info["time"] = f"frame {int(frame) % nt} of {nt}"
    return np.take(arr, int(frame), axis=axes.index("T")), axes.replace("T", "")


# ---------------------------------------------------------------------------- pixel size
_NO_PIXEL_SIZE: dict = {"um": None, "source": None, "note": "no pixel size in the file's metadata"}

#: Length units found in ImageJ headers and OME-XML, in µm.
_UNIT_UM = {"µm": 1.0, "um": 1.0, "micron": 1.0, "microns": 1.0, "micrometer": 1.0, "micrometre": 1.0,
            "\u03bcm": 1.0, "nm": 1e-3, "nanometer": 1e-3, "mm": 1e3, "millimeter": 1e3, "cm": 1e4,
            "centimeter": 1e4, "m": 1e6, "meter": 1e6, "å": 1e-4, "angstrom": 1e-4, "pm": 1e-6}
#: Plausible light-microscopy pixel sizes (µm): anything outside is a placeholder or a mistake.
PIXEL_SIZE_RANGE_UM = (0.01, 50.0)


def read_pixel_size(path: str | os.PathLike) -> dict:
    """The pixel size a TIFF's metadata give, where it came from, or why it was refused.

    Read from OME-XML ``PhysicalSizeX/Y`` (with their units) and from the ImageJ header's
    ``unit`` with the TIFF ``XResolution/YResolution`` tags (pixels per unit). Refused, with the
    reason in ``note``: non-square pixels, sources that disagree, sizes outside
    :data:`PIXEL_SIZE_RANGE_UM`, and recognisable placeholders — an OME size of exactly 1 µm
    (the default of many writers; EpiTools' files say 1.0 µm while their ImageJ unit is cm), an
    ImageJ unit of ``cm``/``inch``/``pixel``, and bare TIFF resolutions (dots per inch, e.g. 72).

    Parameters
    ----------
    path : str or os.PathLike
        A TIFF file (other files have no such metadata: ``um`` is None).

    Returns
    -------
    dict
        ``um`` (float µm per pixel, or None), ``source`` (``"OME-XML PhysicalSizeX/Y"``,
        ``"ImageJ resolution (unit ...)"`` or None) and ``note`` (what was found or refused).

    Examples
    --------
    >>> import numpy as np, tifffile, tempfile, os
    >>> p = os.path.join(tempfile.mkdtemp(), "a.tif")
    >>> tifffile.imwrite(p, np.zeros((8, 8), np.uint8), imagej=True, resolution=(1 / 0.25, 1 / 0.25),
    ...                  metadata={"unit": "um"})
    >>> read_pixel_size(p)["um"], read_pixel_size(p)["source"]
    (0.25, 'ImageJ resolution (unit um)')
    """
    import tifffile

    try:
        with _quiet_tifffile(), tifffile.TiffFile(path) as tf:
            page = tf.pages[0]
            ome = tf.ome_metadata if tf.is_ome else None
            ij = tf.imagej_metadata if tf.is_imagej else None
            xres, yres = page.tags.get("XResolution"), page.tags.get("YResolution")
            xres = _ratio(xres.value) if xres is not None else None
            yres = _ratio(yres.value) if yres is not None else None
    except Exception:  # noqa: BLE001 - unreadable metadata means no pixel size; read_image reports the file
        return dict(_NO_PIXEL_SIZE)
    found: list[tuple[float, str]] = []
    refused: list[str] = []
    if ome:
        _ome_size(ome, found, refused)
    if ij is not None:
        _imagej_size(ij, xres, yres, found, refused)
    if found:
        values = [v for v, _ in found]
        if max(values) > 1.01 * min(values):
            pretty = "; ".join(f"{s}: {v:g} µm" for v, s in found)
            return {"um": None, "source": None, "note": f"refused: the metadata disagree ({pretty})"}
        v, s = found[0]
        return {"um": v, "source": s, "note": f"{v:g} µm per pixel from {s}"}
    if refused:
        return {"um": None, "source": None, "note": "refused: " + "; ".join(refused)}
    return dict(_NO_PIXEL_SIZE)


def _ratio(v: Any) -> float | None:
    try:
        if isinstance(v, tuple):
            return float(v[0]) / float(v[1]) if float(v[1]) else None
        return float(v)
    except (TypeError, ValueError, ZeroDivisionError):
        return None


def _plausible(um: float, what: str, found: list, refused: list) -> None:
    lo, hi = PIXEL_SIZE_RANGE_UM
    if not (np.isfinite(um) and lo <= um <= hi):
        refused.append(f"{what} gives {um:g} µm per pixel, outside {lo:g}-{hi:g} µm (a placeholder?)")
    else:
        found.append((um, what))


def _ome_size(ome: str, found: list, refused: list) -> None:
    vals = {}
    for ax in ("X", "Y"):
        m = re.search(rf'PhysicalSize{ax}="([^"]+)"', ome)
        u = re.search(rf'PhysicalSize{ax}Unit="([^"]+)"', ome)
        if m:
            try:
                vals[ax] = (float(m.group(1)), u.group(1) if u else "µm")
            except ValueError:
                refused.append(f"OME-XML PhysicalSize{ax}={m.group(1)!r} is not a number")
    if "X" not in vals:
        return
    (x, ux), (y, uy) = vals["X"], vals.get("Y", vals["X"])
    fx, fy = _UNIT_UM.get(ux.strip().lower()), _UNIT_UM.get(uy.strip().lower())
    if fx is None or fy is None:
        refused.append(f"OME-XML PhysicalSize unit {ux!r} is not a length")
        return
    x, y = x * fx, y * fy
    if abs(x - y) > 0.01 * max(abs(x), abs(y)):
        refused.append(f"OME-XML pixels are not square ({x:g} x {y:g} µm)")
    elif abs(x - 1.0) < 1e-6:
        refused.append("OME-XML PhysicalSizeX/Y = 1 µm, the default of many writers (a placeholder)")
    else:
        _plausible(x, "OME-XML PhysicalSizeX/Y", found, refused)


def _imagej_size(ij: dict, xres: float | None, yres: float | None, found: list, refused: list) -> None:
    unit = str(ij.get("unit", "")).strip()
    if not unit:
        return
    key = unit.lower().replace("\\u00b5", "µ")
    if key in ("cm", "inch", "pixel", "pixels", "px", ""):
        refused.append(f"ImageJ unit {unit!r} (what ImageJ writes for an uncalibrated image, not a micrograph's scale)")
        return
    factor = _UNIT_UM.get(key)
    if factor is None:
        refused.append(f"ImageJ unit {unit!r} is not a length")
        return
    if not xres or xres <= 0:
        refused.append(f"ImageJ unit {unit!r} but no X resolution")
        return
    x = factor / xres
    y = factor / yres if yres and yres > 0 else x
    if abs(x - y) > 0.01 * max(x, y):
        refused.append(f"ImageJ pixels are not square ({x:g} x {y:g} µm)")
        return
    _plausible(x, f"ImageJ resolution (unit {unit})", found, refused)


# ---------------------------------------------------------------------------- file layout
def _resolve_tissue_analyzer(path: Path) -> tuple[Path, str | None]:
    """Map a Tissue Analyzer image or folder onto its ``handCorrection`` skeleton."""
    folder = path if path.is_dir() else path.with_suffix("")
    if folder.is_dir():
        for name in _TA_NAMES:
            cand = folder / name
            if cand.is_file():
                return cand, f"Tissue Analyzer layout: using {folder.name}/{name} as the junction skeleton"
    return path, None


def _name_hint(path: Path) -> str | None:
    name = path.name.lower()
    if re.search(r"_cp_masks?\.", name) or name.endswith("_seg.npy"):
        return "Cellpose mask file name"
    if name.startswith("handcorrection."):
        return "Tissue Analyzer handCorrection file name"
    return None


# ---------------------------------------------------------------------------- loaders
def _load(path: Path) -> tuple[np.ndarray, str, dict]:
    suffix = path.suffix.lower()
    if suffix == ".npy":
        return _load_npy(path)
    if suffix in _TIFF_SUFFIXES:
        return _load_tiff(path)
    if suffix in _PIL_SUFFIXES:
        return _load_pil(path)
    # Unknown suffix: sniff the magic bytes.
    with open(path, "rb") as fh:
        head = fh.read(8)
    if head[:4] in (b"II*\x00", b"MM\x00*", b"II+\x00", b"MM\x00+"):
        return _load_tiff(path)
    if head[:6] == b"\x93NUMPY":
        return _load_npy(path)
    return _load_pil(path)


def _load_npy(path: Path) -> tuple[np.ndarray, str, dict]:
    try:
        with open(path, "rb") as fh:  # declared shape first: never allocate what the header claims blindly
            version = np.lib.format.read_magic(fh)
            read_header = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
            shape, _, dtype = read_header(fh)
        if dtype.kind in "biuf" and len(shape) >= 2:
            _check_size(shape, dtype.itemsize, path)
    except InputError:
        raise
    except Exception:  # noqa: BLE001 - not a plain .npy header: let np.load say what it is
        pass
    try:
        with open(path, "rb") as fh:  # our handle: closed even when np.load fails half-way
            arr = np.load(fh, allow_pickle=False)
            if isinstance(arr, np.lib.npyio.NpzFile):
                arr.close()
                raise InputError("is an .npz archive, not an image array", path=path)
    except InputError:
        raise
    except ValueError as exc:
        if "pickle" in str(exc).lower():
            raise InputError(
                "is a pickled NumPy file (a Cellpose *_seg.npy holds a pickled dict); cvtinfer never "
                "unpickles files. Export the masks from Cellpose as *_cp_masks.png or .tif "
                "(GUI: File > Save masks as PNG; CLI: --save_png or --save_tif) and pass that file",
                path=path,
            ) from None
        raise InputError(f"not a readable .npy array ({exc})", path=path) from None
    except Exception as exc:  # noqa: BLE001 - OSError, EOFError, a mangled header (SyntaxError, TokenError), zip errors
        raise InputError(f"not a readable .npy array (truncated or corrupt: {type(exc).__name__}: {exc})",
                         path=path) from None
    if isinstance(arr, np.lib.npyio.NpzFile):  # pragma: no cover - .npy suffix but zip content
        arr.close()
        raise InputError("is an .npz archive, not an image array", path=path)
    if arr.dtype.kind not in "biuf":
        raise InputError(f"holds a {arr.dtype} array; expected numbers (an image)", path=path)
    axes = _guess_axes(arr.shape)
    return arr, axes, {"format": "npy", "dtype": str(arr.dtype), "shape": list(arr.shape), "axes": axes}


def _load_pil(path: Path) -> tuple[np.ndarray, str, dict]:
    from PIL import Image, UnidentifiedImageError

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            with Image.open(path) as im:
                fmt = im.format
                mode = im.mode
                _check_size((im.size[1], im.size[0], len(im.getbands())), 1, path, planes_shape=im.size)
                if mode in ("P", "PA"):
                    im = im.convert("RGBA" if mode == "PA" else "RGB")
                elif mode in ("LA",):
                    im = im.convert("L")
                elif mode == "RGBA":
                    im = im.convert("RGB")
                arr = np.asarray(im)
    except InputError:
        raise
    except UnidentifiedImageError:
        raise InputError("not an image file (no TIFF, PNG, JPEG or BMP content found)", path=path) from None
    except Image.DecompressionBombError as exc:
        raise InputError(f"image is too large ({exc})", path=path) from None
    except (OSError, SyntaxError, ValueError) as exc:
        raise InputError(f"cannot read the image (truncated or corrupt: {exc})", path=path) from None
    if mode.startswith("I;16") and arr.dtype != np.uint16:
        arr = arr.astype(np.uint16)
    axes = "YXS" if arr.ndim == 3 else "YX"
    return arr, axes, {"format": fmt, "mode": mode, "dtype": str(arr.dtype), "shape": list(arr.shape), "axes": axes}


def _load_tiff(path: Path) -> tuple[np.ndarray, str, dict]:
    import tifffile

    info: dict[str, Any] = {"format": "TIFF"}
    # tifffile logs (not raises) about inconsistent ImageJ/OME headers; the note in
    # ``info`` says what happened instead.
    log = logging.getLogger("tifffile")
    level = log.level
    log.setLevel(logging.CRITICAL)
    try:
        with tifffile.TiffFile(path) as tf:
            if not tf.pages:
                raise InputError("TIFF file holds no image pages", path=path)
            series = tf.series[0]
            axes = series.axes
            page0 = tf.pages[0]
            # headers may claim more planes than exist: bound by the pages actually present
            n_pages = len(tf.pages)
            per_page = int(np.prod(page0.shape, dtype=np.float64))
            declared = min(int(np.prod(series.shape, dtype=np.float64)), per_page * n_pages)
            _check_size(tuple(series.shape), np.dtype(series.dtype).itemsize, path, n_items=declared,
                        planes_shape=tuple(page0.shape[-3:-1] if page0.samplesperpixel > 1 else page0.shape[-2:]))
            info.update(dtype=str(series.dtype), shape=list(series.shape), axes=axes,
                        imagej=bool(tf.is_imagej), ome=bool(tf.is_ome), pages=len(tf.pages))
            try:
                arr = series.asarray()
            except (IndexError, ValueError, KeyError) as exc:
                # Header (ImageJ images=..., OME) claims more planes than the file holds: read
                # the pages that do exist, one by one.
                arr, axes = _read_pages(tf, path)
                info["note"] = (
                    f"TIFF header claims shape {tuple(series.shape)} ({series.axes}) but the file holds "
                    f"{len(tf.pages)} page(s) ({type(exc).__name__}); read the pages that exist"
                )
                info.update(shape=list(arr.shape), axes=axes)
    except InputError:
        raise
    except tifffile.TiffFileError as exc:
        raise InputError(f"not a readable TIFF file ({exc})", path=path) from None
    except Exception as exc:  # noqa: BLE001 - corrupt TIFFs make tifffile/imagecodecs raise almost anything
        # (seen in tests/test_fuzz_readers.py: ZeroDivisionError, TypeError, KeyError, RuntimeError,
        # imagecodecs errors besides OSError/ValueError/struct.error)
        raise InputError(f"cannot read the TIFF file (truncated or corrupt: {type(exc).__name__}: {exc})",
                         path=path) from None
    finally:
        log.setLevel(level)
    if arr.dtype.kind not in "biuf":
        raise InputError(f"TIFF holds {arr.dtype} pixels; expected integer or float intensities", path=path)
    if len(axes) != arr.ndim:
        axes = _guess_axes(arr.shape)
        info["axes"] = axes
    return arr, axes, info


def _read_pages(tf: Any, path: Path) -> tuple[np.ndarray, str]:
    planes = []
    for page in tf.pages:
        try:
            planes.append(page.asarray())
        except Exception as exc:  # noqa: BLE001 - any decoder failure means a damaged page
            if planes:
                break
            raise InputError(f"cannot decode the first TIFF page ({type(exc).__name__}: {exc})", path=path) from None
    shapes = {p.shape for p in planes}
    if len(shapes) > 1:
        planes = [p for p in planes if p.shape == planes[0].shape]
    if len(planes) == 1:
        arr = planes[0]
        return arr, _guess_axes(arr.shape)
    arr = np.stack(planes)
    return arr, "I" + _guess_axes(arr.shape[1:])


def _guess_axes(shape: tuple[int, ...]) -> str:
    """Axes of an array whose file does not name them: rows and columns last (after RGB(A)
    samples), every other axis unnamed (``Q``), so that it is never taken for z or time."""
    if len(shape) < 2:
        return "Q" * len(shape)
    if len(shape) >= 3 and shape[-1] in (3, 4) and shape[-3] > 4:
        return "Q" * (len(shape) - 3) + "YXS"
    return "Q" * (len(shape) - 2) + "YX"


# ---------------------------------------------------------------------------- to one plane
def _reduce(arr: np.ndarray, axes: str, info: dict, *, channel: int | None, project: str, path: Path,
            kind: str) -> tuple[np.ndarray, dict]:
    """Reduce an (..., Y, X[, S]) array with named axes (no T, no singletons) to one (Y, X) plane."""
    info = dict(info)
    axes = axes.upper()
    if "Y" not in axes or "X" not in axes:
        raise InputError(f"cannot find the image plane in axes {axes!r} (shape {arr.shape})", path=path)
    unnamed = [a for a in axes if a not in _NAMED]
    if unnamed:
        n_planes = int(np.prod([arr.shape[i] for i, a in enumerate(axes) if a not in "YXS"]))
        advice = {3: "--axes ZYX for a z-stack, --axes TYX for a time-lapse",
                  4: "--axes ZCYX for a multi-channel z-stack, --axes TZYX for a time-lapse of z-stacks",
                  5: "--axes TZCYX"}.get(len(axes), "one letter per axis from T, Z, C, S, Y, X")
        raise InputError(
            f"is a stack of {n_planes} planes whose axes the file does not name (axes {axes}, shape {arr.shape}); "
            f"say what they are with --axes (e.g. {advice})", path=path)
    if arr.shape[axes.index("Y")] < 2 or arr.shape[axes.index("X")] < 2:
        shp = (arr.shape[axes.index("Y")], arr.shape[axes.index("X")])
        raise InputError(f"image is {shp[0]}x{shp[1]} pixels; at least 2x2 (in practice many cells) are needed",
                         path=path)
    # Channels: a C axis, or RGB(A) samples when there is no C axis.
    ch_axis = "C" if "C" in axes else ("S" if "S" in axes else None)
    if ch_axis is not None:
        arr, axes, info = _pick_channel(arr, axes, ch_axis, channel, project, info, path, kind)
    elif channel is not None and channel != 0:
        raise InputError(f"--channel {channel} given, but the image has a single channel (axes {axes})", path=path)
    # Any remaining colour samples (S next to C) are averaged.
    if "S" in axes:
        arr = arr.mean(axis=axes.index("S"))
        axes = axes.replace("S", "")
    extra = [a for a in axes if a not in "YX"]
    if extra:
        n_planes = int(np.prod([arr.shape[axes.index(a)] for a in extra]))
        if project == "none":
            raise InputError(
                f"is a stack of {n_planes} planes (axes {axes}, shape {arr.shape}); pass --project max or "
                "mean, or give a single plane", path=path)
        if kind in ("labels", "skeleton"):
            raise InputError(f"a {kind} image must be one plane, got {n_planes} planes (axes {axes})", path=path)
        arr = _project(arr, tuple(axes.index(a) for a in extra), project)
        info["projection"] = f"{project} over {n_planes} planes ({''.join(extra)})"
        axes = "".join(a for a in axes if a in "YX")
    if axes != "YX":
        arr = arr.T
    return arr, info


def _project(arr: np.ndarray, axis: tuple[int, ...], how: str) -> np.ndarray:
    if how == "max":
        return arr.max(axis=axis)
    return arr.astype(np.float64).mean(axis=axis)


def _pick_channel(arr: np.ndarray, axes: str, ch_axis: str, channel: int | None, project: str, info: dict,
                  path: Path, kind: str) -> tuple[np.ndarray, str, dict]:
    ax = axes.index(ch_axis)
    n = arr.shape[ax]
    chans = [np.take(arr, i, axis=ax) for i in range(n)]
    rest = axes[:ax] + axes[ax + 1:]
    label = "channel" if ch_axis == "C" else "colour channel (0 = red, 1 = green, 2 = blue)"
    if ch_axis == "S" and n == 4:
        chans, n = chans[:3], 3  # drop alpha
    if channel is not None:
        if not 0 <= channel < n:
            raise InputError(f"--channel {channel} is out of range: the image has {n} channels (0..{n - 1})",
                             path=path)
        info["channel"] = int(channel)
        info["channel_reason"] = f"{label} {channel}, as requested"
        return chans[channel], rest, info
    # Identical channels (grey stored as RGB): take the first.
    if all(np.array_equal(chans[0], c) for c in chans[1:]):
        info["channel"] = 0
        info["channel_reason"] = f"all {n} channels are identical"
        return chans[0], rest, info
    flat = [c for c in chans]
    nonempty = [i for i, c in enumerate(flat) if np.nanmax(c) != np.nanmin(c)]
    if len(nonempty) == 1:
        i = nonempty[0]
        info["channel"] = i
        info["channel_reason"] = f"{label} {i} is the only non-empty one of {n}"
        return chans[i], rest, info
    if kind in ("labels", "skeleton"):
        raise InputError(f"a {kind} image must have one channel, got {n} different ones; pass --channel",
                         path=path)
    # Otherwise: the channel with the most ridge-like signal (junctions are thin bright lines,
    # nuclei and cytoplasm are blobs).
    extra_axes = tuple(i for i, a in enumerate(rest) if a not in "YX")
    scores = []
    for i in nonempty:
        plane = chans[i]
        if extra_axes:
            plane = _project(plane, extra_axes, "max" if project == "none" else project)
        if rest.replace("Z", "").replace("T", "").replace("Q", "").replace("I", "") == "XY":
            plane = plane.T
        scores.append(_ridge_score(np.asarray(plane, dtype=np.float32)))
    best = nonempty[int(np.argmax(scores))]
    info["channel"] = best
    info["channel_scores"] = {int(i): round(float(s), 3) for i, s in zip(nonempty, scores)}
    pretty = ", ".join(f"{i}: {s:.2f}" for i, s in zip(nonempty, scores))
    info["channel_reason"] = (f"{label} {best} has the most ridge-like (junction) signal "
                              f"(ridge scores {pretty}); pass --channel to override")
    return chans[best], rest, info


def _ridge_score(plane: np.ndarray) -> float:
    """How line-like the bright structure of ``plane`` is, in [0, 1].

    The Hessian at a scale of 1.5 px has one strongly negative eigenvalue on a bright line
    and two on a bright blob; the score is the energy-weighted anisotropy
    ``Σ max(0, -λ1 - |λ2|) / Σ (|λ1| + |λ2|)``.
    """
    from scipy import ndimage as ndi

    p = plane[:: max(1, plane.shape[0] // 512), :: max(1, plane.shape[1] // 512)]
    p = np.nan_to_num(p.astype(np.float32))
    s = 1.5
    hrr = ndi.gaussian_filter(p, s, order=(2, 0))
    hcc = ndi.gaussian_filter(p, s, order=(0, 2))
    hrc = ndi.gaussian_filter(p, s, order=(1, 1))
    tr = 0.5 * (hrr + hcc)
    disc = np.sqrt(0.25 * (hrr - hcc) ** 2 + hrc**2)
    l1, l2 = tr - disc, tr + disc  # l1 <= l2
    ridge = np.maximum(0.0, -l1 - np.abs(l2))
    total = np.abs(l1).sum() + np.abs(l2).sum()
    return float(ridge.sum() / total) if total > 0 else 0.0


# ---------------------------------------------------------------------------- kinds
def _finish(plane: np.ndarray, kind: str, path: Path | None, info: dict, hint: str | None) -> ImageInput:
    where = path if path is not None else "<array>"
    if plane.ndim != 2:
        raise InputError(f"expected one 2-D plane, got shape {plane.shape}", path=where)
    if plane.shape[0] < 2 or plane.shape[1] < 2:
        raise InputError(f"image is {plane.shape[0]}x{plane.shape[1]} pixels; at least 2x2 are needed", path=where)
    if plane.dtype == bool:
        plane = plane.astype(np.uint8)
    if plane.dtype.kind == "f":
        finite = np.isfinite(plane)
        if not finite.any():
            raise InputError("every pixel is NaN or infinite; nothing to analyse", path=where)
        if not finite.all():
            n_bad = int((~finite).sum())
            fill = float(np.median(plane[finite]))
            plane = np.where(finite, plane, fill)
            info["non_finite_pixels"] = f"{n_bad} NaN/inf pixels replaced by the median {fill:g}"
    if plane.dtype.kind == "u" and plane.dtype.itemsize == 8 and int(plane.max()) > np.iinfo(np.int64).max:
        # label IDs beyond int64 (uint64 near 2**64) are names, not intensities: number them by rank
        plane, note = _renumber(plane)
        info["conversion"] = note
    lo, hi = plane.min(), plane.max()
    if lo == hi:
        raise InputError(f"image is uniform (every pixel is {lo.item()!r}); it shows no junctions or cells",
                         path=where)
    if kind == "auto":
        kind, reason = detect_kind(plane, hint=hint)
        if kind is None:
            raise InputError(f"cannot tell what kind of image this is: {reason}; "
                             "pass --kind raw|labels|skeleton", path=where)
    else:
        reason = f"--kind {kind} given"
    data, note = _convert(plane, kind, where)
    if note:
        info["conversion"] = note
    info.setdefault("dtype", str(plane.dtype))
    data.setflags(write=False)
    return ImageInput(data=data, kind=kind, path=path, reason=reason, info=info)


def detect_kind(plane: np.ndarray, *, hint: str | None = None) -> tuple[str | None, str]:
    """Decide whether a 2-D plane is a label image, a skeleton or a raw stain.

    Parameters
    ----------
    plane : (H, W) ndarray of numbers
    hint : str, optional
        A hint from the file name (Cellpose, Tissue Analyzer), mentioned in the reason.

    Returns
    -------
    kind : {"labels", "skeleton", "raw"} or None
        ``None`` when the evidence is ambiguous.
    reason : str
        The evidence, in words.

    Notes
    -----
    * **skeleton**: exactly two values, and one of them forms a connected network of thin
      lines (few connected pieces, most pixels within 3 px of the other value) that cuts the
      other value into many 4-connected regions.
    * **labels**: integer values (any dtype), at least 3 distinct ones, and piecewise
      constant: ≥ 70 % of horizontally/vertically adjacent pixel pairs are equal, and there
      are about as many constant 4-connected regions as distinct values.
    * **raw**: neighbouring pixels mostly differ (< 50 % equal pairs) or the values are
      not integers.
    """
    prefix = f"{hint}; " if hint else ""
    values = np.unique(plane if plane.size <= 4_000_000 else plane[::2, ::2])
    if values.size == 2:
        sk = _skeleton_evidence(plane, values)
        if sk is not None:
            return "skeleton", prefix + sk
        if values[0] == 0 and values[1] == 1:
            return "labels", prefix + "two values 0/1 that do not form a thin junction network: read as a mask"
        return None, (f"{prefix}two values {values[0].item()!r}/{values[1].item()!r}, but neither forms a thin "
                      "connected junction network")
    integral = plane.dtype.kind in "biu" or bool(np.all(values == np.round(values)))
    eq = _equal_neighbour_fraction(plane)
    if integral and values.size >= 3:
        if eq >= 0.7:
            n_regions = _n_constant_regions(plane)
            ratio = n_regions / values.size
            if ratio <= 3.0:
                return "labels", (f"{prefix}{values.size} distinct integer values in piecewise-constant regions "
                                  f"({eq:.0%} of neighbouring pixels equal, {n_regions} regions)")
            return None, (f"{prefix}integer values that are locally constant ({eq:.0%} equal neighbours) but form "
                          f"{n_regions} regions for {values.size} values (a posterised micrograph?)")
        if eq < 0.5:
            return "raw", (f"{prefix}continuous intensities ({values.size} levels, only {eq:.0%} of neighbouring "
                           "pixels equal)")
        return None, (f"{prefix}{values.size} integer levels with {eq:.0%} equal neighbouring pixels, between a "
                      "label image (>= 70 %) and a micrograph (< 50 %)")
    if not integral:
        return "raw", f"{prefix}non-integer intensities ({plane.dtype}, {values.size} levels)"
    return None, f"{prefix}only {values.size} distinct value(s)"


def _equal_neighbour_fraction(plane: np.ndarray) -> float:
    p = plane if plane.size <= 4_000_000 else plane[: 2048, : 2048]
    h = p[:, 1:] == p[:, :-1]
    v = p[1:, :] == p[:-1, :]
    return float((h.sum() + v.sum()) / (h.size + v.size))


def _n_constant_regions(plane: np.ndarray) -> int:
    """Number of 4-connected regions of constant value."""
    from skimage.measure import label

    p = plane if plane.size <= 4_000_000 else plane[: 2048, : 2048]
    # Label-of-equal-values via skimage on the values themselves (background=None keeps 0).
    q = p.astype(np.int64) - int(p.min()) + 1 if p.dtype.kind in "biuf" else p
    return int(label(q, background=0, connectivity=1).max())


def _skeleton_evidence(plane: np.ndarray, values: np.ndarray) -> str | None:
    """Reason string if a two-valued plane looks like a junction skeleton, else None."""
    from scipy import ndimage as ndi

    best = None
    for jval, other in ((values[1], values[0]), (values[0], values[1])):  # bright junctions first
        junc = plane == jval
        frac = junc.mean()
        if frac > 0.6:
            continue
        # Thin: junction pixels are close to the non-junction phase.
        dist = ndi.distance_transform_cdt(junc, metric="chessboard")
        thin = float(np.mean(dist[junc] <= 3))
        cells, n_cells = ndi.label(~junc)  # 4-connectivity by default
        _, n_pieces = ndi.label(junc, structure=np.ones((3, 3)))
        if thin >= 0.9 and n_cells >= 3 and n_pieces <= max(3, n_cells // 2):
            width = float(np.mean(dist[junc]))
            how = "white on black" if jval == values[1] else "black on white (inverted)"
            best = (f"binary image ({values[0].item()!r}/{values[1].item()!r}) whose value {jval.item()!r} forms "
                    f"thin lines ({how}, mean half-width {width:.1f} px) enclosing {n_cells} regions")
            break
    return best


def _convert(plane: np.ndarray, kind: str, where: Any) -> tuple[np.ndarray, str | None]:
    if kind == "raw":
        with np.errstate(over="ignore"):  # out-of-range values are handled just below
            out = np.ascontiguousarray(plane, dtype=np.float32)
        if out.min() == out.max() or not np.all(np.isfinite(out)):
            # values beyond float32 (1e-300 underflows to a uniform 0, 1e300 overflows to inf):
            # rescale to [0, 1] in float64 first
            lo, hi = float(plane.min()), float(plane.max())
            out = ((plane.astype(np.float64) / 2 - lo / 2) / (hi / 2 - lo / 2)).astype(np.float32)
            return np.ascontiguousarray(out), f"rescaled from [{lo:g}, {hi:g}] to [0, 1] (outside float32)"
        return out, None
    if kind == "labels":
        if plane.dtype.kind == "f":
            if not np.all(plane == np.round(plane)):
                raise InputError("--kind labels needs integer pixel values, got fractional floats", path=where)
        if plane.min() < 0:
            raise InputError(f"label values must be >= 0, got minimum {plane.min().item()!r}", path=where)
        if plane.dtype.kind == "f" and float(plane.max()) > 2.0**53:
            # integral floats beyond 2**53 are not exact integers: number them by rank
            return _renumber(plane)
        return np.ascontiguousarray(plane, dtype=np.int64), None
    # skeleton
    values = np.unique(plane)
    if values.size == 2:
        ev = _skeleton_evidence(plane, values)
        if ev is not None and "inverted" in ev:
            return np.ascontiguousarray(plane == values[0]), "inverted skeleton: the darker value is the junction"
        return np.ascontiguousarray(plane == values[1]), None
    from skimage.filters import threshold_otsu

    t = threshold_otsu(plane.astype(np.float64))
    return np.ascontiguousarray(plane > t), f"{values.size} grey levels thresholded at {t:g} (Otsu)"


def _renumber(plane: np.ndarray) -> tuple[np.ndarray, str]:
    """Label values numbered 1..K in their order (0 stays 0), as int64."""
    values, inverse = np.unique(plane, return_inverse=True)
    out = inverse.reshape(plane.shape).astype(np.int64) + (0 if values[0] == 0 else 1)
    return np.ascontiguousarray(out), (f"{values.size} label values up to {values[-1].item()!r} (beyond int64) numbered "
                                       "1..K in their order")
