"""Batches: workers, a Dask scheduler, --resume, the 80-column table and its marks, metadata pixel size."""

from __future__ import annotations

import json

import numpy as np
import pytest
import tifffile
from rich.console import Console
from typer.testing import CliRunner

from cvtinfer.cli import app
from cvtinfer.cli.analyze import _print_summary, short_name
from cvtinfer.front.render import render_network, voronoi_network

runner = CliRunner()


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    d = tmp_path_factory.mktemp("batch")
    for k in range(3):
        r = render_network(voronoi_network(50, seed=k, lloyd=10), cell_diameter_px=20, seed=k)
        tifffile.imwrite(d / f"img{k}.tif", r.labels.astype(np.uint16), imagej=True, resolution=(4.0, 4.0),
                         metadata={"unit": "um"})  # 0.25 µm per pixel in the ImageJ header
    return d


def _outputs(out):
    return {p.name: p.read_bytes() for p in sorted(out.iterdir())}


def test_two_workers_write_what_one_writes(folder, tmp_path):
    one = runner.invoke(app, ["analyze", str(folder), "--no-infer", "--no-plot", "--out", str(tmp_path / "one")])
    two = runner.invoke(app, ["analyze", str(folder), "--no-infer", "--no-plot", "--workers", "2",
                              "--out", str(tmp_path / "two")])
    assert one.exit_code == 0 and two.exit_code == 0, two.output
    a, b = _outputs(tmp_path / "one"), _outputs(tmp_path / "two")
    assert sorted(a) == sorted(b)
    for name in a:
        if name.endswith(".csv"):
            assert a[name] == b[name], name


def test_dask_scheduler(folder, tmp_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as c:
        res = runner.invoke(app, ["analyze", str(folder), "--no-infer", "--no-plot", "--scheduler",
                                  c.scheduler_address, "--out", str(tmp_path / "o")])
    assert res.exit_code == 0, res.output
    assert {f"img{k}.json" for k in range(3)} <= set(p.name for p in (tmp_path / "o").iterdir())


@pytest.mark.slow
def test_unreachable_dask_scheduler_is_one_line(folder):
    bad = runner.invoke(app, ["analyze", str(folder), "--no-infer", "--scheduler", "tcp://127.0.0.1:9"])
    assert bad.exit_code == 2 and "cannot connect" in bad.stderr and "Traceback" not in bad.output


def test_resume_skips_complete_sets_and_redoes_the_rest(folder, tmp_path):
    out = tmp_path / "o"
    args = ["analyze", str(folder), "--no-infer", "--no-plot", "--out", str(out)]
    assert runner.invoke(app, args).exit_code == 0
    (out / "img1_edges.csv").write_text("edge\n")   # a damaged set
    (out / "img2.json").unlink()                    # an unfinished one
    stamp = (out / "img0.json").stat().st_mtime_ns
    res = runner.invoke(app, args + ["--resume"])
    assert res.exit_code == 0, res.output
    assert res.stderr.count("skipped") == 1 and "img0.tif: skipped" in res.stderr
    assert (out / "img0.json").stat().st_mtime_ns == stamp
    assert (out / "img2.json").exists() and (out / "img1_edges.csv").read_text() != "edge\n"
    # other options: everything is redone
    res = runner.invoke(app, args + ["--resume", "--cell-diameter", "18"])
    assert res.exit_code == 0 and "skipped" not in res.stderr
    assert runner.invoke(app, ["analyze", str(folder), "--resume"]).exit_code == 2  # needs --out


def test_pixel_size_comes_from_the_metadata_and_is_reported(folder, tmp_path):
    res = runner.invoke(app, ["analyze", str(folder / "img0.tif"), "--no-infer", "--no-plot", "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    assert "0.25 µm per pixel from the file's ImageJ resolution (unit um)" in res.stderr
    import pandas as pd

    cells = pd.read_csv(tmp_path / "img0_cells.csv")
    np.testing.assert_allclose(cells["area_um2"], cells["area"] * 0.0625)
    res = runner.invoke(app, ["analyze", str(folder / "img0.tif"), "--no-infer", "--no-plot", "--pixel-size", "0.5",
                              "--out", str(tmp_path / "given")])
    cells = pd.read_csv(tmp_path / "given" / "img0_cells.csv")
    np.testing.assert_allclose(cells["area_um2"], cells["area"] * 0.25)  # the option wins


def _summary(name, **inf):
    base = {"e": {"value": 0.161, "low": 0.112, "high": 0.21}, "p0_eff": {"value": 3.344, "low": 3.228, "high": 3.46},
            "phase": "solid", "in_distribution": True, "identifiable": {"e": True, "p0_eff": True, "phase": True}}
    base.update(inf)
    return (name, {"status": "ok", "n_cells": 215, "mean_p": 3.771, "inference": base, "quality": None})


def test_batch_table_fits_80_columns_and_marks_what_not_to_trust():
    rows = [
        _summary("control_experiment_2024_03_01_fov_0001.tif"),
        _summary("b.tif", in_distribution=False),
        _summary("c.tif", adequacy={"ok": False, "verdict": "ppc"}, confident=False,
                 identifiable={"e": False, "p0_eff": True, "phase": True}),
        ("noise.tif", {"status": "ok", "n_cells": 40, "mean_p": 4.4, "inference": None,
                       "quality": {"plausible": False, "reasons": ["contrast"]}}),
        ("broken.tif", {"status": "failed", "error": "x"}),
        ("done.tif", {"status": "skipped"}),
        _summary("wide_values_everywhere.tif", in_distribution=False, adequacy={"ok": False},
                 e={"value": 0.22, "low": 0.0, "high": 0.5}, p0_eff={"value": 4.05, "low": 2.47, "high": 5.8},
                 identifiable={"e": False, "p0_eff": False, "phase": False}),
    ]
    rows[-1][1]["n_cells"] = 12345
    con = Console(width=80, record=True, highlight=False)
    _print_summary(con, rows)
    text = con.export_text()
    lines = text.splitlines()
    assert max(len(l) for l in lines) <= 80
    assert short_name("control_experiment_2024_03_01_fov_0001.tif") in text
    assert len(short_name("x" * 40 + ".tif")) == 13 and short_name("x" * 40 + ".tif").endswith(".tif")
    assert len(lines) == 15  # title, header, rule, 7 rows, 5 legend lines: nothing wrapped
    # nothing cut by the table itself: the only ellipses are those of shortened file names
    assert text.count("…") == 2 and "4.05 2.47–5.80?" in text and "OOD model" in text
    row = {l.split()[0]: l for l in lines if l.split() and l.split()[0] in ("b.tif", "c.tif", "noise.tif",
                                                                            "broken.tif", "done.tif")}
    assert row["b.tif"].rstrip().endswith("OOD")
    assert "model" in row["c.tif"] and "0.16 .11–.21?" in row["c.tif"]
    assert row["noise.tif"].rstrip().endswith("seg")
    assert row["broken.tif"].rstrip().endswith("failed") and row["done.tif"].rstrip().endswith("done")
    for key in ("OOD:", "model:", "seg:", "?:", "done:"):
        assert any(l.strip().startswith(key) for l in lines), key
    assert "p0_eff (90 %)" in text and "3.34 3.23–3.46" in text


def test_out_of_distribution_rows_are_red():
    from cvtinfer.cli.analyze import summary_row

    assert summary_row(*_summary("b.tif", in_distribution=False))[1] == "bold red"
    assert summary_row(*_summary("a.tif"))[1] is None


def test_concurrent_runs_on_one_folder_leave_whole_sets(folder, tmp_path):
    """Issue 15 item 7: two analyze runs writing the same --out at once."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    from cvtinfer.io.outputset import verify_set

    root = Path(__file__).resolve().parents[1]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(root), os.environ.get("PYTHONPATH", "")]))
    out = tmp_path / "o"
    cmd = [sys.executable, "-m", "cvtinfer", "analyze", str(folder), "--no-infer", "--no-plot", "--out", str(out)]
    procs = [subprocess.Popen(cmd + ["--cell-diameter", d], env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL) for d in ("18", "22")]
    assert [p.wait() for p in procs] == [0, 0]
    for k in range(3):
        ok, why = verify_set(out / f"img{k}.json")
        assert ok, why
        assert json.loads((out / f"img{k}.json").read_text())["params"]["cell_diameter"] in (18.0, 22.0)
    assert not [p for p in out.iterdir() if p.name.startswith(".")]
