"""Library generation: grids, derived seeds, journal/resume, pool and Dask, exact reruns, CLI."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

import sim
from cvtinfer.calibration.build import (
    View, calibrate, derive_seed, file_sha256, journal_path, load_scene, make_jobs, parse_grid,
    protocol_hash, read_journal, run_job, scene_at,
)
from cvtinfer.calibration.jobs import run_branch_job
from cvtinfer.errors import InputError, LibraryError

TINY = dict(n_cells=36, prep_motility_steps=300, prep_relax_steps=300, steps=300, ramp_steps=100)
EXACT = (View("exact"),)
GRID = dict(p0="3.8:4.2:0.2", e="0:0.2:0.2", seeds=2)  # 3 x 2 x 2 = 12 tissues


# -- grids and seeds ----------------------------------------------------------------------------
def test_parse_grid_includes_both_ends_and_rounds():
    np.testing.assert_array_equal(parse_grid("3.8:4.2:0.2"), [3.8, 4.0, 4.2])
    g = parse_grid("0:0.5:0.05")
    assert len(g) == 11 and g[0] == 0.0 and g[-1] == 0.5
    assert g[6] == 0.3  # no 0.30000000000000004
    np.testing.assert_array_equal(parse_grid("4.1"), [4.1])
    np.testing.assert_array_equal(parse_grid(0.25), [0.25])
    np.testing.assert_array_equal(parse_grid([3.9, 4.0]), [3.9, 4.0])


@pytest.mark.parametrize("text, match", [
    ("3.8:4.2", "three numbers"), ("a:b:c", "START:STOP:STEP"), ("3.8:4.2:0", "positive"),
    ("4.2:3.8:0.1", "below START"), ("3.8:4.25:0.1", "whole number of steps"), ("nan", "finite"),
])
def test_parse_grid_errors_say_what_is_wrong(text, match):
    with pytest.raises(InputError, match=match) as info:
        parse_grid(text, name="--p0")
    assert "--p0" in str(info.value)


def test_derived_seeds_are_deterministic_and_distinct():
    seeds = {derive_seed("x", p0, e, s) for p0 in (3.8, 3.9) for e in (0.0, 0.1) for s in range(3)}
    assert len(seeds) == 12
    assert derive_seed("x", 3.8, 0.1, 0) == derive_seed("x", 3.8000000000001, 0.1, 0)
    assert derive_seed("x", 3.8, 0.1, 0) != derive_seed("y", 3.8, 0.1, 0)
    assert all(0 <= s < 2**62 for s in seeds)


def test_protocol_hash_ignores_grid_point_but_not_protocol():
    a = load_scene("static", **TINY)
    assert protocol_hash(a) == protocol_hash(scene_at(a, 4.3, 0.4, 17))
    assert protocol_hash(a) != protocol_hash(load_scene("static", **{**TINY, "steps": 400}))
    assert protocol_hash(a) != protocol_hash(load_scene("quench", **TINY))


def test_scene_at_rebuilds_builtin_scenes_with_their_own_rules():
    tpl = load_scene("static_surrogate", **TINY)
    s = scene_at(tpl, 4.0, 0.44, 5)
    ref = sim.scenes.get("static_surrogate", p0=4.0, e=0.44, seed=5, **TINY)
    assert s.hash() == ref.hash()
    assert s.phases[-1].effects[0].static_e == pytest.approx(0.2)  # e_h = sqrt(1.44) - 1


def test_scene_at_sets_stretch_and_quench_in_a_toml_scene(tmp_path):
    base = sim.scenes.get("quench", p0=4.0, e=0.1, seed=0, **TINY).replace(name="myquench")
    path = tmp_path / "q.toml"
    base.to_toml(path)
    tpl = load_scene(path)
    s = scene_at(tpl, 4.4, 0.1, 3)
    assert (s.p0, s.e, s.seed) == (4.4, 0.1, 3)
    assert s.phases[-1].effects[0].p0_final == pytest.approx(4.0)
    assert protocol_hash(tpl) == protocol_hash(s)


def test_unknown_scene_lists_valid_names():
    with pytest.raises(LibraryError, match="valid scenes: .*static"):
        load_scene("statc")


# -- running ------------------------------------------------------------------------------------
def _cal(out, **kw):
    args = dict(GRID, views=EXACT, workers=1, progress=False, overrides=TINY)
    args.update(kw)
    return calibrate("static", out, **args)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted, in-process build of the tiny grid."""
    out = tmp_path_factory.mktemp("ref") / "lib.csv"
    _cal(out)
    return out


def test_table_has_one_row_per_tissue_and_view_with_truth_and_provenance(reference):
    t = pd.read_csv(reference)
    assert len(t) == 12
    assert list(t[["p0", "e", "seed"]].itertuples(index=False, name=None)) == [
        (p0, e, s) for p0 in (3.8, 4.0, 4.2) for e in (0.0, 0.2) for s in (0, 1)]
    np.testing.assert_allclose(t["p0_eff"], t["p0"] / (1 + t["e"]))
    for col in ("n_cells", "mean_p", "var_p", "p6", "delta_cvt", "version", "scene_hash", "sim_seed"):
        assert col in t
    assert "scene" not in t  # rows carry no scene name: the card names the scene, the effects mean it
    assert (t["n_cells"] == 36).all() and (t["view"] == "exact").all()
    # a grid shares preparations: one simulator seed per (p0, seed), the same at every e
    assert t["sim_seed"].nunique() == 6
    assert (t.groupby(["p0", "seed"])["sim_seed"].nunique() == 1).all()
    # the stored observables are those of the tissue the row names, simulated afresh and straight
    r = t.iloc[5]
    from cvtinfer.geometry.network import Network
    from cvtinfer.observables.summary import measure
    tissue = sim.simulate(sim.scenes.get("static", p0=r.p0, e=r.e, seed=int(r.sim_seed), **TINY))
    assert measure(Network.from_tissue(tissue))["mean_p"] == r.mean_p
    card = json.loads(reference.with_suffix(".json").read_text())
    assert card["csv_sha256"] == file_sha256(reference)
    assert card["grid"] == {"p0": [3.8, 4.0, 4.2], "e": [0.0, 0.2], "seeds": 2, "branch": True}
    assert card["n_tissues"] == 12 and card["cpu_s"] > 0
    assert not journal_path(reference).exists()


def test_unbranched_grid_draws_a_preparation_per_tissue(reference, tmp_path):
    out = _cal(tmp_path / "straight.csv", branch=False)
    t, ref = pd.read_csv(out), pd.read_csv(reference)
    assert t["sim_seed"].nunique() == 12
    assert "branch" not in json.loads(out.with_suffix(".json").read_text())["grid"]
    # the tissue at (p0, e, seed) is calibrate's derived seed, simulated straight
    r = t.iloc[3]
    tpl = load_scene("static", **TINY)
    assert int(r.sim_seed) == derive_seed(protocol_hash(tpl), r.p0, r.e, int(r.seed))
    assert list(t[["p0", "e", "seed"]].itertuples()) == list(ref[["p0", "e", "seed"]].itertuples())
    assert not np.array_equal(t["mean_p"], ref["mean_p"])


def test_a_run_resumes_the_way_it_began(tmp_path):
    # an unbranched run (e.g. one begun before branching was the default), resumed without saying
    out = tmp_path / "old.csv"
    with pytest.raises(KeyboardInterrupt):
        _cal(out, branch=False, _stop_after=3)
    _cal(out, resume=True)
    straight = _cal(tmp_path / "straight.csv", branch=False)
    assert out.read_bytes() == straight.read_bytes()
    assert "branch" not in json.loads(out.with_suffix(".json").read_text())["grid"]
    _cal(out, resume=True, job_fn=lambda j: pytest.fail("finished: nothing should run"))


def test_branching_is_refused_where_nothing_is_shared(tmp_path):
    from cvtinfer.calibration.design import grid_design

    pts = grid_design([3.9], [0.0, 0.1], 2)
    with pytest.raises(LibraryError, match="not to a design of tissues"):
        _cal(tmp_path / "d.csv", design=pts, branch=True)
    one_phase = sim.Scene(name="plain", p0=4.0, e=0.0, seed=0, n_cells=36,
                          phases=(sim.Phase("stretch", 200, effects=(sim.StaticStretch(e=0.0, ramp_steps=50),)),))
    with pytest.raises(LibraryError, match="nothing to share"):
        calibrate(one_phase, tmp_path / "p.csv", p0="3.9", e="0:0.1:0.1", seeds=1, views=EXACT, workers=1,
                  progress=False, branch=True)
    assert not (tmp_path / "p.csv").exists()


def test_a_failed_stretch_fails_its_tissue_not_its_preparation(monkeypatch):
    from cvtinfer.calibration import jobs as J
    from cvtinfer.calibration.design import grid_design

    tpl = load_scene("static", **TINY)
    job, = J.make_branch_jobs(tpl, grid_design([3.9], [0.0, 0.1, 0.2], 1), views=EXACT)
    real = sim.simulate

    def flaky(scene, *a, **kw):
        if scene.e == 0.1:
            raise sim.SimulationError("blew up (test)")
        return real(scene, *a, **kw)

    monkeypatch.setattr(sim, "simulate", flaky)
    res = J.run_branch_job(job)
    assert [t["n_rows"] for t in res["tissues"]] == [1, 0, 1]
    assert "blew up" in res["tissues"][1]["error"] and "error" not in res
    assert [r["e"] for r in res["rows"]] == [0.0, 0.2]


def test_rerun_reproduces_the_table_exactly(reference, tmp_path):
    out = _cal(tmp_path / "again.csv")
    assert out.read_bytes() == reference.read_bytes()


def test_process_pool_gives_the_same_table(reference, tmp_path):
    out = _cal(tmp_path / "pool.csv", workers=2)
    assert out.read_bytes() == reference.read_bytes()


def test_dask_local_cluster_gives_the_same_table(reference, tmp_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        out = _cal(tmp_path / "dask.csv", scheduler=cluster.scheduler_address)
    assert out.read_bytes() == reference.read_bytes()


def test_interrupted_run_resumes_to_the_same_table(reference, tmp_path):
    out = tmp_path / "int.csv"
    with pytest.raises(KeyboardInterrupt):
        _cal(out, _stop_after=4)
    header, done = read_journal(journal_path(out))
    # one job per preparation: (p0, seed), each with the tissues of every e
    assert len(done) == 4 and header["seeds"] == 2 and not out.exists()
    assert all(len(r["rows"]) == 2 for r in done.values())
    # a kill in the middle of a write leaves a torn last line: it must be ignored
    with open(journal_path(out), "ab") as fh:
        fh.write(b'{"key": [4.2, 1], "rows": [{"p0"')
    calls = []
    def counting(job):
        calls.append(job["key"])
        return run_branch_job(job)
    _cal(out, resume=True, job_fn=counting, branch=True)
    assert len(calls) == 2  # only what was missing
    assert out.read_bytes() == reference.read_bytes()
    # resuming a finished build does nothing
    _cal(out, resume=True, job_fn=lambda j: pytest.fail("nothing should run"), branch=True)


def test_killed_process_resumes_to_the_same_table(reference, tmp_path):
    out = tmp_path / "killed.csv"
    code = ("import sys; from cvtinfer.calibration.build import calibrate, View; "
            f"calibrate('static', sys.argv[1], p0='{GRID['p0']}', e='{GRID['e']}', seeds=2, views=[View('exact')], "
            f"workers=1, progress=False, overrides={TINY!r})")
    proc = subprocess.Popen([sys.executable, "-c", code, str(out)])
    jp = journal_path(out)
    deadline = time.time() + 120
    while time.time() < deadline:
        if jp.exists() and jp.read_bytes().count(b"\n") >= 4 or proc.poll() is not None:
            break
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    _, done = read_journal(jp)
    assert 3 <= len(done) < 12, f"kill came too late or too early ({len(done)} jobs done)"
    _cal(out, resume=True)
    assert out.read_bytes() == reference.read_bytes()


def test_resume_refuses_a_journal_of_another_grid(tmp_path):
    out = tmp_path / "x.csv"
    with pytest.raises(KeyboardInterrupt):
        _cal(out, _stop_after=1)
    with pytest.raises(LibraryError, match="different grid"):
        _cal(out, resume=True, p0="3.8:4.0:0.2")


def test_failed_simulations_are_recorded_not_fatal(tmp_path):
    def flaky(job):
        if job["key"][0] == 4.0:
            return {"key": job["key"], "rows": [], "error": "SimulationError: blew up", "cpu_s": 0.0}
        return run_job(job)
    out = _cal(tmp_path / "f.csv", job_fn=flaky)
    card = json.loads(out.with_suffix(".json").read_text())
    assert card["n_failed"] == 4 and "blew up" in card["failures"][0]
    assert 4.0 not in set(pd.read_csv(out)["p0"])


def test_output_must_be_csv(tmp_path):
    with pytest.raises(LibraryError, match="CSV"):
        _cal(tmp_path / "lib.parquet")


# -- CLI ----------------------------------------------------------------------------------------
def test_cli_bad_grid_is_one_line_exit_2(tmp_path):
    from cvtinfer.cli import app
    r = CliRunner().invoke(app, ["calibrate", "--p0", "3.8:4.25:0.1", "--out", str(tmp_path / "l.csv")])
    assert r.exit_code == 2
    assert "whole number of steps" in r.output and "Traceback" not in r.output
    assert not (tmp_path / "l.csv").exists()


def test_cli_builds_a_library_from_a_scene_toml(tmp_path):
    from cvtinfer.cli import app
    scene = tmp_path / "s.toml"
    sim.scenes.get("static", p0=4.0, **TINY).to_toml(scene)
    out = tmp_path / "lib.csv"
    r = CliRunner().invoke(app, ["calibrate", "--scene", str(scene), "--p0", "3.8:4.2:0.2", "--e", "0",
                                 "--seeds", "1", "--workers", "1", "--no-fit", "--no-progress", "--out", str(out)])
    assert r.exit_code == 0, r.output
    t = pd.read_csv(out)
    assert len(t) == 3 * 7  # 3 tissues x (exact + 3 images, each read raw and as its labels)
    assert set(t["view"]) == {"exact", "img16", "img24", "img36"}
    assert t.groupby("input").size().to_dict() == {"network": 3, "raw": 9, "labels": 9}
