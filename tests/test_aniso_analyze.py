"""``analyze --scene aniso_static``: the shipped stretch-tensor library end to end on a turned image."""

import json

import numpy as np
import pytest
import tifffile
from typer.testing import CliRunner

from pathlib import Path

from cvtinfer.inference.library import Library

TRACKED = Path(__file__).resolve().parents[1] / "models" / "aniso_static.csv"


def _source():
    """The shipped name where this checkout's models are the installed ones, else the tracked file
    (a development worktree whose editable install points at another checkout's models/)."""
    from importlib.resources import files

    mine = Path(str(files("cvtinfer.models"))).resolve() == TRACKED.parent.resolve()
    return "aniso_static" if mine and "aniso_static" in Library.available() else str(TRACKED)


def test_the_shipped_tensor_library_loads_with_a_consistent_card():
    assert TRACKED.exists(), "the tracked shipped library models/aniso_static.csv is missing"
    lib = Library.read(TRACKED)  # verifies the CSV's SHA-256 against the card
    card = lib.card
    assert {"e1", "e2", "e_aniso", "e", "p0", "p0_eff"} <= set(card["inference"]["targets"])
    assert {"shape_log_ratio", "gamma2_mean"} <= set(card["inference"]["features"])
    assert not set(card["inference"]["features"]) & {"elong_axis_deg", "elong_qxx", "theta_deg", "rotation_deg"}
    ten = card["tensor"]
    assert ten["axis"] == "elong_axis_deg" and ten["q"] > 0 and 0.8 <= ten["cv"]["cover_theta"] <= 1.0
    t = lib.table
    np.testing.assert_allclose((1 + t.e1) * (1 + t.e2), (1 + t.e) ** 2, rtol=1e-9)
    np.testing.assert_allclose((1 + t.e1) / (1 + t.e2), (1 + t.e_aniso) ** 2, rtol=1e-9)
    assert (t.e1 >= t.e2).all() and t.theta_deg.between(0, 180, inclusive="left").all()
    assert card["csv_sha256"] in TRACKED.with_suffix(".md").read_text()
    # the isotropic libraries stay the default
    from cvtinfer.pipeline import analyze
    import inspect

    assert inspect.signature(analyze).parameters["scene"].default == "static"


@pytest.fixture(scope="module")
def turned_solid(tmp_path_factory):
    """A disordered solid stretched 1.32 x 0.92 (e = 0.1, e_aniso = 0.2), imaged turned by 30 degrees."""
    import sim

    from cvtinfer.calibration.aniso import render_turned
    from cvtinfer.calibration.nuisance import apply
    from cvtinfer.geometry.network import Network

    scene = apply(sim.scenes.aniso_static(p0=3.75, e=0.1, e_aniso=0.2, seed=987_654_321),
                  {"sigma_area": 0.25, "start": "voronoi"})
    net = Network.from_tissue(sim.simulate(scene))
    r = render_turned(net, 30.0, cell_diameter_px=26, snr=12, seed=5)
    path = tmp_path_factory.mktemp("aniso") / "turned.tif"
    tifffile.imwrite(path, r.image)
    return path, r.image, r.scale, r.labels


def test_analyze_reads_the_stretch_tensor_of_a_turned_solid(turned_solid):
    from cvtinfer.pipeline import analyze

    _, image, scale, _ = turned_solid
    src = _source()
    res = analyze(image, kind="raw", **({"scene": src} if src == "aniso_static" else {"library": src}))
    inf = res.inference
    for key in ("e1", "e2", "theta_deg", "e_aniso"):
        assert set(inf[key]) >= {"value", "low", "high"} and inf[key]["low"] <= inf[key]["value"] <= inf[key]["high"]
    assert inf["e1"]["value"] >= inf["e2"]["value"]
    assert abs((inf["theta_deg"]["value"] - 30.0 + 90) % 180 - 90) < 10
    assert 0 <= inf["theta_deg"]["value"] < 180
    assert inf["confident"] and abs(inf["e_aniso"]["value"] - 0.2) < 0.05 and inf["identifiable"]["theta_deg"] is True
    assert inf["theta_deg"]["low"] <= 30.0 <= inf["theta_deg"]["high"]
    json.dumps(inf)
    # a control's cell area (a0 = 1, in pixels) pins the areal part: then e1 and e2 follow
    kw = {"scene": src} if src == "aniso_static" else {"library": src}
    pinned = analyze(image, kind="raw", reference_area=scale ** 2, pixel_size=1.0, **kw).inference
    assert abs(pinned["e"]["value"] - 0.1) < 0.03 and pinned["e_source"] == "reference_area"
    assert abs(pinned["e1"]["value"] - 0.32) < 0.06 and abs(pinned["e2"]["value"] - (1.1 / 1.2 - 1)) < 0.06
    fig = res.plot()
    assert any("inferred stretch" in t.get_text() for t in fig.axes[0].get_legend().get_texts())
    assert "theta_deg" not in analyze(image, kind="raw").inference  # the isotropic default has no axis


def test_the_cli_writes_the_tensor_into_the_json(turned_solid, tmp_path):
    from cvtinfer.cli import app

    path = turned_solid[0]
    src = _source()
    cmd = ["analyze", str(path), "--scene" if src == "aniso_static" else "--library", src, "--out", str(tmp_path),
           "--no-plot"]
    r = CliRunner().invoke(app, cmd if len(app.registered_commands) > 1 else cmd[1:])
    assert r.exit_code == 0, r.output
    inf = json.loads((tmp_path / "turned.json").read_text())["inference"]
    assert {"e1", "e2", "theta_deg"} <= set(inf) and inf["library"] == "aniso_static"


def test_a_label_image_is_answered_by_the_tensor_librarys_labels_model(turned_solid):
    """The shipped tensor library has label-image rows: a label image gets the model fitted on them,
    the θ and anisotropy calibrations of that model, and reads the same stretch."""
    from cvtinfer.inference.tensor import tensor_block
    from cvtinfer.pipeline import analyze

    labels = turned_solid[3]
    lib = Library.read(TRACKED)
    assert lib.inputs == ("raw", "labels")
    child = lib.for_input("labels")
    assert tensor_block(child) is lib.card["tensor"]["by_input"]["labels"]
    assert {"plain", "e_known"} <= set(tensor_block(child)["isotropy"])
    src = _source()
    inf = analyze(labels, kind="labels", **({"scene": src} if src == "aniso_static" else {"library": src})).inference
    assert inf["model_input"] == "labels" and inf["confident"]
    assert abs((inf["theta_deg"]["value"] - 30.0 + 90) % 180 - 90) < 10
    assert abs(inf["e_aniso"]["value"] - 0.2) < 0.05 and inf["identifiable"]["anisotropic"] is True
    assert inf["e_aniso"]["low"] > 0
