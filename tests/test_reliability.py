"""Reliability: kills at random moments, atomic files, batches with bad inputs, no code from data.

* ``cvtinfer calibrate`` (the real CLI, a process pool of 2) is SIGKILLed together with its
  workers at random moments, again and again, each time resumed with ``--resume``; the
  final library must be byte-identical to an uninterrupted run, and after every kill the
  library file is either absent or complete (never partial).
* Every writer (network, tissue, scene, library, card, analysis outputs) is SIGKILLed while
  it rewrites its files in a loop: each file left behind is whole and loadable.
* A batch with bad files of many kinds keeps every good result, identical to analysing the
  good files alone, and reports each bad one in one line.
* Nothing in cvtinfer or sim unpickles or evaluates data: a pickle bomb inside a ``.npy``,
  a network ``.npz`` with object arrays and code-like strings in JSON/TOML/CSV are refused or
  read as plain data, and the bomb's side effect never happens.
"""

from __future__ import annotations

import json
import os
import pickle
import re
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import tifffile
from typer.testing import CliRunner

import sim
from cvtinfer.cli import app
from cvtinfer.errors import InputError
from cvtinfer.geometry.network import Network, load_network

ROOT = Path(__file__).resolve().parents[1]
TINY = dict(n_cells=36, prep_motility_steps=300, prep_relax_steps=300, steps=300, ramp_steps=100)
GRID = dict(p0="3.8:4.2:0.2", e="0:0.2:0.2", seeds=1)  # 6 tissues x 4 views (exact + 3 rendered)


def _cli(out: Path, scene: Path, *extra: str) -> list[str]:
    code = "import sys; from cvtinfer.cli import app; sys.argv[0] = 'cvtinfer'; app()"
    grid = ["--p0", GRID["p0"], "--e", GRID["e"], "--seeds", str(GRID["seeds"])]
    return [sys.executable, "-c", code, "calibrate", "--scene", str(scene), *grid, "--workers", "2",
            "--no-fit", "--no-progress", "--out", str(out), *extra]


def _kill_group(proc: subprocess.Popen) -> None:
    try:
        os.killpg(proc.pid, signal.SIGKILL)  # the CLI and its pool workers (one session)
    except ProcessLookupError:
        pass
    proc.wait()


def _journal_jobs(journal: Path) -> int:
    """Finished jobs in a journal; every complete line must be valid JSON (only the last may be torn)."""
    if not journal.exists():
        return 0
    lines = journal.read_bytes().split(b"\n")
    recs = [json.loads(raw) for raw in lines[:-1]]
    return sum("key" in r for r in recs)


@pytest.fixture(scope="module")
def tiny_scene(tmp_path_factory):
    p = tmp_path_factory.mktemp("scene") / "tiny.toml"
    sim.scenes.static(p0=4.0, e=0.1, seed=0, **TINY).to_toml(p)
    return p


@pytest.fixture(scope="module")
def reference_library(tiny_scene, tmp_path_factory):
    """An uninterrupted in-process build (a pool gives the same bytes: tests/test_calibrate.py)."""
    from cvtinfer.calibration.build import calibrate

    out = tmp_path_factory.mktemp("ref") / "lib.csv"
    calibrate(tiny_scene, out, workers=1, progress=False, **GRID)
    return out


def _kill_and_resume(reference_library, tiny_scene, tmp_path, n_kills, seed):
    """Kill the CLI (and its workers) at random moments, resume, repeat; compare with the reference.

    A moment is drawn as a number of finished jobs j in 0..6 (0: during start-up, 6: while the
    table and card are written and the journal removed) plus 0-0.4 s more.
    """
    from cvtinfer.calibration.build import journal_path

    ref = reference_library
    out = tmp_path / "lib.csv"
    journal = journal_path(out)
    n_jobs = 6
    rng = np.random.default_rng(seed)
    kills = []
    for k in range(n_kills):
        proc = subprocess.Popen(_cli(out, tiny_scene, *(["--resume"] if k else [])), start_new_session=True,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        # the first kill lands among the jobs, later ones anywhere (start-up to final write)
        target = int(rng.integers(1, n_jobs)) if k == 0 else int(rng.integers(0, n_jobs + 1))
        extra = float(rng.uniform(0, 0.4))
        if k == 0:
            extra = 0.0  # the first kill must land among the jobs, even on a fast, idle machine
        deadline = time.time() + 120
        while proc.poll() is None and _journal_jobs(journal) < target and time.time() < deadline:
            time.sleep(0.01)
        time.sleep(extra)
        if proc.poll() is None:
            _kill_group(proc)
        kills.append((target, round(extra, 2), _journal_jobs(journal), proc.returncode, out.exists()))
        # after a kill the library is absent or complete, never partial
        if out.exists():
            assert out.read_bytes() == ref.read_bytes(), kills
        if proc.returncode == 0:
            break  # finished before the kill: nothing left to interrupt
    done = subprocess.run(_cli(out, tiny_scene, "--resume"), capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert out.read_bytes() == ref.read_bytes(), kills
    assert not journal.exists()
    card, ref_card = json.loads(out.with_suffix(".json").read_text()), json.loads(ref.with_suffix(".json").read_text())
    print("kills (target jobs, extra s, jobs in journal, return code, library written):", kills)  # -s; quoted in docs/robustness.md
    assert card["csv_sha256"] == ref_card["csv_sha256"] and card["n_tissues"] == ref_card["n_tissues"] == n_jobs
    return kills


def test_calibrate_sigkilled_at_random_moments_resumes_to_the_same_library(reference_library, tiny_scene, tmp_path):
    kills = _kill_and_resume(reference_library, tiny_scene, tmp_path, n_kills=2, seed=11)
    assert any(rc == -signal.SIGKILL and 0 < jobs < 6 for _, _, jobs, rc, _ in kills), kills


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_calibrate_many_kills(reference_library, tiny_scene, tmp_path, seed):
    _kill_and_resume(reference_library, tiny_scene, tmp_path, n_kills=6, seed=seed)


# ---------------------------------------------------------------------------- atomic writes under SIGKILL
WRITER = textwrap.dedent('''
    import sys, json
    from pathlib import Path
    import numpy as np, pandas as pd, sim, cvtinfer
    from cvtinfer.calibration.build import write_card
    from cvtinfer.geometry.network import Network
    from cvtinfer.geometry.voronoi import voronoi_tessellation
    out = Path(sys.argv[1])
    tissues = [sim.simulate(sim.scenes.none(p0=p0, seed=1, n_cells=100, prep_motility_steps=0,
                                            prep_relax_steps=0)) for p0 in (3.8, 4.2)]
    nets = [voronoi_tessellation(np.random.default_rng(s).uniform(0, 20, (400, 2)), box=[20, 20]) for s in (1, 2)]
    results = [cvtinfer.analyze(n, infer=False) for n in nets]
    scenes = [sim.scenes.static(p0=p0, e=0.1) for p0 in (3.8, 4.2)]
    tables = [pd.DataFrame({"x": np.arange(20000) * (k + 1)}) for k in (0, 1)]
    (out / "ready").write_text("1")
    i = 0
    while True:
        k = i % 2
        nets[k].save(out / "net.npz")
        tissues[k].save(out / "tissue.npz")
        scenes[k].to_toml(out / "scene.toml")
        write_card(out / "card.json", {"k": k, "pad": "x" * 200000})
        results[k].save(out / "analysis", stem="a", plot=False)
        i += 1
''')


def _check_written(folder: Path) -> None:
    if (folder / "net.npz").exists():
        assert load_network(folder / "net.npz").n_cells == 400
    if (folder / "tissue.npz").exists():
        assert sim.Tissue.load(folder / "tissue.npz").n_cells == 100
    if (folder / "scene.toml").exists():
        assert sim.Scene.from_toml(folder / "scene.toml").p0 in (3.8, 4.2)
    if (folder / "card.json").exists():
        assert json.loads((folder / "card.json").read_text())["k"] in (0, 1)
    a = folder / "analysis"
    if (a / "a.json").exists():
        assert json.loads((a / "a.json").read_text())["observables"]["n_cells"] == 400
    for name in ("a_cells.csv", "a_vertices.csv", "a_edges.csv"):
        if (a / name).exists():
            import pandas as pd

            assert len(pd.read_csv(a / name)) > 0
    if (a / "a_network.npz").exists():
        assert load_network(a / "a_network.npz").n_cells == 400


def test_writers_killed_mid_write_leave_whole_files(tmp_path):
    script = tmp_path / "writer.py"
    script.write_text(WRITER)
    rng = np.random.default_rng(5)
    for round_ in range(2):
        folder = tmp_path / f"w{round_}"
        folder.mkdir()
        proc = subprocess.Popen([sys.executable, str(script), str(folder)], start_new_session=True,
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        deadline = time.time() + 120
        while not (folder / "ready").exists():
            assert proc.poll() is None, proc.stderr.read().decode()
            assert time.time() < deadline
            time.sleep(0.02)
        time.sleep(float(rng.uniform(0.3, 2.0)))
        _kill_group(proc)
        proc.stderr.close()
        _check_written(folder)
        # whatever a kill leaves (a temporary, or an analysis' hidden staging folder, at most) never
        # shadows a real output name
        names = [p.name for p in folder.rglob("*")
                 if p.is_file() and not any(part.startswith(".") for part in p.relative_to(folder).parts[:-1])]
        assert all(n.startswith(".") or n in {"ready", "net.npz", "tissue.npz", "scene.toml", "card.json", "a.json",
                                              "a_cells.csv", "a_vertices.csv", "a_edges.csv", "a_network.npz",
                                              "a_labels.tif"}
                   or re.fullmatch(r"scene\.toml\.tmp\d+", n) for n in names), names


def test_failed_write_keeps_the_previous_file(tmp_path, monkeypatch):
    """A write that fails at the last moment (the rename) leaves the old file and no temporary."""
    net = Network.from_polygons([[[0, 0], [1, 0], [1, 1], [0, 1]]], meta={"v": 1})
    p = tmp_path / "n.npz"
    net.save(p)
    before = p.read_bytes()
    new = Network.from_polygons([[[0, 0], [2, 0], [2, 2], [0, 2]]], meta={"v": 2})

    def boom(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError):
        new.save(p)
    monkeypatch.undo()
    assert p.read_bytes() == before
    assert sorted(x.name for x in tmp_path.iterdir()) == ["n.npz"]


# ---------------------------------------------------------------------------- batches with bad files
def _good_images(folder: Path):
    from cvtinfer.front.render import render_network, voronoi_network

    good = []
    for k, seed in enumerate((1, 2)):
        r = render_network(voronoi_network(64, seed=seed, lloyd=10), cell_diameter_px=20, seed=seed)
        p = folder / f"good{k}_raw.tif"
        tifffile.imwrite(p, (r.image * 60000).astype(np.uint16))
        good.append(p)
        q = folder / f"good{k}_labels.tif"
        tifffile.imwrite(q, r.labels.astype(np.uint16))
        good.append(q)
    return good


class _Bomb:
    def __reduce__(self):
        return (os.system, (f"touch {os.environ.get('CVTINFER_BOMB', '/nonexistent/bomb')}",))


def _bad_images(folder: Path):
    bad = {}
    (folder / "empty.tif").write_bytes(b"")
    bad["empty.tif"] = "empty"
    good = folder / "good0_raw.tif"
    (folder / "truncated.tif").write_bytes(good.read_bytes()[:2000])
    bad["truncated.tif"] = "truncated|corrupt|cannot"
    (folder / "notes.tif").write_text("this is not an image\n")
    bad["notes.tif"] = "not a readable TIFF|not an image"
    np.save(folder / "uniform.npy", np.full((64, 64), 3, np.uint16))
    bad["uniform.npy"] = "uniform"
    np.save(folder / "bomb_seg.npy", np.array([_Bomb()], dtype=object), allow_pickle=True)
    bad["bomb_seg.npy"] = "pickle"
    nan = np.full((64, 64), np.nan, np.float32)
    tifffile.imwrite(folder / "nan.tif", nan)
    bad["nan.tif"] = "NaN"
    tifffile.imwrite(folder / "tiny.tif", np.zeros((1, 1), np.uint8))
    bad["tiny.tif"] = "1x1|pixels"
    return bad


def test_batch_with_bad_files_keeps_every_good_result(tmp_path, monkeypatch):
    bomb = tmp_path / "BOOM"
    monkeypatch.setenv("CVTINFER_BOMB", str(bomb))
    src = tmp_path / "in"
    src.mkdir()
    good = _good_images(src)
    bad = _bad_images(src)
    runner = CliRunner()
    res = runner.invoke(app, ["analyze", str(src), "--out", str(tmp_path / "out"), "--no-infer", "--no-plot"])
    assert res.exit_code == 2, res.output
    assert "unexpected" not in res.output and "Traceback" not in res.output
    for name, pattern in bad.items():
        lines = [ln for ln in res.output.splitlines() if ln.startswith("error:") and name in ln]
        assert len(lines) == 1, (name, res.output)
        assert re.search(pattern, lines[0], re.I), lines[0]
        stem = Path(name).stem
        assert not list((tmp_path / "out").glob(f"{stem}*")), f"outputs left for bad input {name}"
    assert f"{len(bad)} of {len(bad) + len(good)} inputs failed" in res.output
    assert not bomb.exists(), "a pickle in a data file was executed"
    # every good result equals the one from analysing that file alone
    for g in good:
        alone = tmp_path / "alone" / g.stem
        r1 = runner.invoke(app, ["analyze", str(g), "--out", str(alone), "--no-infer", "--no-plot"])
        assert r1.exit_code == 0, r1.output
        a = json.loads((alone / f"{g.stem}.json").read_text())["observables"]
        b = json.loads((tmp_path / "out" / f"{g.stem}.json").read_text())["observables"]
        assert a == b
        for suffix in ("_cells.csv", "_vertices.csv", "_edges.csv"):
            assert (alone / f"{g.stem}{suffix}").read_bytes() == (tmp_path / "out" / f"{g.stem}{suffix}").read_bytes()


# ---------------------------------------------------------------------------- huge images, memory bound
def test_huge_image_is_refused_in_one_line_by_the_cli(tmp_path):
    import struct

    p = tmp_path / "huge.tif"
    tifffile.imwrite(p, np.zeros((64, 64), np.uint8))
    b = bytearray(p.read_bytes())
    with tifffile.TiffFile(p) as tf:
        tags = tf.pages[0].tags
        for name in ("ImageWidth", "ImageLength", "RowsPerStrip"):
            struct.pack_into("<I" if tags[name].dtype == 4 else "<H", b, tags[name].valueoffset, 60000)
    p.write_bytes(bytes(b))
    # a 2 GiB address-space limit: reading must not even try to allocate the 3.4 GiB declared
    code = ("import resource, sys; resource.setrlimit(resource.RLIMIT_AS, (2 << 30, 2 << 30)); "
            "from cvtinfer.io.images import read_image; from cvtinfer.errors import InputError\n"
            "try:\n    read_image(sys.argv[1])\nexcept InputError as e:\n    print(e); sys.exit(2)\n")
    run = subprocess.run([sys.executable, "-c", code, str(p)], capture_output=True, text=True, timeout=120)
    assert run.returncode == 2, run.stderr
    assert "too large" in run.stdout and run.stdout.count("\n") == 1
    res = CliRunner().invoke(app, ["analyze", str(p), "--no-infer", "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and "too large" in res.output and "Traceback" not in res.output
    assert not (tmp_path / "o").exists() or not list((tmp_path / "o").iterdir())


@pytest.mark.slow
def test_memory_per_pixel_of_a_raw_image_stays_within_the_stated_bound(tmp_path):
    """Peak RSS of analysing a 2048 x 2048 raw image, over the imports: <= 200 bytes per pixel."""
    from cvtinfer.front.render import render_network, voronoi_network

    r = render_network(voronoi_network(10000, seed=1, lloyd=5), cell_diameter_px=20, seed=0)
    p = tmp_path / "raw.tif"
    tifffile.imwrite(p, (r.image * 60000).astype(np.uint16))
    code = textwrap.dedent('''
        import resource, sys, json
        import cvtinfer
        # import what the analysis uses first, so that the peak measures the analysis, not imports
        import cvtinfer.front.measurement, cvtinfer.front.segmentation, cvtinfer.front.labels  # noqa: F401
        import cvtinfer.io.images, cvtinfer.observables.summary, cvtinfer.pipeline  # noqa: F401
        base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        res = cvtinfer.analyze(sys.argv[1], infer=False)
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        print(json.dumps({"px": int(res.image.size), "delta_kib": peak - base}))
    ''')
    run = subprocess.run([sys.executable, "-c", code, str(p)], capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    m = json.loads(run.stdout.strip().splitlines()[-1])
    assert m["delta_kib"] * 1024 / m["px"] <= 200, m


# ---------------------------------------------------------------------------- no code from data
def test_sources_never_unpickle_or_evaluate():
    pattern = re.compile(r"\b(pickle\.loads?|cPickle|dill|cloudpickle|joblib\.load|marshal\.loads?|shelve\.open|"
                         r"read_pickle|torch\.load|yaml\.load|eval\(|exec\(|allow_pickle\s*=\s*True)")
    hits = []
    for pkg in ("cvtinfer", "sim"):
        for f in (ROOT / pkg).rglob("*.py"):
            for i, line in enumerate(f.read_text().splitlines(), 1):
                code = line.split("#", 1)[0]
                if pattern.search(code):
                    hits.append(f"{f.relative_to(ROOT)}:{i}: {line.strip()}")
    assert not hits, hits


def test_pickles_in_data_files_are_refused_and_never_run(tmp_path, monkeypatch):
    bomb = tmp_path / "BOOM"
    monkeypatch.setenv("CVTINFER_BOMB", str(bomb))
    from cvtinfer.io.images import read_image

    for name in ("cells_seg.npy", "x.npy", "hidden.tif"):
        p = tmp_path / name
        with open(p, "wb") as fh:  # a .npy of an object array (any suffix: the magic decides)
            np.save(fh, np.array([_Bomb()], dtype=object), allow_pickle=True)
        with pytest.raises(InputError):
            read_image(p)
    raw = tmp_path / "raw.pkl"
    raw.write_bytes(pickle.dumps(_Bomb()))
    with pytest.raises(InputError):
        read_image(raw)
    # a network archive whose meta is an object array
    net = tmp_path / "net.npz"
    np.savez(net, vertices=np.zeros((3, 2)), cell_vertices=np.arange(3), cell_offsets=np.array([0, 3]),
             meta=np.array([_Bomb()], dtype=object))
    with pytest.raises(InputError, match="object arrays are refused|not a"):
        load_network(net)
    assert not bomb.exists()


def test_code_like_strings_in_text_data_stay_strings(tmp_path):
    payload = "__import__('os').system('touch " + str(tmp_path / "BOOM") + "')"
    net = Network.from_polygons([[[0, 0], [1, 0], [1, 1], [0, 1]]], meta={"note": payload, "scene": payload})
    net.save(tmp_path / "n.npz")
    assert load_network(tmp_path / "n.npz").meta["note"] == payload
    scene = tmp_path / "s.toml"
    sim.scenes.static(p0=3.9).to_toml(scene)
    scene.write_text(scene.read_text().replace('name = "static"', f"name = {json.dumps(payload)}"))
    assert sim.Scene.from_toml(scene).name == payload
    assert not (tmp_path / "BOOM").exists()


def test_failed_scene_write_leaves_no_temporary(tmp_path, monkeypatch):
    p = tmp_path / "s.toml"
    sim.scenes.static(p0=3.9).to_toml(p)
    before = p.read_bytes()

    def boom(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError):
        sim.scenes.static(p0=4.2).to_toml(p)
    monkeypatch.undo()
    assert p.read_bytes() == before and sorted(x.name for x in tmp_path.iterdir()) == ["s.toml"]


def test_resume_detects_a_corrupted_journal_line(tiny_scene, reference_library, tmp_path):
    from cvtinfer.calibration.build import calibrate, journal_path

    out = tmp_path / "lib.csv"
    with pytest.raises(KeyboardInterrupt):
        calibrate(tiny_scene, out, workers=1, progress=False, _stop_after=3, **GRID)
    j = journal_path(out)
    lines = j.read_bytes().split(b"\n")
    rec = json.loads(lines[1])
    rec["rows"][0]["mean_p"] += 1e-3  # one flipped digit's worth
    lines[1] = json.dumps(rec).encode()
    j.write_bytes(b"\n".join(lines))
    calibrate(tiny_scene, out, workers=1, progress=False, resume=True, **GRID)
    assert out.read_bytes() == reference_library.read_bytes()
