"""``cvtinfer analyze`` through typer's CliRunner: single files, batches, bad input."""

import json

import numpy as np
import pytest
import tifffile
from typer.testing import CliRunner

from cvtinfer.cli import app
from cvtinfer.cli.analyze import expand_inputs
from cvtinfer.front.render import render_network, voronoi_network

runner = CliRunner()


def invoke(*args):
    # With a single registered command typer makes it the whole app (no sub-command name).
    cmd = ["analyze", *args] if len(app.registered_commands) > 1 else list(args)
    return runner.invoke(app, [str(a) for a in cmd])


class FakeLibrary:
    name = "fake"

    def infer(self, observables, *, reference_area=None, pixel_size=None):
        return {
            "scene": "static", "library": "fake",
            "e": {"value": 0.25, "low": 0.15, "high": 0.35},
            "p0": {"value": 4.0, "low": 3.9, "high": 4.1},
            "p0_eff": {"value": 3.2, "low": 3.1, "high": 3.3},
            "phase": "solid", "p_solid": 0.97, "in_distribution": False,
            "why_out_of_distribution": "far from the library",
            "identifiable": {"e": True, "p0": False, "p0_eff": True, "phase": True,
                             "note": "p0: the 90 % interval spans 60 % of the library's range"},
        }


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    r = render_network(voronoi_network(64, seed=2, lloyd=10), cell_diameter_px=20, seed=3)
    tifffile.imwrite(d / "a_labels.tif", r.labels.astype(np.uint16))
    tifffile.imwrite(d / "b_skeleton.tif", r.skeleton.astype(np.uint8) * 255)
    (d / "c_broken.tif").write_bytes(b"II*\x00garbage")
    (d / "notes.txt").write_text("not an image")
    return d


def files_in(path):
    return sorted(p.name for p in path.iterdir()) if path.exists() else []


def test_single_file_writes_outputs_and_says_which_kind(inputs, tmp_path):
    res = invoke(inputs / "a_labels.tif", "--no-infer", "--out", tmp_path / "out")
    assert res.exit_code == 0, res.output
    assert "kind labels" in res.stderr and "distinct integer" in res.stderr
    assert "⟨p⟩" in res.stdout and "P(6)" in res.stdout
    names = files_in(tmp_path / "out")
    assert names == sorted(
        ["a_labels.json", "a_labels_cells.csv", "a_labels_vertices.csv", "a_labels_edges.csv",
         "a_labels_network.npz", "a_labels_labels.tif", "a_labels_overlay.png"]
    )
    doc = json.loads((tmp_path / "out" / "a_labels.json").read_text())
    assert doc["kind"] == "labels" and doc["inference"] is None


def test_no_plot_and_no_out(inputs, tmp_path):
    res = invoke(inputs / "a_labels.tif", "--no-infer", "--no-plot", "--out", tmp_path / "o")
    assert res.exit_code == 0
    assert "a_labels_overlay.png" not in files_in(tmp_path / "o") and "a_labels.json" in files_in(tmp_path / "o")
    res = invoke(inputs / "a_labels.tif", "--no-infer")
    assert res.exit_code == 0 and "nothing written" in res.stderr


def test_inference_is_printed_as_a_table(inputs, tmp_path, monkeypatch):
    import cvtinfer.inference.library

    seen = {}

    def load(source, *a, **k):
        seen["source"] = source
        return FakeLibrary()

    monkeypatch.setattr(cvtinfer.inference.library.Library, "load", staticmethod(load))
    res = invoke(inputs / "a_labels.tif", "--scene", "cyclic", "--out", tmp_path)
    assert res.exit_code == 0, res.output
    assert seen["source"] == "cyclic"
    out = res.stdout
    assert "inference" in out and "p0_eff" in out and "solid" in out and "0.250" in out
    assert "[0.150, 0.350]" in out
    assert "far from the library" in out
    assert "identified" in out and "p0: the 90 % interval spans 60 %" in out
    doc = json.loads((tmp_path / "a_labels.json").read_text())
    assert doc["inference"]["phase"] == "solid"
    invoke(inputs / "a_labels.tif", "--library", "my_lib.csv", "--no-plot", "--out", tmp_path)
    assert seen["source"] == "my_lib.csv"


def test_batch_goes_on_past_bad_files_and_exits_2(inputs, tmp_path):
    res = invoke(inputs, "--no-infer", "--no-plot", "--out", tmp_path / "out")
    assert res.exit_code == 2
    err_lines = [l for l in res.stderr.splitlines() if l.startswith("error:")]
    assert len(err_lines) == 1 and "c_broken.tif" in err_lines[0]
    assert "Traceback" not in res.output
    assert "failed" in res.stdout and res.stdout.count("ok") >= 2  # summary table
    assert "1 of 3 inputs failed" in res.stderr
    names = files_in(tmp_path / "out")
    assert "a_labels.json" in names and "b_skeleton.json" in names
    assert not any(n.startswith("c_broken") for n in names)
    assert not any(n.startswith(".") for n in names)  # no temporary files


def test_single_bad_file_one_line_no_outputs(inputs, tmp_path):
    res = invoke(inputs / "c_broken.tif", "--no-infer", "--out", tmp_path / "out")
    assert res.exit_code == 2
    lines = [l for l in res.stderr.splitlines() if l.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:") and "c_broken.tif" in lines[0]
    assert files_in(tmp_path / "out") == []
    res = invoke(tmp_path / "missing.tif", "--no-infer")
    assert res.exit_code == 2 and "missing.tif" in res.stderr and "Traceback" not in res.output


def test_globs_and_folders_expand(inputs):
    assert [p.name for p in expand_inputs([str(inputs)])] == ["a_labels.tif", "b_skeleton.tif", "c_broken.tif"]
    assert [p.name for p in expand_inputs([str(inputs / "*_labels.tif")])] == ["a_labels.tif"]
    both = expand_inputs([str(inputs / "a_labels.tif"), str(inputs / "a_*.tif")])
    assert [p.name for p in both] == ["a_labels.tif"]  # no duplicates
    res = invoke(str(inputs / "[ab]_*.tif"), "--no-infer")
    assert res.exit_code == 0, res.output
    assert "a_labels" in res.stdout and "b_skeleton" in res.stdout  # the table shows the output stems


def test_same_stem_in_two_folders_does_not_collide(inputs, tmp_path):
    for sub in ("x", "y"):
        (tmp_path / sub).mkdir()
        (tmp_path / sub / "img.tif").write_bytes((inputs / "a_labels.tif").read_bytes())
    res = invoke(tmp_path / "x" / "img.tif", tmp_path / "y" / "img.tif", "--no-infer", "--no-plot", "--out", tmp_path / "o")
    assert res.exit_code == 0, res.output
    assert {"x_img.json", "y_img.json"} <= set(files_in(tmp_path / "o"))


@pytest.mark.parametrize(
    "args, match",
    [
        (["--kind", "photo"], "--kind"),
        (["--project", "median"], "--project"),
        (["--reference-area", "30"], "--pixel-size"),
    ],
)
def test_bad_options_fail_in_one_line(inputs, args, match):
    res = invoke(inputs / "a_labels.tif", "--no-infer", *args)
    assert res.exit_code == 2
    assert match in res.stderr and "Traceback" not in res.output


def test_forced_kind_is_used(inputs, tmp_path):
    res = invoke(inputs / "b_skeleton.tif", "--kind", "skeleton", "--no-infer")
    assert res.exit_code == 0 and "kind skeleton" in res.stderr


def test_interrupt_stops_cleanly(inputs, tmp_path, monkeypatch):
    import cvtinfer.pipeline as mod

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(mod, "analyze", interrupted)
    res = invoke(inputs, "--no-infer", "--out", tmp_path / "o")
    assert res.exit_code == 130 and "interrupted after 0 of 3" in res.stderr
    assert files_in(tmp_path / "o") == []


def test_readme_quick_start_on_the_shipped_library(tmp_path):
    from cvtinfer.inference.library import Library
    import cvtinfer.sample_data as samples

    assert "static" in Library.available(), "the tracked shipped library models/static.* is missing"
    res = invoke(samples.path("synthetic_raw.tif"), "--out", tmp_path)
    assert res.exit_code == 0, res.output
    doc = json.loads((tmp_path / "synthetic_raw.json").read_text())
    truth = json.loads(samples.path("synthetic_truth.json").read_text())
    inf = doc["inference"]
    assert inf["scene"] == "static" and inf["phase"] == "solid"  # p0_eff = 3.85 / 1.15
    assert inf["e"]["low"] - 0.05 <= truth["e"] <= inf["e"]["high"] + 0.05
    assert (tmp_path / "synthetic_raw_overlay.png").is_file()


def test_far_off_cell_diameter_is_warned(tmp_path):
    r = render_network(voronoi_network(64, seed=2, lloyd=10), cell_diameter_px=24, seed=3)
    tifffile.imwrite(tmp_path / "raw.tif", r.image)
    res = invoke(tmp_path / "raw.tif", "--no-infer", "--no-plot", "--cell-diameter", 9)
    assert res.exit_code == 0, res.output
    assert "the image's own estimate" in res.output
