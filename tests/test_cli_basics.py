"""The command line starts fast: ``--help`` imports neither numba nor the image stack."""

import subprocess
import sys


def test_help_does_not_import_heavy_modules():
    code = (
        "import sys; from cvtinfer.cli import app; from typer.testing import CliRunner; "
        "r = CliRunner().invoke(app, ['--help']); assert r.exit_code == 0, r.output; "
        "heavy = [m for m in ('numba', 'skimage', 'cv2', 'sklearn', 'matplotlib', 'dask') if m in sys.modules]; "
        "print(','.join(heavy))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", f"cvtinfer --help imported {out.stdout.strip()}"


def test_import_cvtinfer_is_light():
    code = "import sys, cvtinfer; print(','.join(m for m in ('numba', 'skimage', 'cv2', 'sklearn', 'scipy') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def test_api_functions_survive_submodule_imports():
    # Modules are named for what they hold (pipeline, segmentation), so importing them never
    # shadows the package-level functions of the same name.
    code = (
        "import cvtinfer.pipeline, cvtinfer.front.segmentation, cvtinfer.observables.summary, cvtinfer.cli; import cvtinfer; "
        "print(all(callable(getattr(cvtinfer, n)) and not isinstance(getattr(cvtinfer, n), type(cvtinfer)) "
        "for n in ('analyze', 'segment', 'measure', 'read_image', 'render_network', 'network_from_labels', 'load_network')))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "True"


def test_every_command_is_registered():
    from typer.testing import CliRunner

    from cvtinfer.cli import app

    out = CliRunner().invoke(app, ["--help"]).output
    for command in ("analyze", "measure", "simulate", "calibrate"):
        assert command in out


def test_shipped_library_name_wins_over_a_folder_of_that_name(tmp_path, monkeypatch):
    from cvtinfer.errors import LibraryError
    from cvtinfer.inference.library import Library

    monkeypatch.chdir(tmp_path)
    (tmp_path / "static").mkdir()
    assert Library.load("static").card["name"] == "static"
    import pytest

    with pytest.raises(LibraryError, match="is a folder"):
        Library.load(str(tmp_path / "static"))


def test_batch_output_stems_are_unique():
    from pathlib import Path

    from cvtinfer.cli.analyze import _stems

    files = [Path("d/a.tif"), Path("d/a.png"), Path("x/sub/b.tif"), Path("y/sub/b.tif"), Path("c.tif")]
    stems = _stems(files)
    assert len(set(stems)) == len(stems)
    assert stems[-1] == "c"


def test_calibrate_bad_scene_values_and_scheduler_exit_2_in_one_line(tmp_path):
    from typer.testing import CliRunner

    from cvtinfer.cli import app

    runner = CliRunner()
    for extra in (["--p0", "-4"], ["--p0", "4", "--scheduler", "notanaddress"]):
        out = tmp_path / "lib.csv"
        r = runner.invoke(app, ["calibrate", *extra, "--e", "0", "--seeds", "2", "--out", str(out)])
        assert r.exit_code == 2, r.output
        assert "Traceback" not in r.output and "error:" in r.output


def test_a_scene_file_of_a_shipped_protocol_uses_the_shipped_library():
    from pathlib import Path

    from cvtinfer.inference.library import Library

    toml = Path(__file__).resolve().parents[1] / "sim" / "scenes" / "static.toml"
    assert Library.load(str(toml)).card["name"] == "static"


def test_an_unfittable_library_is_one_error_naming_the_library(tmp_path):
    import json
    from pathlib import Path

    import pandas as pd
    from typer.testing import CliRunner

    from cvtinfer.cli import app

    root = Path(__file__).resolve().parents[1]
    pd.read_csv(root / "models" / "static.csv").head(12).to_csv(tmp_path / "lib.csv", index=False)
    card = json.loads((root / "models" / "static.json").read_text())
    for key in ("csv_sha256", "inference"):
        card.pop(key, None)
    (tmp_path / "lib.json").write_text(json.dumps(card))
    images = [str(root / "sample_data" / n) for n in ("synthetic_labels.tif", "synthetic_skeleton.png")]
    r = CliRunner().invoke(app, ["analyze", *images, "--library", str(tmp_path / "lib.csv"), "--out", str(tmp_path / "o")])
    assert r.exit_code == 2
    assert r.output.count("error:") == 1 and "lib.csv" in r.output
    assert not (tmp_path / "o").exists()


def test_wrong_forced_kind_says_to_check_kind(tmp_path):
    from pathlib import Path

    from typer.testing import CliRunner

    from cvtinfer.cli import app

    raw = Path(__file__).resolve().parents[1] / "sample_data" / "synthetic_raw.tif"
    r = CliRunner().invoke(app, ["analyze", str(raw), "--kind", "labels", "--no-infer", "--out", str(tmp_path / "o")])
    assert r.exit_code == 2 and "check --kind" in r.output and "Traceback" not in r.output


def test_help_shows_no_type_on_plain_flags():
    from typer.testing import CliRunner

    from cvtinfer.cli import app

    res = CliRunner().invoke(app, ["analyze", "--help"], env={"COLUMNS": "120"})
    assert res.exit_code == 0
    flag_lines = [l for l in res.stdout.splitlines() if "--no-infer" in l or "--help" in l or "--resume" in l]
    assert flag_lines and not any("<bool>" in l for l in flag_lines)
    assert any("<float>" in l for l in res.stdout.splitlines() if "--pixel-size" in l)


def test_ctrl_c_on_calibrate_says_how_to_resume(tmp_path, monkeypatch):
    from typer.testing import CliRunner

    import cvtinfer.calibration.build as build
    from cvtinfer.cli import app

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(build, "calibrate", interrupted)
    res = CliRunner().invoke(app, ["calibrate", "--out", str(tmp_path / "lib.csv"), "--p0", "3.9", "--e", "0",
                                   "--seeds", "2"])
    assert res.exit_code == 130
    assert "--resume" in res.stderr and "Traceback" not in res.output


def test_calibrate_tissues_builds_a_sobol_nuisance_design(tmp_path):
    """``--tissues N`` draws N tissues over the p0 and e ranges and the nuisance prior, as the
    shipped libraries are built; each tissue gives a raw-image and an exact-labels row per view."""
    import json

    import pandas as pd
    from typer.testing import CliRunner

    from cvtinfer.cli import app

    out = tmp_path / "lib.csv"
    r = CliRunner().invoke(app, ["calibrate", "--tissues", "4", "--p0", "3.8:4.4", "--e", "0:0.2", "--cells", "64",
                                 "--no-fit", "--workers", "1", "--no-progress", "--out", str(out)])
    assert r.exit_code == 0, r.output
    t = pd.read_csv(out)
    assert t["p0"].between(3.8, 4.4).all() and t["e"].between(0, 0.2).all()
    assert t[["p0", "e"]].drop_duplicates().shape[0] == 4 and set(t["input"]) <= {"raw", "labels"}
    assert {"sigma_area", "world", "cell_diameter_px"} <= set(t.columns)
    grid = json.loads(out.with_suffix(".json").read_text())["grid"]
    assert grid["kind"] == "sobol" and grid["n_tissues"] == 4
    bad = CliRunner().invoke(app, ["calibrate", "--tissues", "0", "--out", str(tmp_path / "b.csv")])
    assert bad.exit_code == 2 and "--tissues" in bad.output
