"""Bounded fuzz of the file readers: no mutant escapes as a crash, blows up memory or mixes runs.

The mutants and the judgement of each outcome live in ``tests/fuzzing.py`` (also used by the long
campaign ``benchmarks/fuzz_readers.py``): images (every format the front end reads) and network
files mutated byte by byte (truncation, bit flips, overwritten runs, foreign magic headers) and
structurally (members of another dtype or shape, huge declared shapes, unknown or missing members,
other compressions, odd ``meta``); library tables and model cards (bytes, and any JSON in any
card field); scene TOML files (bytes, and odd values in any line); calibration journals (lines
lost, repeated, damaged or taken from another run). Each reader must return a valid result or
refuse with its own one-line error naming the file; a resumed journal must give the library of
an uninterrupted run or be refused. Any other exception, a warning (warnings are errors here) or
a MemoryError is a failure. The case count is fixed (seeded), so the run is bounded; set
``CVTINFER_FUZZ_CASES`` for a longer campaign (``-m slow`` runs 10x more of the byte mutants).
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
from cvtinfer.geometry.network import load_network
from cvtinfer.io.images import read_image
from fuzzing import (MUTATIONS, _raw, api, card_structural, check_image, check_journal, check_library, check_network,
                     check_scene, interrupted_journal, build, journal_structural, network_structural, seed_images,
                     seed_network, tiff_with_size, zip_members)

API = api()

N_CASES = int(os.environ.get("CVTINFER_FUZZ_CASES", "40"))  # mutants per seed file and mutation kind


def _judge(check, *args, label: str) -> str:
    """The outcome of one mutant; anything but a result or the reader's own error fails the test."""
    try:
        return check(API, *args)
    except AssertionError:
        raise
    except Exception as exc:  # noqa: BLE001 - the point: nothing else may escape
        pytest.fail(f"{label}: {type(exc).__name__}: {exc}")


@pytest.fixture(scope="module")
def seeds(tmp_path_factory):
    folder = tmp_path_factory.mktemp("seeds")
    return seed_images(folder), seed_network(folder)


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
                check = check_network if name.endswith(".npz") else check_image
                outcomes[_judge(check, p, label=f"{mname} #{k} of {name} ({p})")] += 1
                p.unlink()
    return outcomes


def test_seed_files_read(seeds):
    files, net = seeds
    for p in files.values():
        assert check_image(API, p) == "read", p
    assert check_network(API, net) == "read"


def test_corrupted_files_are_read_or_refused_in_one_line(seeds, tmp_path):
    out = _campaign(seeds, tmp_path, N_CASES, seed=2026)
    assert out["refused"] > 0 and sum(out.values()) == 13 * 4 * N_CASES


@pytest.mark.slow
def test_corrupted_files_long_campaign(seeds, tmp_path):
    out = _campaign(seeds, tmp_path, 10 * N_CASES, seed=7)
    assert sum(out.values()) == 13 * 4 * 10 * N_CASES


# ---------------------------------------------------------------------------- huge declared sizes
_tiff_with_size = tiff_with_size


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
    p = seed_network(tmp_path)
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
# (small_library: tests/conftest.py)
def test_corrupted_library_tables_and_cards_are_refused_or_read(small_library, tmp_path):
    from cvtinfer.inference.library import Library

    assert len(Library.read(small_library).table) == 300
    csv, card = small_library.read_bytes(), small_library.with_suffix(".json").read_bytes()
    rng = np.random.default_rng(3)
    outcomes = {"read": 0, "refused": 0}
    for target in ("card", "table", "table without card"):
        for mname, mutate in MUTATIONS.items():
            for k in range(max(3, N_CASES // 4)):
                p = tmp_path / "lib.csv"
                p.with_suffix(".json").unlink(missing_ok=True)
                p.write_bytes(csv if target == "card" else mutate(csv, rng))
                if target != "table without card":
                    p.with_suffix(".json").write_bytes(mutate(card, rng) if target == "card" else card)
                got = _judge(check_library, p, target == "card", label=f"{mname} #{k} of the {target}")
                outcomes[got] += 1
                if target == "table":  # the card's checksum catches every change to the table
                    assert got == "refused" or p.read_bytes() == csv
    assert outcomes["refused"] > 0


def test_cards_with_any_json_in_any_field_are_refused_or_work(small_library, tmp_path):
    """JSON-level mutants of the card: every field replaced by another JSON value, deleted or nested deep."""
    card = json.loads(small_library.with_suffix(".json").read_text())
    rng = np.random.default_rng(5)
    p = tmp_path / "lib.csv"
    p.write_bytes(small_library.read_bytes())
    outcomes = {"read": 0, "refused": 0}
    for k in range(3 * N_CASES):
        p.with_suffix(".json").write_text(card_structural(card, rng))
        outcomes[_judge(check_library, p, label=f"card mutant #{k}")] += 1
    assert outcomes["refused"] > 0 and outcomes["read"] > 0


def test_structurally_broken_network_archives_are_refused_or_read(tmp_path):
    base = zip_members(seed_network(tmp_path))
    rng = np.random.default_rng(6)
    outcomes = {"read": 0, "refused": 0}
    for k in range(3 * N_CASES):
        p = tmp_path / "mutant.npz"
        p.write_bytes(network_structural(base, rng))
        outcomes[_judge(check_network, p, label=f"network mutant #{k}")] += 1
    assert outcomes["refused"] > 0 and outcomes["read"] > 0


def _scene_text():
    import sim

    return sim.scenes.cyclic(p0=4.2, e=0.3, seed=1).to_toml()


def test_corrupted_scene_files_are_refused_or_read(tmp_path):
    from fuzzing import scene_structural

    original = _scene_text().encode()
    rng = np.random.default_rng(4)
    for mname, mutate in MUTATIONS.items():
        for k in range(N_CASES):
            p = tmp_path / f"{mname}{k}.toml"
            p.write_bytes(mutate(original, rng))
            _judge(check_scene, p, label=f"{mname} #{k} of a scene")
    for k in range(2 * N_CASES):
        p = tmp_path / f"structural{k}.toml"
        p.write_text(scene_structural(original.decode(), rng))
        _judge(check_scene, p, label=f"scene mutant #{k}")


def test_mutated_journals_are_refused_or_resume_to_the_uninterrupted_library(tmp_path):
    """No mutant of a journal (lines lost, repeated, damaged, or from another run) mixes runs."""
    ref = tmp_path / "ref" / "lib.csv"
    build(API, "static", ref)
    reference = ref.read_bytes()
    own = interrupted_journal(API, "static", tmp_path / "own" / "lib.csv", after=4)
    foreign = interrupted_journal(API, "quench", tmp_path / "foreign" / "lib.csv", after=5)
    rng = np.random.default_rng(8)
    outcomes = {"read": 0, "refused": 0, "mixed": 0}
    for k in range(N_CASES):
        out = tmp_path / f"m{k}" / "lib.csv"
        out.parent.mkdir()
        API.journal_path(out).write_bytes(journal_structural(own, foreign, rng))
        outcomes[_judge(check_journal, out, reference, label=f"journal mutant #{k}")] += 1
    assert outcomes["mixed"] == 0, outcomes
    assert outcomes["refused"] > 0 and outcomes["read"] > 0, outcomes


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
                _judge(check_image, p, label=f"{mname} #{k} of {src.name}")
                p.unlink()
