"""The second hardening round (issue 15), class by class: each test names the class it guards.

1. journal lines trusted without their header      5. unbounded work
2. archives decompressed without bounds            6. one line means one line
3. names used as paths                              8. plausibility (noise is not tissue)
4. readers that escape with tracebacks

Every case here failed on cvtinfer 0.1.0 (a traceback, a silent mix, an allocation of GiBs, a
two-line error or "tissue" found in noise); ``docs/robustness.md`` has the counts.
"""

from __future__ import annotations

import io
import json
import os
import resource
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

import sim
from cvtinfer.calibration.build import View, calibrate, journal_path
from cvtinfer.cli import app
from cvtinfer.errors import InputError, LibraryError, NetworkError, display_path, error_line, one_line
from cvtinfer.geometry.network import Network, load_network
from cvtinfer.inference.library import Library, scene_cache_path
from fuzzing import fake_job

ROOT = Path(__file__).resolve().parents[1]
TINY = dict(n_cells=36, prep_motility_steps=300, prep_relax_steps=300, steps=300, ramp_steps=100)
GRID = dict(p0="3.8:4.2:0.2", e="0:0.2:0.2", seeds=1)  # 6 tissues
EXACT = (View("exact"),)


def _rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


# =============================================================================== 1. journals
def _cal(scene, out, **kw):
    args = dict(GRID, views=EXACT, workers=1, progress=False, job_fn=fake_job)
    if isinstance(scene, str):
        args["overrides"] = TINY
    args.update(kw)
    return calibrate(scene, out, **args)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("ref") / "lib.csv"
    _cal("static", out)
    return out


def _interrupted(out, scene="static", after=3, **kw):
    with pytest.raises(KeyboardInterrupt):
        _cal(scene, out, _stop_after=after, **kw)
    return journal_path(out)


def _flip_bit(data: bytes, where: int) -> bytes:
    a = bytearray(data)
    a[where] ^= 0x04
    return bytes(a)


def test_journal_of_another_protocol_with_a_damaged_header_is_refused(tmp_path):
    """The issue's case: a quench journal whose header lost a bit entered a static library."""
    out = tmp_path / "lib.csv"
    j = _interrupted(out, scene="quench")
    data = j.read_bytes()
    j.write_bytes(_flip_bit(data, data.index(b'"quench"') + 2))  # the header's scene name
    before = j.read_bytes()
    with pytest.raises(LibraryError, match="not an intact journal header"):
        _cal("static", out, resume=True)
    assert not out.exists() and j.read_bytes() == before  # nothing used, nothing written


def test_journal_without_its_header_is_refused(tmp_path):
    out = tmp_path / "lib.csv"
    j = _interrupted(out)
    j.write_bytes(b"".join(j.read_bytes().splitlines(keepends=True)[1:]))
    with pytest.raises(LibraryError, match="cannot be tied to this run"):
        _cal("static", out, resume=True)
    assert not out.exists()


def test_intact_lines_of_another_run_refuse_the_whole_journal(tmp_path, reference):
    a, b = tmp_path / "a" / "lib.csv", tmp_path / "b" / "lib.csv"
    ja, jb = _interrupted(a, after=2), _interrupted(b, scene="quench", after=3)
    foreign = jb.read_bytes().splitlines(keepends=True)[-1]  # intact, of the quench run
    ja.write_bytes(ja.read_bytes() + foreign)
    with pytest.raises(LibraryError, match="line 4 belongs to another run"):
        _cal("static", a, resume=True)
    assert not a.exists()


def test_intact_line_with_rows_of_another_protocol_is_refused(tmp_path):
    """A line re-checksummed after its rows were swapped still cannot carry another protocol."""
    from cvtinfer.calibration import journal as jmod

    out = tmp_path / "lib.csv"
    j = _interrupted(out)
    lines = j.read_bytes().splitlines(keepends=True)
    rec = json.loads(lines[1])
    rec.pop("check")
    rec["rows"][0]["protocol_hash"] = "0" * 16
    lines[1] = jmod._encode(rec)
    j.write_bytes(b"".join(lines))
    with pytest.raises(LibraryError, match="row of another protocol or view"):
        _cal("static", out, resume=True)


def test_old_format_journal_is_refused(tmp_path):
    """0.1.0 journals (format 1, no run identity) cannot prove which run they belong to."""
    out = tmp_path / "lib.csv"
    j = _interrupted(out)
    lines = [json.loads(x) for x in j.read_bytes().splitlines()]
    old = [{"header": {**lines[0]["header"], "format": 1}}] + [{k: v for k, v in r.items() if k not in ("run", "check")}
                                                                for r in lines[1:]]
    j.write_text("".join(json.dumps(r) + "\n" for r in old))
    with pytest.raises(LibraryError, match="journal header"):
        _cal("static", out, resume=True)


def test_journal_of_other_views_is_refused(tmp_path):
    out = tmp_path / "lib.csv"
    _interrupted(out)
    with pytest.raises(LibraryError, match="differs in views"):
        _cal("static", out, resume=True, views=(View("exact"), View("img24")))


def test_damaged_job_lines_are_rerun_and_the_result_is_identical(tmp_path, reference):
    out = tmp_path / "lib.csv"
    j = _interrupted(out, after=4)
    lines = j.read_bytes().splitlines(keepends=True)
    lines[2] = _flip_bit(lines[2], 30)  # fails its checksum
    lines[3] = lines[3][:-1] + b"}\n"   # no longer JSON
    j.write_bytes(b"".join(lines) + b'{"run": "torn')  # and a torn tail
    calls = []

    def counting(job):
        calls.append(job["key"])
        return fake_job(job)
    _cal("static", out, resume=True, job_fn=counting)
    assert len(calls) == 6 - 2  # two damaged lines redone, two intact ones kept
    assert out.read_bytes() == reference.read_bytes()


def test_an_overlong_journal_line_is_skipped_not_read_into_memory(tmp_path, reference, monkeypatch):
    monkeypatch.setenv("CVTINFER_MAX_JSON", "4096")
    out = tmp_path / "lib.csv"
    j = _interrupted(out, after=3)
    lines = j.read_bytes().splitlines(keepends=True)
    j.write_bytes(b"".join(lines[:2]) + b'{"pad": "' + b"x" * 100_000 + b'"}\n' + b"".join(lines[2:]))
    _cal("static", out, resume=True)
    assert out.read_bytes() == reference.read_bytes() and not j.exists()


def test_a_refused_journal_is_left_as_it_was(tmp_path):
    out = tmp_path / "lib.csv"
    j = _interrupted(out)
    j.write_bytes(j.read_bytes() + b'{"run": "torn')
    before = j.read_bytes()
    with pytest.raises(LibraryError, match="differs in p0"):
        _cal("static", out, resume=True, p0="3.8:4.0:0.2")
    assert j.read_bytes() == before


def test_a_failed_start_leaves_no_journal(tmp_path, monkeypatch):
    distributed = pytest.importorskip("distributed")

    def refuse(*a, **k):
        raise OSError("connection refused")
    monkeypatch.setattr(distributed, "Client", refuse)
    out = tmp_path / "lib.csv"
    with pytest.raises(LibraryError, match="cannot connect"):
        _cal("static", out, scheduler="tcp://127.0.0.1:9")
    assert sorted(p.name for p in tmp_path.iterdir()) == []
    # and a failed restart keeps the journal of the interrupted run as it was
    j = _interrupted(out)
    before = j.read_bytes()
    with pytest.raises(LibraryError, match="cannot connect"):
        _cal("static", out, scheduler="tcp://127.0.0.1:9", resume=True)
    assert j.read_bytes() == before


def test_cli_failed_start_exits_2_and_leaves_nothing(tmp_path):
    out = tmp_path / "lib.csv"
    r = CliRunner().invoke(app, ["calibrate", "--p0", "3.9", "--e", "0", "--seeds", "1", "--no-fit", "--cells", "36",
                                 "--scheduler", "not-a-scheduler-address", "--no-progress", "--out", str(out)])
    assert r.exit_code == 2 and "Traceback" not in r.output, r.output
    assert list(tmp_path.iterdir()) == []


# =============================================================================== 2. archives
def _net_arrays():
    g = np.stack(np.meshgrid(np.arange(4.0), np.arange(4.0)), -1)
    polys = [[g[i, j], g[i, j + 1], g[i + 1, j + 1], g[i + 1, j]] for i in range(3) for j in range(3)]
    return Network.from_polygons(polys, meta={"source": "test"})


def _zip_with(path: Path, members: dict[str, bytes], *, compression=zipfile.ZIP_STORED):
    with zipfile.ZipFile(path, "w", compression=compression) as z:
        for name, data in members.items():
            z.writestr(name, data)


def _npy(arr) -> bytes:
    buf = io.BytesIO()
    np.save(buf, arr)
    return buf.getvalue()


def _npy_header(descr: str, shape) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": descr, "fortran_order": False, "shape": shape})
    return buf.getvalue()


def _members(net: Network) -> dict[str, bytes]:
    return {"vertices.npy": _npy(net.vertices), "cell_vertices.npy": _npy(net.cell_vertices),
            "cell_offsets.npy": _npy(net.cell_offsets), "meta.npy": _npy(np.array(json.dumps(net.meta)))}


def _zeros_member(path: Path, name: str, header: bytes, n_bytes: int, base: dict[str, bytes]):
    """An archive whose member ``name`` is ``header`` + ``n_bytes`` zeros, deflated (a zip bomb)."""
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=1) as z:
        for k, v in base.items():
            if k != name:
                z.writestr(k, v)
        with z.open(name, "w", force_zip64=True) as fh:
            fh.write(header)
            chunk = bytes(1 << 24)
            while n_bytes > 0:
                fh.write(chunk[:min(n_bytes, len(chunk))])
                n_bytes -= len(chunk)


@pytest.mark.parametrize("mib", [256, pytest.param(3 << 10, marks=pytest.mark.slow)])
def test_an_unused_huge_member_is_never_decompressed(tmp_path, mib):
    """The issue's case: a 3 MB file with one unused 3 GiB member was measured normally at 3.1 GiB RSS."""
    net = _net_arrays()
    p = tmp_path / "net.npz"
    _zeros_member(p, "padding.npy", _npy_header("<f8", (mib << 17,)), mib << 20, _members(net))
    assert p.stat().st_size < mib << 13  # < 1/128 of what it holds
    before = _rss_mib()
    back = load_network(p)
    assert back.n_cells == 9 and _rss_mib() - before < 50


@pytest.mark.parametrize("mib", [256, pytest.param(4 << 10, marks=pytest.mark.slow)])
def test_a_huge_declared_known_member_is_refused_before_decompressing(tmp_path, monkeypatch, mib):
    """The issue's case: a 4 MB file reached 8.7 GiB RSS through a known member."""
    monkeypatch.setenv("CVTINFER_MAX_VERTICES", str(1 << 20))  # 16 MiB of vertices at most
    net = _net_arrays()
    p = tmp_path / "net.npz"
    _zeros_member(p, "vertices.npy", _npy_header("<f8", (mib << 16, 2)), mib << 20, _members(net))
    before = _rss_mib()
    with pytest.raises(InputError, match="declares"):
        load_network(p)
    assert _rss_mib() - before < 50


@pytest.mark.parametrize("case", ["shape beyond the bound", "truncated data", "data beyond the shape", "bzip2 member",
                                  "duplicate member", "object array", "structured dtype", "meta of 10^8 chars"])
def test_malformed_members_are_refused_in_one_line(tmp_path, case):
    net = _net_arrays()
    members = _members(net)
    compression = zipfile.ZIP_STORED
    if case == "shape beyond the bound":
        members["cell_vertices.npy"] = _npy_header("<i8", (1 << 40,)) + bytes(64)
    elif case == "truncated data":
        members["vertices.npy"] = members["vertices.npy"][:-40]
    elif case == "data beyond the shape":
        members["vertices.npy"] = members["vertices.npy"] + bytes(16)
    elif case == "bzip2 member":
        compression = zipfile.ZIP_BZIP2
    elif case == "object array":
        members["meta.npy"] = _npy_header("|O", (1,)) + b"\x80\x04N."
    elif case == "structured dtype":
        members["vertices.npy"] = _npy(np.zeros(16, dtype=[("x", "<f8"), ("y", "<f8")]))
    elif case == "meta of 10^8 chars":
        members["meta.npy"] = _npy_header("<U100000000", ()) + bytes(64)
    p = tmp_path / "net.npz"
    _zip_with(p, members, compression=compression)
    if case == "duplicate member":
        with zipfile.ZipFile(p, "a") as z, pytest.warns(UserWarning, match="Duplicate"):
            z.writestr("vertices.npy", members["vertices.npy"])
    with pytest.raises(InputError) as info:
        load_network(p)
    msg = str(info.value)
    assert msg.startswith(str(p)) and "\n" not in msg


def test_archives_with_varying_member_names_read_under_one_spec(tmp_path):
    """read_npz(other=...): every member checked (tree files name theirs by ensemble); a total bound."""
    from cvtinfer.io.untrusted import ArraySpec, read_npz

    p = tmp_path / "t.npz"
    np.savez(p, header=np.array("{}"), **{f"e{i}.value": np.arange(10.0) for i in range(3)})
    got = read_npz(p, {"header": ArraySpec("U", (0,), 1, max_itemsize=400)}, other=ArraySpec("f", (1,), 100))
    assert sorted(got) == ["e0.value", "e1.value", "e2.value", "header"] and got["e2.value"].sum() == 45.0
    with pytest.raises(InputError, match="at most 100 are read"):
        read_npz(p, {}, other=ArraySpec("f", (1,), 100), max_total=100)
    with pytest.raises(InputError, match="at most 5 are read"):
        read_npz(p, {"header": ArraySpec("U", (0,), 1, max_itemsize=400)}, other=ArraySpec("f", (1,), 5))


def test_network_with_extra_members_still_loads(tmp_path):
    net = _net_arrays()
    p = tmp_path / "net.npz"
    _zip_with(p, {**_members(net), "notes.npy": _npy(np.arange(5)), "readme.txt": b"hello"})
    assert load_network(p).n_cells == 9


# =============================================================================== 3. names as paths
HOSTILE_NAMES = ["/abs/path", "../../..", "..", ".", "a/../../b", "x\x00y", "line\nbreak", "C:\\win\\path",
                 "~root", "-rf", " ", "é" * 300, "a" * 5000]


@pytest.mark.parametrize("name", HOSTILE_NAMES)
def test_scene_names_cannot_leave_the_cache(tmp_path, monkeypatch, name):
    monkeypatch.setenv("CVTINFER_CACHE", str(tmp_path / "cache"))
    scene = sim.scenes.static(p0=4.0).replace(name=name)
    target = scene_cache_path(scene)
    root = os.path.realpath(tmp_path / "cache" / "libraries")
    assert os.path.dirname(os.path.realpath(target)) == root
    assert target.name.endswith(f"-{scene.protocol_hash()}.csv") and len(target.name) < 80


@given(st.text(min_size=1, max_size=200))
@settings(max_examples=150)
def test_path_components_are_single_safe_components(name):
    from cvtinfer.io.untrusted import path_component

    c = path_component(name)
    assert c and c not in (".", "..") and os.sep not in c and "\x00" not in c and len(c) <= 48
    assert all(ch.isascii() and (ch.isalnum() or ch in "._-") for ch in c) and not c.startswith(".")


def test_a_hostile_scene_name_through_the_scene_file(tmp_path, monkeypatch):
    """find_for_scene looks only inside the cache, whatever the name in the TOML says."""
    monkeypatch.setenv("CVTINFER_CACHE", str(tmp_path / "cache"))
    outside = tmp_path / "outside.csv"
    outside.write_text("p0,e,p0_eff,seed\n")
    scene = sim.scenes.static(p0=4.0, **TINY).replace(name=str(tmp_path / "outside"))
    f = tmp_path / "s.toml"
    scene.to_toml(f)
    assert Library.find_for_scene(f) is None  # it looked for cache/libraries/<safe name>-<hash>.csv


# =============================================================================== 4. readers
# (small_library: tests/conftest.py)
def _with_card(small_library, tmp_path, change) -> Path:
    p = tmp_path / "lib.csv"
    p.write_bytes(small_library.read_bytes())
    card = json.loads(small_library.with_suffix(".json").read_text())
    change(card)
    p.with_suffix(".json").write_text(json.dumps(card))
    return p


def _set(path: str, value):
    def change(card):
        *head, last = path.split(".")
        d = card
        for k in head:
            d = d[k]
        d[last] = value
    return change


MALFORMED_CARDS = {
    "k a string": ("inference.k", "10", "inference.k"),
    "k zero": ("inference.k", 0, "inference.k"),
    "k fractional": ("inference.k", 2.5, "inference.k"),
    "k boolean": ("inference.k", True, "inference.k"),
    "k beyond the table": ("inference.k", 900, "inference.k"),
    "unknown feature column": (None, lambda c: c["inference"]["features"].__setitem__(-1, "no_such_column"),
                               "inference.features"),
    "features a string": ("inference.features", "mean_p", "inference.features"),
    "features empty": ("inference.features", [], "inference.features"),
    "inference a list": ("inference", [1, 2], "inference"),
    "inference a string": ("inference", "knn", "inference"),
    "views not a list": ("inference.views", "img24", "inference.views"),
    "views naming a missing view": ("inference.views", ["img99"], "inference.views"),
    "unknown method": ("inference.method", "svm", "inference.method"),
    "negative quantile": ("inference.calibration.q.e", -1.0, "inference.calibration.q.e"),
    "calibration a list": ("inference.calibration", [], "inference.calibration"),
    "weights of wrong length": ("inference.weights.e", [1.0, 2.0], "inference.weights.e"),
    "weights a number": ("inference.weights", 3, "inference.weights"),
    "grid seeds zero": ("grid.seeds", 0, "grid.seeds"),
    "checksum not hex": ("csv_sha256", "x" * 64, "csv_sha256"),
    "area_pins_e a string": ("area_pins_e", "yes", "area_pins_e"),
    "name a number": ("name", 7, "name"),
    "adequacy k of 2**64": ("inference.adequacy.k", -(2**64), "inference.adequacy.k"),
    "adequacy k beyond the table": ("inference.adequacy.k", 500, "inference.adequacy.k"),
    "adequacy a list": ("inference.adequacy", [], "inference.adequacy"),
    "targets naming a missing column": ("inference.targets", ["e", "p0", "p0_eff", "sigma_area", "sigma_p0",
                                                              "shear_modulus", "no_such_target"], "inference.targets"),
    "weights of an unknown target": ("inference.weights.sigma_x", [1.0], "inference.weights.sigma_x"),
}


@pytest.mark.parametrize("case", list(MALFORMED_CARDS))
def test_malformed_cards_are_refused_naming_the_file_and_the_field(small_library, tmp_path, case):
    field, value, named = MALFORMED_CARDS[case]
    p = _with_card(small_library, tmp_path, value if field is None else _set(field, value))
    with pytest.raises(LibraryError) as info:
        Library.read(p)
    msg = str(info.value)
    assert msg.startswith(str(tmp_path)) and named in msg and "\n" not in msg, msg


_json_with_tricky_strings = st.recursive(
    st.none() | st.integers() | st.text(alphabet='[]{}"\\ab', max_size=8),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(alphabet='[]{"\\k', max_size=4), inner,
                                                                 max_size=3), max_leaves=20)


def _true_depth(v) -> int:
    if isinstance(v, dict):
        return 1 + max(map(_true_depth, v.values()), default=0)
    if isinstance(v, list):
        return 1 + max(map(_true_depth, v), default=0)
    return 0


@given(_json_with_tricky_strings)
@settings(max_examples=300)
def test_the_depth_scan_counts_brackets_outside_strings_only(value):
    """The linear scan behind loads_json against the depth of the parsed value (strings full of
    brackets, quotes and backslashes)."""
    from cvtinfer.io.untrusted import _nesting_depth

    assert _nesting_depth(json.dumps(value).encode()) == _true_depth(value)


def test_deeply_nested_card_is_refused_not_a_recursion_error(small_library, tmp_path):
    p = tmp_path / "lib.csv"
    p.write_bytes(small_library.read_bytes())
    p.with_suffix(".json").write_text('{"name": "x", "notes": ' + "[" * 200_000 + "]" * 200_000 + "}")
    with pytest.raises(LibraryError, match="nested 200001 deep"):
        Library.read(p)


def test_deeply_nested_network_meta_is_refused(tmp_path):
    net = _net_arrays()
    p = tmp_path / "net.npz"
    _zip_with(p, {**_members(net), "meta.npy": _npy(np.array('{"a": ' + "[" * 100_000 + "]" * 100_000 + "}"))})
    with pytest.raises(NetworkError, match="meta nested"):
        load_network(p)


def test_library_whose_targets_are_infinite_is_refused_before_fitting(small_library, tmp_path):
    t = pd.read_csv(small_library)
    t["e"] = np.inf
    p = tmp_path / "lib.csv"
    t.to_csv(p, index=False)  # no card: nothing to check a checksum against
    with pytest.raises(LibraryError, match="column 'e' is not a finite number in 300 of 300 rows"):
        Library.read(p)


def test_cards_are_validated_once_per_library_not_per_image(small_library, tmp_path, monkeypatch):
    import cvtinfer.inference.library as libmod

    calls = []
    real = libmod.validate_table
    monkeypatch.setattr(libmod, "validate_table", lambda *a, **k: (calls.append(1), real(*a, **k))[1])
    images = [str(ROOT / "sample_data" / n) for n in ("synthetic_labels.tif", "synthetic_skeleton.png",
                                                      "synthetic_raw.tif")]
    r = CliRunner().invoke(app, ["analyze", *images, "--library", str(small_library), "--no-plot", "--out",
                                 str(tmp_path / "o")])
    assert r.exit_code == 0, r.output
    assert len(calls) == 1


_json = st.recursive(st.none() | st.booleans() | st.integers(-10**6, 10**6) | st.floats(allow_nan=False,
                     allow_infinity=False) | st.text(max_size=8),
                     lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=4),
                     max_leaves=12)
_FIELDS = ["inference", "inference.k", "inference.method", "inference.features", "inference.views",
           "inference.calibration", "inference.calibration.q", "inference.weights", "inference.weights.p0",
           "inference.cv", "grid", "views", "name", "scene", "area_pins_e", "n_tissues"]


@given(field=st.sampled_from(_FIELDS), value=_json)
@settings(max_examples=60)
def test_any_json_in_a_card_field_is_read_and_fitted_or_refused(small_library, tmp_path_factory, field, value):
    """Whatever a collaborator puts in a field: a library that fits and infers, or one LibraryError."""
    tmp = tmp_path_factory.mktemp("card")
    try:
        p = _with_card(small_library, tmp, _set(field, value))
    except (KeyError, TypeError):
        return  # the field's parent was replaced by a non-object in an earlier part of the path
    try:
        lib = Library.read(p)
        res = lib.infer({"mean_p": 4.0, "var_p": 0.02, "p6": 0.4, "delta_cvt": 0.15, "n_cells": 100})
    except LibraryError as exc:
        assert "\n" not in str(exc)
        return
    assert res["phase"] in ("solid", "fluid")


# =============================================================================== 5. unbounded work
def _one_error_line(r):
    lines = [ln for ln in r.output.splitlines() if ln.strip()]
    assert r.exit_code == 2 and len(lines) == 1 and lines[0].startswith("error:"), r.output
    return lines[0]


def test_simulate_a_billion_cells_is_refused_at_once(tmp_path):
    out = tmp_path / "t.npz"
    line = _one_error_line(CliRunner().invoke(app, ["simulate", "--p0", "3.9", "--cells", "1000000000", "--out",
                                                    str(out)]))
    assert "1000000000" in line and ("CVTINFER_MAX_CELLS" in line or "n_cells must be <= 1000000" in line)
    assert not out.exists()


@pytest.mark.parametrize("edit, match", [
    (lambda t: t.replace("\nsteps = 5000\n", "\nsteps = 1000000000000\n", 1), "cell-steps"),
    (lambda t: t.replace("dt = 0.01", "dt = 1000000.0"), "zeta"),
    (lambda t: t.replace("dt = 0.01", "dt = 1e-300"), "could not move"),
    (lambda t: "a = " + "[" * 50_000 + "]" * 50_000 + "\n" + t, "nested too deeply"),
    (lambda t: t + "# " + "x" * (2 << 20) + "\n", "at most"),
], ids=["1e12 steps", "dt 1e6", "dt 1e-300", "nested TOML", "2 MiB scene"])
def test_absurd_scene_files_are_refused_before_simulating(tmp_path, edit, match):
    scene = tmp_path / "s.toml"
    sim.scenes.static(p0=3.9, e=0.1).to_toml(scene)
    scene.write_text(edit(scene.read_text()))
    out = tmp_path / "t.npz"
    line = _one_error_line(CliRunner().invoke(app, ["simulate", "--scene", str(scene), "--out", str(out)]))
    assert match in line and str(scene) in line, line
    # the calibration's entry refuses the same scene file
    r = CliRunner().invoke(app, ["calibrate", "--scene", str(scene), "--p0", "3.9", "--e", "0", "--seeds", "1",
                                 "--no-fit", "--no-progress", "--out", str(tmp_path / "l.csv")])
    assert match in _one_error_line(r)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]


def test_calibrate_with_a_billion_seeds_is_refused_before_making_jobs(tmp_path):
    line = _one_error_line(CliRunner().invoke(app, ["calibrate", "--seeds", "1000000000", "--no-fit", "--out",
                                                    str(tmp_path / "l.csv")]))
    assert "tissues" in line and "CVTINFER_MAX_JOBS" in line


def test_long_runs_print_an_estimate(tmp_path, monkeypatch):
    import cvtinfer.cli.simulate as simcli

    monkeypatch.setattr(simcli, "LONG_RUN_S", 0.0)
    r = CliRunner().invoke(app, ["simulate", "--p0", "3.9", "--protocol", "none", "--cells", "36", "--out",
                                 str(tmp_path / "t.npz")])
    assert r.exit_code == 0, r.output
    assert "simulating 36 cells x" in r.output and "(estimate)" in r.output


# =============================================================================== 6. one line
ODD_NAMES = ["two\nlines.tif", "cr\rreturn.tif", "esc\x1b[2J.tif", "tab\tname.tif", "sep\u2028x.tif",
             os.fsdecode(b"bad\xffutf8.tif"), "nul-free\x7fdel.tif"]


def _assert_one_safe_line(text: str):
    assert "\n" not in text and "\r" not in text and "\x1b" not in text and "\u2028" not in text, repr(text)
    text.encode("utf-8")  # printable: no lone surrogates


@pytest.mark.parametrize("name", ODD_NAMES, ids=repr)
def test_errors_about_odd_file_names_are_one_line(tmp_path, name):
    from cvtinfer.io.images import read_image

    p = tmp_path / name
    p.write_bytes(b"not an image")
    for call, err in ((lambda: read_image(p), InputError), (lambda: load_network(p), InputError),
                      (lambda: Library.read(p), LibraryError)):
        with pytest.raises(err) as info:
            call()
        _assert_one_safe_line(str(info.value))
        assert display_path(p) in str(info.value)
    r = CliRunner().invoke(app, ["measure", str(p)])
    assert r.exit_code == 2
    _assert_one_safe_line(r.output.strip())
    r = CliRunner().invoke(app, ["simulate", "--scene", str(tmp_path / (name + ".toml")), "--out", str(p)])
    assert r.exit_code == 2
    _assert_one_safe_line(r.output.strip())


def test_analyze_batch_error_for_a_name_with_a_newline_is_one_line(tmp_path):
    p = tmp_path / "two\nlines.tif"
    p.write_bytes(b"not an image")
    r = CliRunner().invoke(app, ["analyze", str(p), "--no-infer", "--out", str(tmp_path / "o")])
    assert r.exit_code == 2
    assert [ln for ln in r.output.splitlines() if ln.strip()] == [r.output.strip()]


@given(st.text(max_size=60), st.text(max_size=200))
@settings(max_examples=200)
def test_every_error_message_is_one_printable_line(name, message):
    for text in (str(InputError(message, path=name or None)), error_line(OSError(2, message, name)),
                 error_line(ValueError(message), path=name or None), one_line(message)):
        _assert_one_safe_line(text)
        assert len(text) <= 600 + len(display_path(name)) + 2


# =============================================================================== 8. plausibility
def _assessed(image, **kw):
    from cvtinfer.front.measurement import measure_image
    from cvtinfer.front.plausibility import assess

    m = measure_image(image, **kw)
    return assess(m.network, m.observables, image=m.image if m.kind == "raw" else None, labels=m.labels)


@pytest.mark.parametrize("name", ["gaussian", "float x 1e30", "float x 1e300", "uniform uint8", "poisson",
                                  "blurred sigma 1", "speckle", "grid"])
def test_noise_and_other_non_tissue_is_flagged(name):
    from scipy import ndimage as ndi

    rng = np.random.default_rng(3)
    shape = (128, 128)
    image = {
        "gaussian": lambda: rng.normal(size=shape),
        "float x 1e30": lambda: rng.normal(size=shape) * 1e30,
        "float x 1e300": lambda: rng.normal(size=shape) * 1e300,
        "uniform uint8": lambda: rng.integers(0, 256, shape).astype(np.uint8),
        "poisson": lambda: rng.poisson(5, shape).astype(np.uint16),
        "blurred sigma 1": lambda: ndi.gaussian_filter(rng.normal(size=shape), 1.0),
        "speckle": lambda: (rng.random(shape) < 0.5).astype(np.uint8) * 255,
        "grid": lambda: (((np.arange(96) % 12 == 0)[:, None] | (np.arange(96) % 12 == 0)[None, :]) * 255
                         ).astype(np.uint8),
    }[name]()
    q = _assessed(image)
    assert q["plausible"] is False and q["reasons"], q
    json.dumps(q, allow_nan=False)


@pytest.mark.parametrize("d, snr", [(16, 6.0), (24, 10.0), (36, 15.0), (20, 4.0)])
def test_rendered_tissues_are_plausible(d, snr):
    from cvtinfer.front.render import render_network, voronoi_network

    r = render_network(voronoi_network(120, seed=d, lloyd=10), cell_diameter_px=d, snr=snr, seed=1)
    for image, kind in ((r.image, "raw"), (r.labels, "labels"), (r.skeleton, "skeleton")):
        q = _assessed(image, kind=kind)
        assert q["plausible"], (kind, q)


def test_junction_contrast_against_a_hand_computed_value():
    """Boundaries at +8 over interiors of unit Gaussian noise: contrast 8 / (1.4826 MAD) ≈ 8."""
    from cvtinfer.front.plausibility import junction_contrast

    labels = (np.arange(16).reshape(4, 4).repeat(32, 0).repeat(32, 1) + 1)
    rng = np.random.default_rng(0)
    image = rng.normal(size=labels.shape)
    b = np.zeros(labels.shape, bool)
    b[:, 1:] |= labels[:, 1:] != labels[:, :-1]
    b[:, :-1] |= labels[:, 1:] != labels[:, :-1]
    b[1:, :] |= labels[1:, :] != labels[:-1, :]
    b[:-1, :] |= labels[1:, :] != labels[:-1, :]
    image[b] += 8.0
    inside = image[~b]  # independent: every non-boundary pixel, MAD by hand
    expected = (np.median(image[b]) - np.median(inside)) / (1.4826 * np.median(np.abs(inside - np.median(inside))))
    assert junction_contrast(image, labels) == pytest.approx(expected, rel=0.05)
    assert junction_contrast(image * 1e300, labels) == pytest.approx(junction_contrast(image, labels), rel=1e-9)
    assert junction_contrast(-image, labels) < 0


def _clean_render(d=30, **kw):
    """A rendered junction image and the front end's own segmentation of it (cells that tile)."""
    from cvtinfer.front.measurement import measure_image
    from cvtinfer.front.render import render_network, voronoi_network

    r = render_network(voronoi_network(100, seed=5, lloyd=10), cell_diameter_px=d, snr=10.0, seed=2, **kw)
    m = measure_image(r.image)
    return m.image, m.labels


def _split_cells(labels):
    """Every cell cut in two by a vertical line through its centroid: boundaries off the junctions."""
    out = labels.copy()
    rows, cols = np.indices(labels.shape)
    n = int(labels.max())
    cx = np.bincount(labels.ravel(), cols.ravel(), n + 1) / np.maximum(np.bincount(labels.ravel(), minlength=n + 1), 1)
    right = (labels > 0) & (cols > cx[labels])
    out[right] += n
    return out


def _merge_neighbours(labels):
    """Pairs of neighbouring cells merged into one: junctions inside cells."""
    a, b = labels[:, :-1].ravel(), labels[:, 1:].ravel()
    pairs = {(int(min(x, y)), int(max(x, y))) for x, y in zip(a, b) if x != y and x > 0 and y > 0}
    parent = np.arange(int(labels.max()) + 1)
    used = set()
    for x, y in sorted(pairs):
        if x not in used and y not in used:
            parent[y] = x
            used.update((x, y))
    return parent[labels]


def test_segmentation_support_is_quiet_on_a_clean_segmentation():
    from cvtinfer.front.plausibility import segmentation_support

    image, labels = _clean_render()
    q = segmentation_support(image, labels)
    assert q["dark_boundaries"] < 0.02 and q["crossed_cells"] < 0.05, q


def test_cells_split_off_the_junctions_are_flagged():
    from cvtinfer.front.plausibility import THRESHOLDS, assess, segmentation_support
    from cvtinfer.front.labels import network_from_labels
    from cvtinfer.observables.summary import measure

    image, labels = _clean_render()
    split = _split_cells(labels)
    q = segmentation_support(image, split)
    assert q["dark_boundaries"] > 3 * THRESHOLDS["dark_boundaries"][1], q
    net = network_from_labels(split)
    verdict = assess(net, measure(net), image=image, labels=split)
    assert not verdict["plausible"] and any("where the stain is dark" in x for x in verdict["reasons"])


def test_cells_merged_across_junctions_are_flagged():
    from cvtinfer.front.plausibility import THRESHOLDS, segmentation_support

    image, labels = _clean_render()
    merged = _merge_neighbours(labels)
    assert len(np.unique(merged)) < 0.7 * len(np.unique(labels))
    q = segmentation_support(image, merged)
    assert q["crossed_cells"] > 3 * THRESHOLDS["crossed_cells"][1], q


def test_segmentation_support_ignores_label_ids_and_the_background():
    """Sparse, huge or shifted ids give the same numbers; boundaries with the background never count."""
    from cvtinfer.front.plausibility import segmentation_support

    image, labels = _clean_render()
    ref = segmentation_support(image, labels)
    sparse = np.where(labels > 0, labels.astype(np.int64) * 1_000_003 + 7, 0)
    assert segmentation_support(image, sparse) == ref
    negative_bg = np.where(labels > 0, labels, -1)
    assert segmentation_support(image, negative_bg) == ref
    # a frame of background around the cells: the cells' edges along it are not boundaries
    framed = labels.copy()
    framed[:12], framed[-12:], framed[:, :12], framed[:, -12:] = 0, 0, 0, 0
    dark = image.copy()
    dark[framed == 0] = image.min()  # the background is dark: its edges would all read "dark"
    q = segmentation_support(dark, framed)
    assert q["dark_boundaries"] < 0.02, q


def test_segmentation_support_abstains_where_it_cannot_measure():
    from cvtinfer.front.plausibility import segmentation_support

    image, labels = _clean_render(d=11, blur_px=2.5)  # junctions too wide for the cells to have an interior
    assert segmentation_support(image, labels)["crossed_cells"] is None
    bad = image.astype(float)
    bad[0, 0] = np.nan
    assert segmentation_support(bad, labels) == {"dark_boundaries": None, "crossed_cells": None}
    assert segmentation_support(np.zeros((64, 64)), np.ones((64, 64), int)) == {"dark_boundaries": None,
                                                                               "crossed_cells": None}


def _real_data():
    for c in (os.environ.get("CVTINFER_REAL_DATA"), ROOT / ".." / "shared" / "data" / "real",
              Path("/work/shared/data/real")):
        if c and Path(c).is_dir():
            return Path(c)
    return None


def _real_root() -> Path:
    root = _real_data()
    if root is None:
        pytest.skip("real data not found (../shared/data/real or CVTINFER_REAL_DATA)")
    return root


@pytest.mark.realdata
@pytest.mark.parametrize("name", ["epitools/_datasets/8bitDataset/test_image.tif",  # raw z-stack
                                  "epitools/sample_data/8bitDataset/test_image-projected.tif",  # float raw
                                  "epitools/sample_data/8bitDataset/test_image-projected-segmented.tif",  # labels
                                  "forsys/examples/data/in_vivo/t_0.tif"])  # skeleton
def test_small_real_images_of_each_kind_are_plausible(name):
    q = _assessed(_real_root() / name)
    assert q["plausible"], q


@pytest.mark.slow
@pytest.mark.realdata
def test_real_images_are_plausible_unless_two_cell_sizes_defeat_the_segmentation():
    files = sorted(_real_root().rglob("*.tif"))
    assert len(files) >= 10
    for f in files:
        q = _assessed(f)
        if "skeletor_pupal_abdomen/Images" in f.as_posix():
            # histoblasts among larval cells, segmented raw with one cell diameter: the stain does
            # not support the segmentation (benchmarks/results/plausibility/summary.md); Frame_1
            # clearly (junctions through 16 % of the cells), Frame_4 near the threshold (9 %)
            if f.name == "Frame_1.tif":
                assert not q["plausible"] and any("junction runs through" in x for x in q["reasons"]), (f.name, q)
            continue
        assert q["plausible"], (f.name, q)
