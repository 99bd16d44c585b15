"""Simulations at the hard corners: the p0 × e grid corners, T1 storms, too-large steps.

Every run must either end in a valid tissue (finite, confluent, positive areas, no
self-intersections, Σ areas = box area, V - E + F = 0) that agrees with the physics where a
reference exists, or raise :class:`sim.SimulationError` naming scene, phase and step — never
return or write a NaN tissue. Tissues are small (64 cells) and the phases shortened through
scene overrides, so the default part stays fast; the 10⁵-step runs are marked ``slow``.
"""

from __future__ import annotations

import itertools
import json
import math
import re

import numpy as np
import pytest

import sim
from cvtinfer.geometry.network import Network
from cvtinfer.observables.summary import measure

from stabhelpers import HONEYCOMB_P, check_measured, check_tissue

N = 64
PREP = dict(n_cells=N, prep_motility_steps=1000, prep_relax_steps=1000)
MAIN = {"static": dict(steps=1500, ramp_steps=500), "cyclic": dict(cycles=40)}
CORNERS = list(itertools.product(("static", "cyclic"), (3.5, 4.6), (0.0, 0.6)))


def _run(scene_name, p0, e, seed=1, **kw):
    opts = dict(PREP, **MAIN.get(scene_name, {}))
    opts.update(kw)
    return sim.simulate(sim.scenes.get(scene_name, p0=p0, e=e, seed=seed, **opts))


def _valid_and_measured(t):
    areas, perims = check_tissue(t)
    net = Network.from_tissue(t)
    obs = measure(net, extended=False)
    check_measured(net, obs, areas, perims)
    return areas, obs


@pytest.mark.parametrize("scene_name,p0,e", CORNERS)
@pytest.mark.parametrize("start", ["honeycomb", "voronoi"])
def test_grid_corner_is_valid_and_physical(scene_name, p0, e, start):
    t = _run(scene_name, p0, e, start=start)
    areas, obs = _valid_and_measured(t)
    stretch = (1 + e) if scene_name == "static" else 1.0  # cyclic ends on a whole period, s = 1
    np.testing.assert_allclose(np.prod(t.box), N * stretch**2, rtol=1e-12)
    assert t.meta["energy"] >= 0 and math.isfinite(t.meta["energy"])
    if start == "honeycomb" and p0 == 3.5:
        # deep solid from a honeycomb: the lattice survives, every cell is the regular hexagon
        # scaled by the stretch (static) or back at unit area (cyclic)
        assert obs["p6"] == 1.0
        # relaxation residual: ~2e-5 after the static phase (zeta 1), ~7e-4 after 2 000 cyclic steps (zeta 100)
        np.testing.assert_allclose(areas, stretch**2, rtol=1e-4 if scene_name == "static" else 2e-3)
        assert obs["mean_p"] == pytest.approx(HONEYCOMB_P, abs=1e-3)
    if p0 == 4.6 and e == 0.0:
        # fluid, unstretched: shapes reach their target (within 0.01) with vanishing energy
        assert obs["mean_p"] == pytest.approx(4.6, abs=0.01)
        assert t.meta["energy"] < 1e-3 * N
    if p0 == 4.6 and e == 0.6:
        # p0_eff = 4.6 / 1.6 (static) or 4.6 / sqrt(1.6) (cyclic): below 3.81, solid;
        # the stretched tissue cannot reach its target perimeter
        assert HONEYCOMB_P - 0.01 < obs["mean_p"] < 4.6 - 0.3


def test_t1_storm_keeps_a_valid_tiling():
    """A T1 threshold of 0.25 (honeycomb edges are 0.62): thousands of T1s, still a tiling."""
    t = _run("static", 4.2, 0.3, t1_threshold=0.25, t1_length=0.3, start="voronoi")
    _valid_and_measured(t)
    assert t.meta["n_t1"] > 1000


def test_t1_threshold_far_below_the_new_edge_keeps_a_valid_tiling():
    """T1 threshold 1e-6: edges get extremely short before they flip; crossings are repaired."""
    t = _run("static", 4.6, 0.0, t1_threshold=1e-6, t1_length=2e-6)
    _valid_and_measured(t)


def _collapse_cell(t, c, scale):
    """Shrink cell ``c`` of a tissue about its centroid to ``scale`` times its size."""
    v = t.vertices.copy()
    idx = t.cells()[c]
    xy = t.cell_polygons()[c]
    cen = xy.mean(axis=0)
    v[idx] = np.mod(cen + scale * (xy - cen), t.box)
    return sim.Tissue(v, t.cell_vertices, t.cell_offsets, t.box, {})


@pytest.mark.parametrize("scale", [1e-3, 1e-9])
def test_burst_of_t1s_on_adjacent_near_zero_edges(scale):
    """Cells shrunk to a point: six *adjacent* near-zero edges each, flipped in one pass."""
    t = sim.simulate(sim.scenes.none(p0=3.9, seed=2, n_cells=N, prep_motility_steps=0,
                                     prep_relax_steps=0))
    for c in (0, 19, 37, 52):
        t = _collapse_cell(t, c, scale)
    # a collapsed cell is still a valid (tiny) polygon: measured, or (at 1e-9 of the typical
    # size) counted as degenerate and left out; never NaN, never reversed
    areas, perims = check_tissue(t)
    net = Network.from_tissue(t)
    assert np.all(net.cell_area() > 0)
    np.testing.assert_allclose(net.cell_area(), areas, rtol=1e-6)
    obs = measure(net, extended=False)
    assert all(np.isfinite(v) for v in obs.values())
    assert obs["n_degenerate"] in (0, 4) and obs["n_cells"] + obs["n_degenerate"] == N
    keep = np.ones(N, bool)
    if obs["n_degenerate"]:
        keep[[0, 19, 37, 52]] = False
    p = perims[keep] / np.sqrt(areas[keep])
    assert obs["mean_p"] == pytest.approx(p.mean(), rel=1e-9)
    out, flipped, refused = sim.mechanics.flip_short_edges(t, 0.01)
    assert flipped >= 4 and flipped + refused >= 4
    out, _ = sim.mechanics.repair(out)
    check_tissue(out)


DT_GRID = (0.02, 0.05, 0.1, 0.3, 1.0, 3.0, 30.0)


@pytest.mark.parametrize("p0,e", [(3.5, 0.6), (4.6, 0.6)])
def test_too_large_dt_is_an_error_or_a_valid_tissue_never_nan(p0, e, tmp_path):
    outcomes = {}
    for dt in DT_GRID:
        out = tmp_path / f"dt{dt}.npz"
        try:
            t = _run("static", p0, e, dt=dt)
        except sim.SceneError as exc:  # dt / zeta above 1 is refused before anything runs
            assert dt > 1.0 and "dt / zeta" in str(exc), str(exc)
            outcomes[dt] = "error"
            continue
        except sim.SimulationError as exc:
            msg = str(exc)
            assert "scene 'static'" in msg and "phase '" in msg and "step" in msg, msg
            assert exc.step is not None and exc.phase is not None
            assert "\n" not in msg
            outcomes[dt] = "error"
            continue
        t.save(out)
        back = sim.Tissue.load(out)
        check_tissue(back)
        outcomes[dt] = "valid"
    assert outcomes[DT_GRID[-1]] == "error", outcomes
    assert outcomes[0.02] == "valid", outcomes
    # once too large, larger steps stay refused (no lucky NaN-free run slips through)
    first_err = min(dt for dt, o in outcomes.items() if o == "error")
    assert all(o == "error" for dt, o in outcomes.items() if dt >= first_err), outcomes


@pytest.mark.parametrize("kw", [dict(v0=20.0), dict(noise=5.0), dict(p0=40.0), dict(e=-0.6)],
                         ids=["v0=20", "noise=5", "p0=40", "compress e=-0.6"])
def test_violent_parameters_error_or_valid(kw):
    kw = dict(kw)
    p0, e = kw.pop("p0", 4.0), kw.pop("e", 0.3)
    try:
        t = _run("static", p0, e, **kw)
    except sim.SimulationError as exc:
        assert exc.step is not None and "scene 'static'" in str(exc)
        advice = re.search(r"try dt <= ([0-9.e-]+)", str(exc))
        if advice:  # the advice must not repeat the step that just failed (it said 0.01 at dt=0.01)
            assert float(advice.group(1)) < 0.01, str(exc)
        return
    _valid_and_measured(t)


@pytest.mark.parametrize("bad", [dict(p0=float("nan")), dict(p0=float("inf")), dict(e=float("nan")),
                                 dict(dt=float("nan")), dict(dt=float("inf")), dict(dt=0.0),
                                 dict(n_cells=2), dict(t1_threshold=float("nan"))])
def test_non_finite_or_impossible_scene_parameters_refused_up_front(bad):
    bad = dict(bad)
    p0, e = bad.pop("p0", 4.0), bad.pop("e", 0.1)
    with pytest.raises(sim.SceneError):
        sim.scenes.static(p0=p0, e=e, seed=0, **bad)


def test_failed_simulation_writes_nothing(tmp_path):
    """The error comes before any file: the caller has nothing NaN to save."""
    with pytest.raises(sim.SimulationError):
        _run("static", 4.6, 0.6, dt=0.9).save(tmp_path / "never.npz")
    assert list(tmp_path.iterdir()) == []


def test_meta_is_strict_json_at_every_corner(tmp_path):
    for scene_name, p0, e in CORNERS[:2]:
        t = _run(scene_name, p0, e)
        t.save(tmp_path / "t.npz")
        with np.load(tmp_path / "t.npz", allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
        assert meta["p0"] == p0 and meta["e"] == e


@pytest.mark.slow
@pytest.mark.parametrize("scene_name,p0,e", CORNERS)
def test_hundred_thousand_steps_at_the_corners(scene_name, p0, e):
    kw = dict(steps=100_000) if scene_name == "static" else dict(cycles=2000)
    t = _run(scene_name, p0, e, **kw)
    assert t.meta["steps"] >= 100_000
    areas, obs = _valid_and_measured(t)
    if p0 == 4.6 and e == 0.0:
        assert obs["mean_p"] == pytest.approx(4.6, abs=0.01)


@pytest.mark.parametrize("dt", [5.0, float("nan")])
def test_cli_simulate_with_a_bad_step_exits_2_and_writes_nothing(tmp_path, dt):
    """`cvtinfer simulate --scene` with dt too large (or NaN): one error line, exit 2, no file."""
    from typer.testing import CliRunner

    from cvtinfer.cli import app

    scene = tmp_path / "s.toml"
    sim.scenes.static(p0=4.6, e=0.6, seed=1, **PREP, **MAIN["static"]).to_toml(scene)
    scene.write_text(scene.read_text().replace("dt = 0.01", f"dt = {dt}"))
    out = tmp_path / "t.npz"
    res = CliRunner().invoke(app, ["simulate", "--scene", str(scene), "--out", str(out), "--quiet"])
    assert res.exit_code == 2, res.output
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:") and "Traceback" not in res.output, res.output
    assert ("step" in lines[0] and "dt" in lines[0]) or "dt" in lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]


@pytest.mark.parametrize("p0", [3.5, 4.6])
@pytest.mark.parametrize("e", [0.6, 2.0])
@pytest.mark.parametrize("noise", [0.0, 0.05])
def test_quench_and_noise_corners(p0, e, noise):
    """Quench to p0 / (1 + e) (down to 1.17), with and without thermal noise: valid, box unchanged."""
    t = _run("quench", p0, e, noise=noise, steps=1500, ramp_steps=500)
    _valid_and_measured(t)
    np.testing.assert_allclose(np.prod(t.box), N, rtol=1e-12)
    assert t.meta["p0_final"] == pytest.approx(p0 / (1 + e), rel=1e-12)
    # no cell can be rounder than a disk; a quenched solid sits at or above the honeycomb
    assert t.shape_indices().min() > 2 * np.sqrt(np.pi)
    if noise == 0.0:
        assert t.shape_indices().mean() >= HONEYCOMB_P - 0.01
