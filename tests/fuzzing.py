"""Mutants of every file cvtinfer reads, and the judgement of each outcome (shared by the fuzz
tests and ``benchmarks/fuzz_readers.py``).

Five readers, each fed seed files and their mutants:

* **images** (:func:`cvtinfer.read_image`): TIFF 8/16-bit, float, ImageJ stack, RGB, zlib; PNG
  grey/16-bit/RGB; JPEG; BMP; ``.npy`` -- byte mutations (truncation, bit flips, overwritten runs,
  foreign magic headers);
* **networks** (:func:`cvtinfer.load_network`): byte mutations of a network ``.npz`` and
  structural ones (a member replaced by an array of another dtype or shape, a header declaring
  a huge shape, unknown or duplicated members, other compression methods, a deep or odd
  ``meta``);
* **libraries** (:meth:`cvtinfer.Library.read`, then ``infer``): byte mutations of the table and
  the card, and JSON mutations of the card (a field replaced by another JSON value, deleted,
  deeply nested);
* **scenes** (:meth:`sim.Scene.from_toml`): byte mutations and line mutations (a value replaced
  by a huge, negative, non-finite, nested or wrongly typed one, a line deleted or repeated);
* **journals** (``calibrate(..., resume=True)``): an interrupted build's journal with lines
  deleted, repeated, swapped, bit-flipped, truncated, or taken from another run's journal.

An outcome is ``"read"`` (a valid result), ``"refused"`` (the reader's own error, one line
naming the file), or a failure: ``"traceback"`` (any other exception) or, for journals,
``"mixed"`` (a resumed library that differs from an uninterrupted build of this run). Only the
public API is used, so the same mutants can be run against an older cvtinfer.
"""

from __future__ import annotations

import io
import json
import struct
import zipfile
from pathlib import Path
from types import SimpleNamespace

import numpy as np


# ------------------------------------------------------------------------------ the API under test
def api() -> SimpleNamespace:
    """The public readers of the cvtinfer on the path (this one, or 0.1.0's module layout)."""
    import cvtinfer
    from cvtinfer import errors

    try:
        from cvtinfer.calibration.build import View, calibrate, journal_path
    except ImportError:  # cvtinfer 0.1.0
        from cvtinfer.calibrate import View, calibrate, journal_path
    return SimpleNamespace(read_image=cvtinfer.read_image, load_network=cvtinfer.load_network,
                           Library=cvtinfer.Library, calibrate=calibrate, View=View, journal_path=journal_path,
                           InputError=errors.InputError, LibraryError=errors.LibraryError,
                           CvtinferError=errors.CvtinferError)


# ------------------------------------------------------------------------------ byte mutations
def truncate(b: bytes, rng) -> bytes:
    return b[: int(rng.integers(0, len(b)))]


def flip_bits(b: bytes, rng) -> bytes:
    a = bytearray(b)
    for _ in range(int(rng.integers(1, 17))):
        i = int(rng.integers(0, len(a)))
        a[i] ^= 1 << int(rng.integers(0, 8))
    return bytes(a)


def overwrite_run(b: bytes, rng) -> bytes:
    a = bytearray(b)
    head = min(len(a), 256) if rng.random() < 0.7 else len(a)  # headers matter most
    i = int(rng.integers(0, head))
    n = int(rng.integers(1, 33))
    fill = rng.choice([0x00, 0xFF, None])
    run = bytes([int(fill)] * n) if fill is not None else rng.integers(0, 256, n, dtype=np.uint8).tobytes()
    a[i:i + n] = run[: max(0, len(a) - i)]
    return bytes(a)


MAGICS = [b"II*\x00", b"MM\x00*", b"II+\x00", b"\x89PNG\r\n\x1a\n", b"\xff\xd8\xff", b"BM", b"\x93NUMPY",
          b"PK\x03\x04", b"GIF89a", b"\x80\x04\x95"]  # the last: a pickle protocol-4 header


def wrong_header(b: bytes, rng) -> bytes:
    m = MAGICS[int(rng.integers(0, len(MAGICS)))]
    return m + b[len(m):] if rng.random() < 0.5 else m + b


MUTATIONS = {"truncate": truncate, "bitflip": flip_bits, "overwrite": overwrite_run, "header": wrong_header}


# ------------------------------------------------------------------------------ seed files
def _labels(n=48, k=6):
    blocks = np.arange(1, k * k + 1, dtype=np.uint16).reshape(k, k)
    return np.kron(blocks, np.ones((n // k, n // k), np.uint16))


def _raw(n=48):
    yy, xx = np.mgrid[:n, :n]
    return (1000 + 800 * ((xx % 8 == 0) | (yy % 8 == 0)) + (xx * 3 + yy) % 17).astype(np.uint16)


def seed_images(folder: Path) -> dict[str, Path]:
    """Twelve small image files, one per format and flavour the front end reads."""
    import tifffile
    from PIL import Image

    files = {}

    def put(name, writer):
        p = folder / name
        writer(p)
        files[name] = p

    put("labels_u16.tif", lambda p: tifffile.imwrite(p, _labels()))
    put("raw_u16.tif", lambda p: tifffile.imwrite(p, _raw()))
    put("raw_f32.tif", lambda p: tifffile.imwrite(p, _raw().astype(np.float32) / 7))
    put("stack_zyx.tif", lambda p: tifffile.imwrite(p, np.stack([_raw(), _raw()[::-1]]), imagej=True))
    put("rgb.tif", lambda p: tifffile.imwrite(p, np.stack([_raw() // 256] * 3, -1).astype(np.uint8)))
    put("zlib.tif", lambda p: tifffile.imwrite(p, _raw(), compression="zlib"))
    put("labels.png", lambda p: Image.fromarray(_labels().astype(np.uint8)).save(p))
    put("raw16.png", lambda p: Image.fromarray(_raw()).save(p))
    put("rgb.png", lambda p: Image.fromarray(np.stack([(_raw() // 256).astype(np.uint8)] * 3, -1)).save(p))
    put("raw.jpg", lambda p: Image.fromarray((_raw() // 8).astype(np.uint8)).save(p, quality=95))
    put("labels.bmp", lambda p: Image.fromarray(_labels().astype(np.uint8)).save(p))
    put("labels.npy", lambda p: np.save(p, _labels().astype(np.int32)))
    return files


def seed_network(folder: Path) -> Path:
    """A 4 x 4 square network file with a meta."""
    import cvtinfer

    g = np.stack(np.meshgrid(np.arange(5.0), np.arange(5.0)), -1)
    polys = [[g[i, j], g[i, j + 1], g[i + 1, j + 1], g[i + 1, j]] for i in range(4) for j in range(4)]
    p = folder / "net.npz"
    cvtinfer.Network.from_polygons(polys, meta={"source": "fuzz"}).save(p)
    return p


# ------------------------------------------------------------------------------ structural mutants
def _npy_bytes(arr) -> bytes:
    buf = io.BytesIO()
    np.save(buf, arr, allow_pickle=False)
    return buf.getvalue()


def _header(descr: str, shape, fortran=False) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": descr, "fortran_order": fortran, "shape": tuple(shape)})
    return buf.getvalue()


def random_json(rng, depth: int = 0):
    """A random JSON value: scalars of every type and awkward magnitude, lists, objects."""
    r = rng.random()
    if depth > 3 or r < 0.55:
        return [None, True, False, 0, -1, 10**30, 2**63, -(2**64), 1.5, -0.0, 1e308, 3.7, "", "x", "10", "nan",
                "a\nb", "é", "../x", "[" * 5][int(rng.integers(0, 20))]
    if r < 0.8:
        return [random_json(rng, depth + 1) for _ in range(int(rng.integers(0, 4)))]
    return {str(random_json(rng, 9)): random_json(rng, depth + 1) for _ in range(int(rng.integers(0, 4)))}


def _deep_json(rng) -> str:
    n = int(rng.choice([100, 5000, 200_000]))
    kind = rng.integers(0, 2)
    return ("[" * n + "]" * n) if kind == 0 else ('{"a":' * n + "1" + "}" * n)


def network_structural(base: dict[str, bytes], rng) -> bytes:
    """A network archive with one structural change (see the module docstring)."""
    members = dict(base)
    names = ["vertices.npy", "cell_vertices.npy", "cell_offsets.npy", "border.npy", "box.npy", "meta.npy"]
    name = names[int(rng.integers(0, len(names)))]
    kind = int(rng.integers(0, 9))
    compression = zipfile.ZIP_STORED
    if kind == 0:  # another dtype
        dt = ["<f4", "<i4", "<u8", "|b1", "<c16", "<U3", "|S2", "<M8[s]", "<f2"][int(rng.integers(0, 9))]
        members[name] = _npy_bytes(np.zeros(int(rng.integers(0, 40)), dtype=dt))
    elif kind == 1:  # another shape
        shape = tuple(int(x) for x in rng.integers(0, 6, int(rng.integers(0, 4))))
        members[name] = _npy_bytes(np.zeros(shape))
    elif kind == 2:  # a huge declared shape, little data
        shape = [(10**9, 2), (2**40,), (2**62,), (3, 2**61), (0, 2**63 - 1)][int(rng.integers(0, 5))]
        members[name] = _header("<f8" if name == "vertices.npy" else "<i8", shape) + bytes(64)
    elif kind == 3:  # unknown member
        members[f"extra{int(rng.integers(0, 3))}.npy"] = _npy_bytes(np.zeros(int(rng.integers(0, 1000))))
    elif kind == 4:  # member removed
        members.pop(name, None)
    elif kind == 5:  # meta: deep, odd or huge
        meta = [_deep_json(rng), json.dumps(random_json(rng)), "x" * 100_000, "{\"a\": NaN}", "{\"a\": 1e999}",
                "{\"a\": " + "9" * 5000 + "}"][int(rng.integers(0, 6))]
        members["meta.npy"] = _npy_bytes(np.array(meta))
    elif kind == 6:  # other compression
        compression = [zipfile.ZIP_DEFLATED, zipfile.ZIP_BZIP2, zipfile.ZIP_LZMA][int(rng.integers(0, 3))]
    elif kind == 7:  # npy header edited (version, fortran order, a wrong descr)
        arr = members.get(name)
        if arr is not None:
            hdr = _header(["<f8", ">f8", "<i8", "|O"][int(rng.integers(0, 4))], (4, 2), fortran=bool(rng.integers(0, 2)))
            members[name] = hdr + arr[len(hdr):]
    else:  # a value replaced: NaN vertex, negative index, out-of-range offsets
        members["cell_vertices.npy"] = _npy_bytes(np.array([0, 1, -5, 2**40] + [0] * 60, dtype=np.int64))
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=compression) as z:
        for k, v in members.items():
            z.writestr(k, v)
    return buf.getvalue()


def zip_members(path: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(path) as z:
        return {n: z.read(n) for n in z.namelist()}


def card_structural(card: dict, rng) -> str:
    """A model card with one field replaced, removed or deeply nested."""
    card = json.loads(json.dumps(card))
    paths = [[]]
    stack = [([], card)]
    while stack:
        path, node = stack.pop()
        if isinstance(node, dict):
            for k, v in node.items():
                paths.append(path + [k])
                stack.append((path + [k], v))
    path = paths[int(rng.integers(1, len(paths)))]
    parent = card
    for k in path[:-1]:
        parent = parent[k]
    r = rng.random()
    if r < 0.15:
        del parent[path[-1]]
        return json.dumps(card)
    if r < 0.25:
        return json.dumps(card).replace(json.dumps(path[-1]) + ":", json.dumps(path[-1]) + ": " + _deep_json(rng)
                                        + ', "_was":', 1)
    parent[path[-1]] = random_json(rng)
    return json.dumps(card)


_TOML_VALUES = ["1000000000000", "-1", "0", "9" * 40, "1e400", "-1e400", "nan", "inf", "-0.0", "1e-300", '"x"',
                '""', "true", "[]", "[[[[[[1]]]]]]", "{a = 1}", "'../../etc'", '"a\\nb"', "3.5", "2000000000"]


def scene_structural(text: str, rng) -> str:
    """A scene TOML with one ``key = value`` line changed, removed or repeated, or deeply nested."""
    lines = text.splitlines()
    idx = [i for i, ln in enumerate(lines) if " = " in ln and not ln.startswith("#")]
    i = idx[int(rng.integers(0, len(idx)))]
    r = rng.random()
    if r < 0.1:
        del lines[i]
    elif r < 0.2:
        lines.insert(i, lines[i])
    elif r < 0.25:
        n = int(rng.choice([50, 5000, 50_000]))
        lines.insert(i, "nested = " + "[" * n + "]" * n)
    else:
        key = lines[i].split(" = ")[0]
        lines[i] = f"{key} = {_TOML_VALUES[int(rng.integers(0, len(_TOML_VALUES)))]}"
    return "\n".join(lines) + "\n"


def journal_structural(lines: list[bytes], foreign: list[bytes], rng) -> bytes:
    """An interrupted journal with lines deleted, repeated, swapped, damaged or taken from another run."""
    lines = list(lines)
    for _ in range(int(rng.integers(1, 4))):
        k = int(rng.integers(0, 8))
        i = int(rng.integers(0, len(lines))) if lines else 0
        if k == 0 and lines:
            del lines[i]
        elif k == 1 and lines:
            lines.insert(i, lines[i])
        elif k == 2 and len(lines) > 1:
            j = int(rng.integers(0, len(lines)))
            lines[i], lines[j] = lines[j], lines[i]
        elif k == 3 and lines:
            lines[i] = flip_bits(lines[i][:-1], rng).replace(b"\n", b" ") + b"\n"
        elif k == 4:
            lines.insert(i, foreign[int(rng.integers(0, len(foreign)))])
        elif k == 5 and lines:
            lines[0] = foreign[0]  # another run's header
        elif k == 6 and lines:
            lines[i] = lines[i][: int(rng.integers(1, len(lines[i])))] + b"\n"
        else:
            lines.append(b'{"key": [4.0, 0.0, 0], "rows": []}\n')  # a line without checksum
    data = b"".join(lines)
    return data[: int(rng.integers(0, len(data) + 1))] if rng.random() < 0.15 else data


# ------------------------------------------------------------------------------ judging outcomes
def _refusal(exc: BaseException, path: Path | str) -> str:
    msg = str(exc)
    assert "\n" not in msg and len(msg) < 1200, msg
    assert msg.startswith(str(path)) or msg.startswith(str(Path(path).parent)), msg
    return "refused"


def check_image(a: SimpleNamespace, path: Path) -> str:
    try:
        img = a.read_image(path)
    except a.InputError as exc:
        return _refusal(exc, path)
    assert img.data.ndim == 2 and min(img.data.shape) >= 2
    if img.data.dtype.kind == "f":
        assert np.all(np.isfinite(img.data))
    return "read"


def check_network(a: SimpleNamespace, path: Path) -> str:
    try:
        net = a.load_network(path)
    except a.InputError as exc:
        return _refusal(exc, path)
    assert np.all(np.isfinite(net.vertices)) and net.n_cells >= 1
    assert np.all(net.cell_signed_area() >= 0)
    json.dumps(net.meta)
    return "read"


OBSERVATION = {"mean_p": 4.0, "var_p": 0.02, "p6": 0.4, "delta_cvt": 0.15, "eq": 0.1, "area_cv": 0.3,
               "mean_n": 5.9, "n_cells": 120}


def check_library(a: SimpleNamespace, path: Path, infer: bool = True) -> str:
    """Read a library (refused naming the file) and infer from it (or one LibraryError/InputError line).

    The CLI prefixes the library's name to an error raised while fitting; reading must name it itself.
    Without a card, fitting means computing feature weights and intervals (about 0.1 s): ``infer=False``
    skips it.
    """
    try:
        lib = a.Library.read(path)
    except (a.LibraryError, a.InputError) as exc:
        return _refusal(exc, path)
    if not infer:
        return "read"
    try:
        res = lib.infer(OBSERVATION)
    except (a.LibraryError, a.InputError) as exc:
        assert "\n" not in str(exc), str(exc)
        return "refused"
    assert res["phase"] in ("solid", "fluid")
    return "read"


def check_scene(a: SimpleNamespace, path: Path) -> str:
    """Read a scene file the way the commands do (``cvtinfer.io.untrusted.read_scene``; 0.1.0: sim directly)."""
    import sim

    try:
        from cvtinfer.io.untrusted import read_scene
    except ImportError:  # cvtinfer 0.1.0
        read_scene = sim.Scene.from_toml
    try:
        scene = read_scene(path)
    except (sim.SceneError, a.InputError) as exc:
        assert "\n" not in str(exc)
        return "refused"
    assert scene.total_steps >= 0 and np.isfinite(scene.dt) and scene.dt > 0
    return "read"


def fake_job(job):
    """A deterministic stand-in for simulating one grid point: rows like run_job's, from the key."""
    p0, e, s = job["key"]
    rows = [{"p0": p0, "e": e, "seed": s, "p0_eff": p0 / (1 + e), "view": v["name"],
             "mean_p": round(3.7 + 0.1 * p0 - 0.05 * e + 0.001 * s, 12), "protocol_hash": job["protocol"],
             "version": "fuzz"} for v in job["views"]]
    return {"key": job["key"], "rows": rows, "cpu_s": 0.0}


JOURNAL_GRID = dict(p0="3.8:4.2:0.2", e="0:0.2:0.2", seeds=1)
TINY = dict(n_cells=36, prep_motility_steps=30, prep_relax_steps=30, steps=30, ramp_steps=10)


def build(a: SimpleNamespace, scene: str, out: Path, **kw):
    return a.calibrate(scene, out, views=(a.View("exact"),), workers=1, progress=False, overrides=TINY,
                       job_fn=fake_job, **JOURNAL_GRID, **kw)


def interrupted_journal(a: SimpleNamespace, scene: str, out: Path, after: int) -> list[bytes]:
    """The lines of the journal of a build of ``scene`` stopped after ``after`` jobs."""
    try:
        build(a, scene, out, _stop_after=after)
    except KeyboardInterrupt:
        pass
    return a.journal_path(out).read_bytes().splitlines(keepends=True)


def check_journal(a: SimpleNamespace, out: Path, reference: bytes) -> str:
    """Resume a build of ``static`` from the journal at ``out``: refused, or identical to ``reference``."""
    try:
        build(a, "static", out, resume=True)
    except a.LibraryError as exc:
        assert "\n" not in str(exc)
        return "refused"
    return "read" if out.read_bytes() == reference else "mixed"


def tiff_with_size(path: Path, width: int, height: int):
    """A TIFF whose header declares ``width`` x ``height`` (for the huge-size cases)."""
    import tifffile

    tifffile.imwrite(path, _raw(64))
    b = bytearray(path.read_bytes())
    with tifffile.TiffFile(path) as tf:
        tags = tf.pages[0].tags
        offs = {name: tags[name].valueoffset for name in ("ImageWidth", "ImageLength", "RowsPerStrip")}
        fmt = {name: ("<I" if tags[name].dtype == 4 else "<H") for name in offs}
    for name, value in (("ImageWidth", width), ("ImageLength", height), ("RowsPerStrip", height)):
        struct.pack_into(fmt[name], b, offs[name], value)
    path.write_bytes(bytes(b))
