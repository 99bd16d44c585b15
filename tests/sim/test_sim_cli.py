"""``cvtinfer simulate`` through typer's CliRunner."""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

import sim
from cvtinfer.cli import app

from simhelpers import check_invariants

FAST = None


@pytest.fixture
def fast_scene(tmp_path):
    s = sim.scenes.static(p0=3.9, e=0.1, seed=1, n_cells=36, prep_motility_steps=200,
                          prep_relax_steps=200, steps=200, ramp_steps=100)
    path = tmp_path / "scene.toml"
    s.to_toml(path)
    return path


def test_simulate_with_scene_file(tmp_path, fast_scene):
    out = tmp_path / "net.npz"
    r = CliRunner().invoke(app, ["simulate", "--scene", str(fast_scene), "--out", str(out),
                                 "--seed", "4"])
    assert r.exit_code == 0, r.output
    t = sim.Tissue.load(out)
    check_invariants(t)
    assert t.meta["seed"] == 4 and t.meta["p0"] == 3.9 and t.meta["n_cells"] == 36


def test_simulate_builtin_protocol(tmp_path):
    out = tmp_path / "q.npz"
    r = CliRunner().invoke(app, ["simulate", "--p0", "4.0", "--e", "0.1", "--protocol", "none",
                                 "--cells", "36", "--seed", "2", "--out", str(out)])
    assert r.exit_code == 0, r.output
    with np.load(out, allow_pickle=False) as z:
        meta = json.loads(str(z["meta"]))
    assert meta["scene"] == "none" and meta["n_cells"] == 36


def test_same_seed_same_bytes(tmp_path, fast_scene):
    a, b = tmp_path / "a.npz", tmp_path / "b.npz"
    for p in (a, b):
        r = CliRunner().invoke(app, ["simulate", "--scene", str(fast_scene), "--out", str(p)])
        assert r.exit_code == 0, r.output
    assert a.read_bytes() == b.read_bytes()


def test_errors_are_one_line_exit_2(tmp_path, fast_scene):
    out = tmp_path / "x.npz"
    r = CliRunner().invoke(app, ["simulate", "--out", str(out)])
    assert r.exit_code == 2 and "--p0" in r.output
    r = CliRunner().invoke(app, ["simulate", "--scene", str(tmp_path / "missing.toml"),
                                 "--out", str(out)])
    assert r.exit_code == 2 and "missing.toml" in r.output
    bad = tmp_path / "bad.toml"
    bad.write_text("name = 'b'\np0 = 'high'\n")
    r = CliRunner().invoke(app, ["simulate", "--scene", str(bad), "--out", str(out)])
    assert r.exit_code == 2 and "p0" in r.output and "Traceback" not in r.output
    r = CliRunner().invoke(app, ["simulate", "--p0", "3.9", "--cells", "35", "--out", str(out)])
    assert r.exit_code == 2 and "voronoi" in r.output
    bad.write_text(fast_scene.read_text().replace("dt = 0.01", "dt = 3.0"))  # refused before simulating
    r = CliRunner().invoke(app, ["simulate", "--scene", str(bad), "--out", str(out)])
    assert r.exit_code == 2 and "dt" in r.output and "Traceback" not in r.output
    bad.write_text(fast_scene.read_text().replace("dt = 0.01", "dt = 0.9"))  # allowed, but blows up
    r = CliRunner().invoke(app, ["simulate", "--scene", str(bad), "--out", str(out)])
    assert r.exit_code == 2 and "step" in r.output and "Traceback" not in r.output
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_scene_file_e_override_changes_the_stretch(tmp_path, fast_scene):
    out = tmp_path / "e.npz"
    r = CliRunner().invoke(app, ["simulate", "--scene", str(fast_scene), "--e", "0.3",
                                 "--out", str(out), "-q"])
    assert r.exit_code == 0, r.output
    t = sim.Tissue.load(out)
    assert t.meta["e"] == 0.3
    np.testing.assert_allclose(np.prod(t.box), 36 * 1.3 ** 2)
