"""Output sets: Fiji-ready labels, the label column, and sets that never mix two runs (kill tests)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import tifffile

from cvtinfer.front.render import render_network, voronoi_network
from cvtinfer.io.outputset import STAGING_SUFFIX, recover, verify_set
from cvtinfer.io.results import save_analysis, set_is_complete
from cvtinfer.pipeline import analyze

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def rendered():
    return render_network(voronoi_network(60, seed=4, lloyd=10), cell_diameter_px=22, snr=12, seed=2)


def _value_at_centroids(image, cells):
    rows = np.clip(np.round(cells["centroid_y"].to_numpy()).astype(int), 0, image.shape[0] - 1)
    cols = np.clip(np.round(cells["centroid_x"].to_numpy()).astype(int), 0, image.shape[1] - 1)
    return image[rows, cols]


def test_label_column_is_the_users_own_ids_and_labels_tif_matches(tmp_path, rendered):
    # the user's IDs: not consecutive, not starting at 1, with a junction/background value 0
    theirs = np.where(rendered.labels > 0, rendered.labels.astype(np.int64) * 7 + 1000, 0).astype(np.uint16)
    src = tmp_path / "mine.tif"
    tifffile.imwrite(src, theirs)
    paths = analyze(src, infer=False).save(tmp_path / "out", plot=False)
    cells = pd.read_csv(paths["cells"])
    assert list(cells.columns[:2]) == ["cell", "label"]
    convex = cells[cells.used]  # the centroid of a complete (convex) cell lies inside it
    np.testing.assert_array_equal(_value_at_centroids(theirs, convex), convex["label"].to_numpy())
    assert set(cells["label"]) <= set(np.unique(theirs)) - {0}
    with tifffile.TiffFile(paths["labels"]) as tf:
        assert tf.is_imagej and tf.pages[0].dtype == np.uint16
        written = tf.asarray()
    np.testing.assert_array_equal(_value_at_centroids(written, convex), convex["label"].to_numpy())
    # every label of the table is in the image, and nothing else
    assert set(np.unique(written)) - {0} == set(cells["label"])


def test_raw_input_labels_tif_is_joinable_and_large_ids_stay_exact(tmp_path, rendered):
    raw = tmp_path / "raw.tif"
    tifffile.imwrite(raw, (rendered.image * 1000).astype(np.float32))
    res = analyze(raw, infer=False, cell_diameter=22)
    paths = res.save(tmp_path / "out", plot=False)
    cells = pd.read_csv(paths["cells"])
    written = tifffile.imread(paths["labels"])
    inner = cells[cells.used]
    np.testing.assert_array_equal(_value_at_centroids(written, inner), inner["label"].to_numpy())
    # IDs beyond 16 bits: 32-bit float (ImageJ), exact below 2**24
    big = np.where(rendered.labels > 0, rendered.labels.astype(np.int64) + 5_000_000, 0).astype(np.uint32)
    src = tmp_path / "big.tif"
    tifffile.imwrite(src, big)
    p2 = analyze(src, infer=False).save(tmp_path / "out2", plot=False)
    with tifffile.TiffFile(p2["labels"]) as tf:
        assert tf.is_imagej and tf.pages[0].dtype == np.float32
        img = tf.asarray()
    c2 = pd.read_csv(p2["cells"])
    assert set(np.unique(img).astype(np.int64)) - {0} == set(c2["label"])
    assert c2["label"].min() > 5_000_000


def test_rois_need_roifile_and_match_the_polygons(tmp_path, rendered):
    roifile = pytest.importorskip("roifile")
    src = tmp_path / "l.tif"
    tifffile.imwrite(src, rendered.labels.astype(np.uint16))
    res = analyze(src, infer=False)
    paths = save_analysis(res, tmp_path / "out", plot=False, rois=True)
    rois = roifile.roiread(paths["rois"])
    assert len(rois) == res.network.n_cells
    np.testing.assert_allclose(rois[3].coordinates(), res.network.cell_coordinates(3) + 0.5, atol=1e-3)


def test_a_second_set_replaces_the_first_whole(tmp_path, rendered):
    src = tmp_path / "l.tif"
    tifffile.imwrite(src, rendered.labels.astype(np.uint16))
    res = analyze(src, infer=False)
    out = tmp_path / "out"
    save_analysis(res, out, plot=True, params={"run": 1})
    assert set_is_complete(out, "l", {"run": 1}) == (True, "")
    assert set_is_complete(out, "l", {"run": 2})[0] is False
    save_analysis(res, out, plot=False, params={"run": 2})
    assert not (out / "l_overlay.png").exists()  # the first run's overlay would mix the sets
    assert verify_set(out / "l.json") == (True, "")
    assert sorted(p.name for p in out.iterdir()) == sorted(
        f"l{s}" for s in (".json", "_cells.csv", "_vertices.csv", "_edges.csv", "_network.npz", "_labels.tif"))
    (out / "l_edges.csv").write_text("edge\n")
    ok, why = verify_set(out / "l.json")
    assert not ok and "l_edges.csv is not the one" in why


def test_abandoned_staging_folders_are_removed(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    dead = out / f".x.abc{STAGING_SUFFIX}"
    dead.mkdir()
    proc = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    import socket

    (dead / "OWNER").write_text(json.dumps({"pid": int(proc.stdout), "host": socket.gethostname()}))
    (dead / "x.json").write_text("{}")
    assert recover(out)["removed"] == [dead.name]
    assert not dead.exists()


_WRITER = textwrap.dedent("""
    import sys, time
    import numpy as np
    import cvtinfer.io.outputset as o
    from cvtinfer.io.results import save_analysis
    from cvtinfer.pipeline import analyze
    o._between_renames = lambda: time.sleep(float(sys.argv[3]))
    res = analyze(np.load(sys.argv[1]), kind="labels", infer=False)
    print("ready", flush=True)
    for run in range(10**6):
        res.cells["run"] = run  # every run's files differ, so a mixed set would show
        save_analysis(res, sys.argv[2], stem="t", plot=False, params={"run": run, "writer": sys.argv[4]})
""")


def _spawn(tmp_path, labels_npy, out, pause, tag):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    p = subprocess.Popen([sys.executable, "-c", _WRITER, str(labels_npy), str(out), str(pause), tag],
                         stdout=subprocess.PIPE, env=env, text=True)
    assert p.stdout.readline().strip() == "ready"
    return p


def _runs_in_set(out):
    """The run number each file of the set carries (the JSON's params, the CSV's text)."""
    doc = json.loads((out / "t.json").read_text())
    return doc["params"]


def test_kill_during_commit_never_leaves_a_mixed_set(tmp_path, rendered):
    labels = tmp_path / "labels.npy"
    np.save(labels, rendered.labels)
    out = tmp_path / "out"
    n_mixed_before, n_ok_after = 0, 0
    for k in range(4):
        p = _spawn(tmp_path, labels, out, pause=0.05, tag=f"w{k}")
        time.sleep(0.3 + 0.07 * k)  # somewhere inside a commit (each holds ~6 pauses of 50 ms)
        p.send_signal(signal.SIGKILL)
        p.wait()
        p.stdout.close()
        staged = list(out.glob(f".*{STAGING_SUFFIX}"))
        ok, _ = verify_set(out / "t.json")
        n_mixed_before += (not ok)
        assert staged or ok  # a set that does not verify always has its journal beside it
        recover(out)
        ok, why = verify_set(out / "t.json")
        assert ok, why
        n_ok_after += ok
        assert not list(out.glob(f".*{STAGING_SUFFIX}"))
    assert n_ok_after == 4
    # the kills did land inside commits (otherwise this test would prove nothing)
    assert n_mixed_before >= 1


def test_two_writers_on_one_folder_commit_whole_sets(tmp_path, rendered):
    labels = tmp_path / "labels.npy"
    np.save(labels, rendered.labels)
    out = tmp_path / "out"
    a = _spawn(tmp_path, labels, out, pause=0.0, tag="a")
    b = _spawn(tmp_path, labels, out, pause=0.0, tag="b")
    seen = set()
    deadline = time.time() + 3.0
    checks = 0
    while time.time() < deadline:
        from cvtinfer.io.outputset import folder_lock

        with folder_lock(out, shared=True):  # a reader that takes the shared lock sees whole sets
            ok, why = verify_set(out / "t.json")
            if (out / "t.json").exists():
                assert ok, why
                seen.add(_runs_in_set(out)["writer"])
                checks += 1
        time.sleep(0.01)
    for p in (a, b):
        p.send_signal(signal.SIGKILL)
        p.wait()
        p.stdout.close()
    recover(out)
    assert verify_set(out / "t.json")[0]
    assert seen == {"a", "b"} and checks > 20
