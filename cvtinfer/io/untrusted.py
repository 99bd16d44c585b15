"""Reading what came from a file without trusting it: bounded JSON, bounded ``.npz``, safe names.

Every JSON text cvtinfer reads from a file (model cards, a network's ``meta``, journal lines)
goes through :func:`loads_json` / :func:`read_json`; every ``.npz`` archive through
:func:`read_npz`; every name from a file that becomes part of a path through
:func:`path_component`. Each checks sizes before it allocates or recurses, so a small hostile
file can neither exhaust memory nor escape as a ``RecursionError``, and refuses with one line
naming the file (the :class:`~cvtinfer.errors.InputError` family).

Limits (environment variables override them; see ``docs/robustness.md``):

========================  ==========================  ===========================================
variable                  default                     bounds
========================  ==========================  ===========================================
``CVTINFER_MAX_JSON``     16 MiB                      one JSON text (card, meta, journal line)
``CVTINFER_MAX_DEPTH``    64                          nesting of ``[`` / ``{`` in one JSON text
``CVTINFER_MAX_VERTICES`` 2**24 (16.8 M)              vertices of a network file (its other arrays
                                                      scale with it)
``CVTINFER_MAX_TABLE``    512 MiB                     a library table (CSV) on disk
========================  ==========================  ===========================================

Examples
--------
>>> loads_json('{"a": [1, 2, {"b": null}]}')
{'a': [1, 2, {'b': None}]}
>>> loads_json("[" * 100 + "]" * 100)
Traceback (most recent call last):
...
cvtinfer.errors.InputError: JSON nested 100 deep; at most 64 levels are read (CVTINFER_MAX_DEPTH)
>>> path_component("my protocol (v2)/../..")
'my_protocol_v2'
"""

from __future__ import annotations

import json
import math
import os
import re
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from cvtinfer.errors import CvtinferError, InputError, display_path

__all__ = ["limit", "loads_json", "read_json", "ArraySpec", "read_npz", "check_file_size", "read_scene",
           "path_component", "inside"]

_DEFAULTS = {
    "CVTINFER_MAX_JSON": 16 << 20,
    "CVTINFER_MAX_DEPTH": 64,
    "CVTINFER_MAX_VERTICES": 1 << 24,
    "CVTINFER_MAX_TABLE": 512 << 20,
}


def limit(name: str, default: int | None = None) -> int:
    """The current value of a limit: its environment variable, else ``default`` (else the table above).

    Raises
    ------
    InputError
        If the variable is set but is not a positive integer.
    """
    raw = os.environ.get(name)
    if raw is None or raw.strip() == "":
        return _DEFAULTS[name] if default is None else default
    try:
        value = int(raw)
    except ValueError:
        value = 0
    if value <= 0:
        raise InputError(f"environment variable {name}={raw!r} must be a positive integer")
    return value


# ---------------------------------------------------------------------------------------- JSON
def _nesting_depth(data: bytes) -> int:
    """Deepest ``[``/``{`` nesting outside string literals, in linear time and without recursion.

    A quote is a string delimiter unless an odd number of backslashes precedes it; the
    delimiters pair up in order, and the brackets between a pair are string content. (A regular
    expression for strings took quadratic time on ``"\\"\\"\\"...``: 47 s for 80 kB.)
    """
    b = np.frombuffer(data, dtype=np.uint8)
    if b.size == 0:
        return 0
    idx = np.arange(b.size, dtype=np.int32 if b.size < 2**31 - 1 else np.int64)
    last_plain = np.maximum.accumulate(np.where(b != ord("\\"), idx, -1))  # last non-backslash <= i
    quotes = np.flatnonzero(b == ord('"'))
    before = quotes - 1
    n_backslashes = np.where(before >= 0, before - last_plain[np.maximum(before, 0)], 0)
    delimiters = quotes[n_backslashes % 2 == 0]
    inside = np.zeros(b.size + 1, dtype=np.int32)
    inside[delimiters[0::2]] += 1  # opening quotes (positions are distinct)
    inside[delimiters[1::2] + 1] -= 1  # just after closing quotes (an unclosed one runs to the end)
    in_string = np.cumsum(inside[:-1]) > 0
    step = (b == ord("[")).astype(np.int32) + (b == ord("{")) - (b == ord("]")) - (b == ord("}"))
    step[in_string] = 0
    return int(np.cumsum(step).max(initial=0))


def _refuse_constant(name: str):
    raise ValueError(f"{name} is not allowed here")


def _finite_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise ValueError(f"{text} is beyond the range of a float")
    return value


def loads_json(text: str | bytes, *, path: str | os.PathLike | None = None, what: str = "JSON",
               error: type[CvtinferError] = InputError, allow_nan: bool = True) -> Any:
    """Parse one JSON text within the size and depth limits.

    Parameters
    ----------
    text : str or bytes
        The JSON text (bytes must be UTF-8).
    path : str or os.PathLike, optional
        The file it came from (named in errors).
    what : str
        What the text is ("model card", "meta" ...), for errors.
    error : type
        The :class:`~cvtinfer.errors.CvtinferError` subclass raised.
    allow_nan : bool
        Accept ``NaN`` / ``Infinity`` and numbers beyond the float range (journal lines carry NaN
        observables; cards never do).

    Raises
    ------
    error
        Too large, too deeply nested, not UTF-8, or not valid JSON.
    """
    data = text.encode("utf-8", "surrogatepass") if isinstance(text, str) else bytes(text)
    max_bytes, max_depth = limit("CVTINFER_MAX_JSON"), limit("CVTINFER_MAX_DEPTH")
    if len(data) > max_bytes:
        raise error(f"{what} is {len(data)} bytes; at most {max_bytes} are read (CVTINFER_MAX_JSON)", path=path)
    # fewer opening brackets than the limit cannot nest beyond it: most texts skip the scan
    depth = _nesting_depth(data) if data.count(b"[") + data.count(b"{") > max_depth else 0
    if depth > max_depth:
        raise error(f"{what} nested {depth} deep; at most {max_depth} levels are read (CVTINFER_MAX_DEPTH)",
                    path=path)
    try:
        if allow_nan:
            return json.loads(data.decode("utf-8"))
        return json.loads(data.decode("utf-8"), parse_constant=_refuse_constant, parse_float=_finite_float)
    except UnicodeDecodeError as exc:
        raise error(f"{what} is not UTF-8 text ({exc.reason} at byte {exc.start})", path=path) from None
    except (ValueError, RecursionError) as exc:  # JSONDecodeError, huge integers, NaN refused
        raise error(f"{what} is not valid JSON: {exc}", path=path) from None


def read_json(path: str | os.PathLike, *, what: str = "JSON file", error: type[CvtinferError] = InputError,
              allow_nan: bool = False) -> Any:
    """Read and parse a JSON file within the limits of :func:`loads_json` (the size checked first)."""
    max_bytes = limit("CVTINFER_MAX_JSON")
    try:
        with open(path, "rb") as fh:
            data = fh.read(max_bytes + 1)
    except OSError as exc:
        raise error(f"cannot read the {what}: {exc.strerror or exc}", path=path) from None
    if len(data) > max_bytes:
        raise error(f"{what} is larger than {max_bytes} bytes (CVTINFER_MAX_JSON)", path=path)
    return loads_json(data, path=path, what=what, error=error, allow_nan=allow_nan)


def check_file_size(path: str | os.PathLike, variable: str, *, what: str,
                    error: type[CvtinferError] = InputError) -> int:
    """The size of a file, refused when it exceeds the limit ``variable`` (e.g. ``CVTINFER_MAX_TABLE``)."""
    size = os.stat(path).st_size
    bound = limit(variable)
    if size > bound:
        raise error(f"{what} is {size} bytes; at most {bound} are read ({variable})", path=path)
    return size


# ---------------------------------------------------------------------------------------- npz
@dataclass(frozen=True)
class ArraySpec:
    """What one member of an ``.npz`` archive may be.

    Parameters
    ----------
    kinds : str
        Allowed ``dtype.kind`` letters (``"f"``, ``"iu"`` ...).
    ndims : tuple of int
        Allowed numbers of dimensions.
    max_elements : int
        Largest number of elements.
    max_itemsize : int
        Largest bytes per element (bounds ``<U...`` strings).
    """

    kinds: str
    ndims: tuple[int, ...]
    max_elements: int
    max_itemsize: int = 8


_METHODS = {zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED}  # what np.savez / savez_compressed write


def read_npz(path: str | os.PathLike, specs: Mapping[str, ArraySpec], *, other: ArraySpec | None = None,
             max_total: int | None = None, what: str = ".npz archive",
             error: type[CvtinferError] = InputError) -> dict[str, np.ndarray]:
    """The known arrays of an ``.npz`` archive, each checked against its spec before it is decompressed.

    Members not named in ``specs`` are never decompressed, unless ``other`` is given: then they
    are read under that spec (for archives whose member names vary, like tree files). For a
    member read, the declared uncompressed size, the ``.npy`` header's dtype and shape are checked
    against its :class:`ArraySpec`; then exactly that many bytes are read (deflate output is
    bounded by the request) and the member's CRC is verified. Object arrays are refused, nothing
    is unpickled.

    Parameters
    ----------
    path : str or os.PathLike
        The archive.
    specs : mapping
        Member name (without ``.npy``) -> :class:`ArraySpec`.
    other : ArraySpec, optional
        Spec of every other member (default: other members are skipped, never decompressed).
    max_total : int, optional
        Largest sum of the declared sizes of the members read, in bytes.
    what : str
        What the file is, for errors.
    error : type
        The :class:`~cvtinfer.errors.CvtinferError` subclass raised.

    Raises
    ------
    error
        A corrupt archive, a duplicated, oversized, truncated or mistyped member.
    """
    try:
        with open(path, "rb") as fh, zipfile.ZipFile(fh) as archive:
            members: dict[str, tuple[zipfile.ZipInfo, ArraySpec]] = {}
            for info in archive.infolist():
                name = info.filename[:-4] if info.filename.endswith(".npy") else info.filename
                spec = specs.get(name, other)
                if spec is None:
                    continue
                if name in members:
                    raise error(f"{what}: member {name!r} appears twice", path=path)
                members[name] = (info, spec)
            total = sum(info.file_size for info, _ in members.values())
            if max_total is not None and total > max_total:
                raise error(f"{what}: its members declare {total} bytes; at most {max_total} are read", path=path)
            return {name: _read_member(archive, info, spec, name, path, what, error)
                    for name, (info, spec) in members.items()}
    except CvtinferError:
        raise
    except Exception as exc:  # noqa: BLE001 - zipfile/zlib/numpy raise many types on corrupt input
        raise error(f"not a readable {what} ({type(exc).__name__}: {exc})", path=path) from None


def _read_member(archive: zipfile.ZipFile, info: zipfile.ZipInfo, spec: ArraySpec, name: str, path, what: str,
                 error) -> np.ndarray:
    if info.compress_type not in _METHODS:
        raise error(f"{what}: member {name!r} uses compression method {info.compress_type}; "
                    "only stored or deflated members (as NumPy writes them) are read", path=path)
    bound = spec.max_elements * spec.max_itemsize
    if info.file_size > bound + 65536:  # + room for the .npy header
        raise error(f"{what}: member {name!r} declares {info.file_size} bytes, more than the {bound} "
                    f"an array of at most {spec.max_elements} elements needs", path=path)
    with archive.open(info) as member:
        version = np.lib.format.read_magic(member)
        if version == (1, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_1_0(member, max_header_size=10000)
        elif version in ((2, 0), (3, 0)):
            shape, fortran, dtype = np.lib.format.read_array_header_2_0(member, max_header_size=10000)
        else:
            raise error(f"{what}: member {name!r} has .npy format version {version}", path=path)
        if dtype.hasobject:
            raise error(f"{what}: member {name!r} is an object array; object arrays are refused "
                        "(nothing is unpickled)", path=path)
        if dtype.kind not in spec.kinds or dtype.itemsize > spec.max_itemsize or dtype.fields is not None:
            raise error(f"{what}: member {name!r} has dtype {dtype}; expected kind "
                        f"{'/'.join(spec.kinds)}", path=path)
        if len(shape) not in spec.ndims:
            raise error(f"{what}: member {name!r} has {len(shape)} dimensions {shape}; expected "
                        f"{' or '.join(map(str, spec.ndims))}", path=path)
        n = 1
        for d in shape:
            n *= int(d)
        if n > spec.max_elements:
            raise error(f"{what}: member {name!r} declares shape {shape} ({n} elements); at most "
                        f"{spec.max_elements} are read", path=path)
        nbytes = n * dtype.itemsize
        data = member.read(nbytes)
        if len(data) != nbytes:
            raise error(f"{what}: member {name!r} is truncated ({len(data)} of {nbytes} bytes)", path=path)
        if member.read(1):
            raise error(f"{what}: member {name!r} holds data beyond its declared shape {shape}", path=path)
    arr = np.frombuffer(data, dtype=dtype)
    return arr.reshape(shape, order="F" if fortran else "C").copy()


# ---------------------------------------------------------------------------------------- scenes
#: Largest scene TOML read (a scene is a few hundred bytes).
MAX_SCENE_BYTES = 1 << 20


def read_scene(path: str | os.PathLike, *, error: type[CvtinferError] = InputError):
    """:meth:`sim.Scene.from_toml`, with the file's size bounded and every malformed file refused.

    Found by ``tests/test_fuzz_readers.py``: Python's TOML parser recurses once per nested array
    or inline table, so a small file of ``a = [[[[...`` escaped as ``RecursionError``; an
    integer field given ``inf`` or ``nan`` as ``OverflowError`` / ``ValueError``; an effect
    ``kind`` given a list as ``TypeError``. All become ``error`` here.

    Raises
    ------
    error
        The file is larger than :data:`MAX_SCENE_BYTES`, nested too deeply, or otherwise not a
        scene that :mod:`sim` can read.
    sim.SceneError
        Not a valid scene (as :meth:`sim.Scene.from_toml` says).
    """
    import sim

    size = os.stat(path).st_size
    if size > MAX_SCENE_BYTES:
        raise error(f"scene file is {size} bytes; a scene is at most {MAX_SCENE_BYTES} bytes", path=path)
    try:
        return sim.Scene.from_toml(path)
    except sim.SceneError:
        raise
    except RecursionError:
        raise error("scene file is nested too deeply to be a scene", path=path) from None
    except (OverflowError, ValueError, TypeError, KeyError, AttributeError) as exc:
        raise error(f"not a valid scene file ({type(exc).__name__}: {exc})", path=path) from None


# ---------------------------------------------------------------------------------------- names
_UNSAFE_RUN = re.compile(r"[^A-Za-z0-9._-]+")


def path_component(name: object, *, fallback: str = "unnamed", max_length: int = 48) -> str:
    """A name from a file made safe to be one component of a path.

    Runs of characters other than ASCII letters, digits, ``.``, ``_`` and ``-`` become one
    ``_``; leading dots and separators are dropped (so ``".."``, ``"/abs/path"`` or
    ``"a/../../b"`` cannot leave the folder the path is built in); the result is at most
    ``max_length`` characters and never empty. Use it where the name only labels the file and
    something else (a hash) makes it unique.

    Examples
    --------
    >>> path_component("../../..")
    'unnamed'
    >>> path_component("/abs/path")
    'abs_path'
    """
    text = _UNSAFE_RUN.sub("_", str(name)).lstrip("._-")[:max_length].rstrip("._-")
    return text or fallback


def inside(root: str | os.PathLike, relative: str, *, error: type[CvtinferError] = InputError) -> Path:
    """``root / relative``, refused unless it stays inside ``root`` (after resolving ``..`` and links)."""
    root = Path(root)
    target = root / relative
    real_root, real_target = os.path.realpath(root), os.path.realpath(target)
    if os.path.commonpath([real_root, real_target]) != real_root or real_target == real_root:
        raise error(f"{display_path(relative)!s} would leave the folder {display_path(root)!s}")
    return target
