"""Bounded fuzz of the file readers: corrupted images and network files never escape as crashes.

Seed files of every format the front end reads (TIFF: 8/16-bit, float, multi-page, RGB,
compressed; PNG grey/RGB/16-bit; JPEG; BMP; ``.npy``; network ``.npz``) are mutated by
truncation, bit flips, byte runs overwritten, a wrong magic header, and huge declared sizes
(TIFF ImageWidth/ImageLength, PNG IHDR with a valid CRC, ``.npy`` shape). For each mutant,
:func:`cvtinfer.io.images.read_image` / :func:`cvtinfer.geometry.network.load_network` must either return
a valid result or raise :class:`~cvtinfer.errors.InputError` with a one-line message that starts
with the file's path. Any other exception, a warning (warnings are errors here) or a
MemoryError is a failure. The case count is fixed (seeded), so the run is bounded; set
``CVTINFER_FUZZ_CASES`` for a longer campaign (``-m slow`` runs 10x more).
"""

from __future__ import annotations

import io
import json
import os
import struct
import zipfile
import zlib
from pathlib import Path

import numpy as np
import pytest
import tifffile
from PIL import Image

from cvtinfer.errors import InputError
from cvtinfer.io.images import KINDS, read_image
from cvtinfer.geometry.network import Network, load_network

N_CASES = int(os.environ.get("CVTINFER_FUZZ_CASES", "40"))  # mutants per seed file and mutation kind


def _labels(n=48, k=6):
    blocks = np.arange(1, k * k + 1, dtype=np.uint16).reshape(k, k)
    return np.kron(blocks, np.ones((n // k, n // k), np.uint16))


def _raw(n=48):
    yy, xx = np.mgrid[:n, :n]
    return (1000 + 800 * ((xx % 8 == 0) | (yy % 8 == 0)) + (xx * 3 + yy) % 17).astype(np.uint16)


def _seed_files(folder: Path) -> dict[str, Path]:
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


def _network_file(folder: Path) -> Path:
    g = np.stack(np.meshgrid(np.arange(5.0), np.arange(5.0)), -1)
    polys = [[g[i, j], g[i, j + 1], g[i + 1, j + 1], g[i + 1, j]] for i in range(4) for j in range(4)]
    p = folder / "net.npz"
    Network.from_polygons(polys, meta={"source": "fuzz"}).save(p)
    return p


# ---------------------------------------------------------------------------- mutations
def _truncate(b: bytes, rng) -> bytes:
    return b[: int(rng.integers(0, len(b)))]


def _flip_bits(b: bytes, rng) -> bytes:
    a = bytearray(b)
    for _ in range(int(rng.integers(1, 17))):
        i = int(rng.integers(0, len(a)))
        a[i] ^= 1 << int(rng.integers(0, 8))
    return bytes(a)


def _overwrite_run(b: bytes, rng) -> bytes:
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


def _wrong_header(b: bytes, rng) -> bytes:
    m = MAGICS[int(rng.integers(0, len(MAGICS)))]
    return m + b[len(m):] if rng.random() < 0.5 else m + b


MUTATIONS = {"truncate": _truncate, "bitflip": _flip_bits, "overwrite": _overwrite_run, "header": _wrong_header}


def _check_image_outcome(path: Path):
    try:
        img = read_image(path)
    except InputError as exc:
        msg = str(exc)
        assert msg.startswith(str(path)), msg
        assert "\n" not in msg and len(msg) < 1000, msg
        return "refused"
    assert img.kind in KINDS
    assert img.data.ndim == 2 and min(img.data.shape) >= 2
    if img.data.dtype.kind == "f":
        assert np.all(np.isfinite(img.data))
    return "read"


def _check_network_outcome(path: Path):
    try:
        net = load_network(path)
    except InputError as exc:
        msg = str(exc)
        assert msg.startswith(str(path)), msg
        assert "\n" not in msg, msg
        return "refused"
    assert np.all(np.isfinite(net.vertices)) and net.n_cells >= 1
    assert np.all(net.cell_signed_area() >= 0)
    return "read"


@pytest.fixture(scope="module")
def seeds(tmp_path_factory):
    folder = tmp_path_factory.mktemp("seeds")
    return _seed_files(folder), _network_file(folder)


def _campaign(seeds, tmp_path, n_cases, seed):
    files, net = seeds
    rng = np.random.default_rng(seed)
    outcomes = {"read": 0, "refused": 0}
    for name, src in list(files.items()) + [("net.npz", net)]:
        original = src.read_bytes()
        for mname, mutate in MUTATIONS.items():
            for k in range(n_cases):
                p = tmp_path / f"{mname}{k}_{name}"
                p.write_bytes(mutate(original, rng))
                check = _check_network_outcome if name.endswith(".npz") else _check_image_outcome
                try:
                    outcomes[check(p)] += 1
                except AssertionError:
                    raise
                except Exception as exc:  # noqa: BLE001 - the point: nothing else may escape
                    pytest.fail(f"{mname} #{k} of {name} ({p}): {type(exc).__name__}: {exc}")
                p.unlink()
    return outcomes


def test_seed_files_read(seeds):
    files, net = seeds
    for p in files.values():
        assert _check_image_outcome(p) == "read", p
    assert _check_network_outcome(net) == "read"


def test_corrupted_files_are_read_or_refused_in_one_line(seeds, tmp_path):
    out = _campaign(seeds, tmp_path, N_CASES, seed=2026)
    assert out["refused"] > 0 and sum(out.values()) == 13 * 4 * N_CASES


@pytest.mark.slow
def test_corrupted_files_long_campaign(seeds, tmp_path):
    out = _campaign(seeds, tmp_path, 10 * N_CASES, seed=7)
    assert sum(out.values()) == 13 * 4 * 10 * N_CASES


# ---------------------------------------------------------------------------- huge declared sizes
def _tiff_with_size(path: Path, width: int, height: int):
    tifffile.imwrite(path, _raw(64))
    b = bytearray(path.read_bytes())
    with tifffile.TiffFile(path) as tf:
        tags = tf.pages[0].tags
        offs = {name: tags[name].valueoffset for name in ("ImageWidth", "ImageLength", "RowsPerStrip")}
        fmt = {name: ("<I" if tags[name].dtype == 4 else "<H") for name in offs}
    for name, value in (("ImageWidth", width), ("ImageLength", height), ("RowsPerStrip", height)):
        struct.pack_into(fmt[name], b, offs[name], value)
    path.write_bytes(bytes(b))


def _png_with_size(path: Path, width: int, height: int):
    Image.fromarray((_raw(64) // 8).astype(np.uint8)).save(path)
    b = bytearray(path.read_bytes())
    struct.pack_into(">II", b, 16, width, height)
    struct.pack_into(">I", b, 29, zlib.crc32(bytes(b[12:29])) & 0xFFFFFFFF)  # keep the IHDR CRC valid
    path.write_bytes(bytes(b))


def _npy_with_shape(path: Path, shape):
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": "<u2", "fortran_order": False, "shape": shape})
    path.write_bytes(buf.getvalue() + _raw(64).tobytes())


@pytest.mark.parametrize("size", [(100_000, 100_000), (65_535, 65_535), (30_000, 30_000), (2**31 - 1, 2)])
def test_huge_declared_tiff_is_refused_before_allocating(tmp_path, size):
    p = tmp_path / "huge.tif"
    _tiff_with_size(p, *size)
    with pytest.raises(InputError, match=r"too large|cannot|not a readable"):
        read_image(p)


@pytest.mark.parametrize("size", [(60_000, 60_000), (20_000, 20_000), (9_000, 9_000)])
def test_huge_declared_png_is_refused(tmp_path, size):
    p = tmp_path / "huge.png"
    _png_with_size(p, *size)
    with pytest.raises(InputError, match="too large"):
        read_image(p)


@pytest.mark.parametrize("shape", [(100_000, 100_000), (10_000, 10_000), (2, 2**40)])
def test_huge_declared_npy_is_refused_before_allocating(tmp_path, shape):
    p = tmp_path / "huge.npy"
    _npy_with_shape(p, shape)
    with pytest.raises(InputError, match="too large"):
        read_image(p)


def test_pixel_limit_is_configurable(tmp_path, monkeypatch):
    p = tmp_path / "ok.tif"
    tifffile.imwrite(p, _raw(64))
    assert read_image(p).shape == (64, 64)
    monkeypatch.setenv("CVTINFER_MAX_PIXELS", str(32 * 32))
    with pytest.raises(InputError, match="CVTINFER_MAX_PIXELS"):
        read_image(p)


def test_huge_declared_network_array_is_refused(tmp_path):
    p = _network_file(tmp_path)
    with zipfile.ZipFile(p) as z:
        items = {n: z.read(n) for n in z.namelist()}
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": "<f8", "fortran_order": False, "shape": (10**9, 2)})
    raw = items["vertices.npy"]
    items["vertices.npy"] = buf.getvalue() + raw[10 + int.from_bytes(raw[8:10], "little"):]
    with zipfile.ZipFile(p, "w") as z:
        for n, v in items.items():
            z.writestr(n, v)
    with pytest.raises(InputError):
        load_network(p)


# ---------------------------------------------------------------------------- well-formed zips, wrong content
_V = np.array([[0, 0], [1, 0], [1, 1], [0, 1.0]])
_CV, _CO = np.arange(4), np.array([0, 4])
BROKEN_NETWORKS = {
    "vertices as strings": dict(vertices=np.array([["a", "b"]] * 4), cell_vertices=_CV, cell_offsets=_CO),
    "complex vertices": dict(vertices=_V + 1j, cell_vertices=_CV, cell_offsets=_CO),
    "3-D vertices": dict(vertices=_V[None], cell_vertices=_CV, cell_offsets=_CO),
    "decreasing offsets": dict(vertices=_V, cell_vertices=_CV, cell_offsets=np.array([0, 4, 2, 4])),
    "NaN index": dict(vertices=_V, cell_vertices=np.array([0, 1, np.nan, 3]), cell_offsets=_CO),
    "index 2**62": dict(vertices=_V, cell_vertices=np.array([0, 1, 2**62, 3]), cell_offsets=_CO),
    "boolean indices": dict(vertices=_V, cell_vertices=np.array([True, False, True, False]), cell_offsets=_CO),
    "uint64 offsets": dict(vertices=_V, cell_vertices=_CV, cell_offsets=np.array([0, 2**64 - 1], dtype=np.uint64)),
    "box of 3": dict(vertices=_V, cell_vertices=_CV, cell_offsets=_CO, box=np.array([1.0, 2, 3])),
    "box as strings": dict(vertices=_V, cell_vertices=_CV, cell_offsets=_CO, box=np.array(["a", "b"])),
    "NaN box": dict(vertices=_V, cell_vertices=_CV, cell_offsets=_CO, box=np.array([np.nan, 1])),
    "border of 2": dict(vertices=_V, cell_vertices=_CV, cell_offsets=_CO, border=np.array([True, False])),
    "border as strings": dict(vertices=_V, cell_vertices=_CV, cell_offsets=_CO, border=np.array(["x"])),
    "meta a JSON list": dict(vertices=_V, cell_vertices=_CV, cell_offsets=_CO, meta=np.array("[1, 2]")),
    "meta a number": dict(vertices=_V, cell_vertices=_CV, cell_offsets=_CO, meta=np.array(3.5)),
    "meta bad JSON": dict(vertices=_V, cell_vertices=_CV, cell_offsets=_CO, meta=np.array("{oops")),
    "meta empty array": dict(vertices=_V, cell_vertices=_CV, cell_offsets=_CO, meta=np.array([], dtype="<U1")),
}


@pytest.mark.parametrize("case", list(BROKEN_NETWORKS))
def test_semantically_broken_network_files(tmp_path, case):
    """Valid zips of valid arrays that make no network: refused in one line (4 types escaped before)."""
    p = tmp_path / "net.npz"
    np.savez(p, **BROKEN_NETWORKS[case])
    with pytest.raises(InputError) as info:
        load_network(p)
    msg = str(info.value)
    assert msg.startswith(str(p)) and "\n" not in msg


# ---------------------------------------------------------------------------- libraries and scenes
@pytest.fixture(scope="module")
def small_library(tmp_path_factory):
    """The first 300 rows of the shipped static library, with a card whose checksum matches."""
    import pandas as pd

    from cvtinfer.calibration.build import file_sha256

    folder = tmp_path_factory.mktemp("lib")
    src = Path(__file__).resolve().parents[1] / "models" / "static.csv"
    if not src.exists():
        pytest.skip("shipped library not found")
    p = folder / "lib.csv"
    pd.read_csv(src).head(300).to_csv(p, index=False)
    card = json.loads(src.with_suffix(".json").read_text())
    card["csv_sha256"] = file_sha256(p)
    p.with_suffix(".json").write_text(json.dumps(card))
    return p


def test_corrupted_library_tables_and_cards_are_refused_or_read(small_library, tmp_path):
    from cvtinfer.errors import LibraryError
    from cvtinfer.inference.library import Library

    assert len(Library.read(small_library).table) == 300
    csv, card = small_library.read_bytes(), small_library.with_suffix(".json").read_bytes()
    rng = np.random.default_rng(3)
    outcomes = {"read": 0, "refused": 0}
    for target in ("card", "table", "table without card"):
        for mname, mutate in MUTATIONS.items():
            for _ in range(max(3, N_CASES // 4)):
                p = tmp_path / "lib.csv"
                p.with_suffix(".json").unlink(missing_ok=True)
                p.write_bytes(csv if target == "card" else mutate(csv, rng))
                if target != "table without card":
                    p.with_suffix(".json").write_bytes(mutate(card, rng) if target == "card" else card)
                try:
                    Library.read(p)
                    outcomes["read"] += 1
                except LibraryError as exc:
                    assert "\n" not in str(exc)
                    outcomes["refused"] += 1
                if target == "table":  # the card's checksum catches every change to the table
                    assert outcomes["refused"] > 0
    assert outcomes["refused"] > 0


def test_corrupted_scene_files_are_refused_or_read(tmp_path):
    import sim

    good = tmp_path / "good.toml"
    sim.scenes.cyclic(p0=4.2, e=0.3, seed=1).to_toml(good)
    original = good.read_bytes()
    rng = np.random.default_rng(4)
    for mname, mutate in MUTATIONS.items():
        for k in range(N_CASES):
            p = tmp_path / f"{mname}{k}.toml"
            p.write_bytes(mutate(original, rng))
            try:
                scene = sim.Scene.from_toml(p)
            except sim.SceneError as exc:
                assert str(exc).startswith(str(p)) or "phase" in str(exc) or "scene" in str(exc), exc
                continue
            assert scene.total_steps >= 0 and np.isfinite(scene.dt) and scene.dt > 0


def _real_data() -> Path | None:
    env = os.environ.get("CVTINFER_REAL_DATA")
    cand = [Path(env)] if env else []
    cand.append(Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "real")
    return next((c for c in cand if c.is_dir()), None)


@pytest.mark.realdata
def test_corrupted_real_files_are_read_or_refused(tmp_path):
    """Real TIFFs (odd ImageJ/OME headers, short stacks) corrupted in a temporary copy only."""
    root = _real_data()
    if root is None:
        pytest.skip("real data not found (../shared/data/real or CVTINFER_REAL_DATA)")
    files = sorted((p for p in root.rglob("*") if p.suffix.lower() in (".tif", ".tiff", ".png")),
                   key=lambda p: p.stat().st_size)[:6]
    assert files
    rng = np.random.default_rng(17)
    for src in files:
        original = src.read_bytes()
        for mname in ("truncate", "bitflip", "overwrite"):
            for k in range(max(4, N_CASES // 5)):
                p = tmp_path / f"{mname}{k}{src.suffix}"
                p.write_bytes(MUTATIONS[mname](original, rng))
                try:
                    _check_image_outcome(p)
                except AssertionError:
                    raise
                except Exception as exc:  # noqa: BLE001
                    pytest.fail(f"{mname} #{k} of {src.name}: {type(exc).__name__}: {exc}")
                p.unlink()
