"""The napari plugin: layers, reader, sample data and manifest, headless; the widget when napari is here."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

import cvtinfer.sample_data as samples
from cvtinfer.front.render import render_network, voronoi_network
from cvtinfer.io.results import save_analysis
from cvtinfer.napari.layers import cell_elongation, inference_text, result_layers
from cvtinfer.napari.reader import get_reader
from cvtinfer.napari.sample import sample_mdck, sample_raw
from cvtinfer.napari.widget import run_analysis
from cvtinfer.pipeline import analyze

MANIFEST = Path(__file__).resolve().parents[1] / "cvtinfer" / "napari" / "napari.yaml"


@pytest.fixture(scope="module")
def mdck():
    """The shipped real image (MDCK composite, RGB) through the widget's function."""
    (data, kw, kind), = sample_mdck()
    assert kind == "image" and kw["rgb"]
    return run_analysis(data, infer=False, name="mdck")


def test_widget_function_on_a_real_rgb_image(mdck):
    layers, text, res = mdck
    assert res.kind == "raw" and res.info.get("channel", 1) == 1  # the green junction channel
    kinds = [k for _, _, k in layers]
    assert kinds == ["labels", "shapes", "shapes"]
    labels, kw, _ = layers[0]
    feats = kw["features"]
    assert set(np.unique(labels)) - {0} == set(feats["index"])
    polys, cell_kw, _ = layers[1]
    assert len(polys) == res.network.n_cells and cell_kw["face_color"] == "p"
    np.testing.assert_allclose(cell_kw["features"]["p"], res.cells["shape_index"], equal_nan=True)
    # napari's (row, col) is the network's (y, x)
    np.testing.assert_allclose(polys[0], res.network.cell_coordinates(0)[:, ::-1])
    assert f"{res.observables['n_cells']} cells" in text


def test_elongation_against_an_ellipse_polygon():
    from cvtinfer.geometry.network import Network

    t = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    xy = np.stack([30 + 6 * np.cos(t), 40 + 2 * np.sin(t)], axis=1)  # semi-axes 6 and 2: aspect ratio 3
    net = Network(xy, np.arange(400), np.array([0, 400]))
    assert cell_elongation(net)[0] == pytest.approx(3.0, rel=1e-3)


def test_inference_text_marks_what_not_to_trust():
    class R:
        observables = {"n_cells": 10, "mean_p": 3.9, "p6": 0.5, "delta_cvt": 0.01}
        inference = {"e": {"value": 0.1, "low": 0.0, "high": 0.2}, "p0_eff": {"value": 3.6, "low": 3.5, "high": 3.7},
                     "phase": "solid", "p_solid": 0.9, "in_distribution": False, "why_out_of_distribution": "far",
                     "identifiable": {"e": False, "p0_eff": True}, "adequacy": {"ok": False, "verdict": "ppc fails"}}

    text = inference_text(R())
    assert "OUT OF DISTRIBUTION: far" in text and "model inadequate: ppc fails" in text
    assert "not identified: e" in text and "e = 0.10 [0.00, 0.20]" in text


def test_reader_opens_networks_and_analyses(tmp_path):
    r = render_network(voronoi_network(40, seed=1, lloyd=10), cell_diameter_px=20, seed=0)
    res = analyze(r.labels, kind="labels", infer=False)
    paths = save_analysis(res, tmp_path, stem="t", plot=False)
    reader = get_reader(os.fspath(paths["json"]))
    layers = reader(os.fspath(paths["json"]))
    assert [k for _, _, k in layers] == ["labels", "shapes", "shapes"]
    assert get_reader(os.fspath(paths["network"]))(os.fspath(paths["network"]))[0][2] == "shapes"
    (tmp_path / "other.json").write_text('{"a": 1}')
    assert get_reader(os.fspath(tmp_path / "other.json")) is None
    assert get_reader(os.fspath(paths["cells"])) is None


def test_sample_data():
    (raw, kw, kind), = sample_raw()
    assert kind == "image" and raw.ndim == 2 and kw["colormap"] == "gray"


def test_manifest_is_valid_and_its_commands_import():
    npe2 = pytest.importorskip("npe2")
    import importlib

    pm = npe2.PluginManifest.from_file(MANIFEST)
    assert pm.name == "cvtinfer"
    for cmd in pm.contributions.commands:
        module, func = cmd.python_name.split(":")
        assert callable(getattr(importlib.import_module(module), func))


# napari's own models use pydantic's deprecated json_encoders (napari 0.9 with pydantic 2.13):
# not our warning to fix
@pytest.mark.filterwarnings("ignore:`json_encoders` is deprecated")
@pytest.mark.filterwarnings("ignore:System theme detection requires a Qt6 backend")
def test_widget_in_a_headless_viewer():
    """The magicgui widget, called on a viewer model (no window and no OpenGL needed)."""
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    pytest.importorskip("napari")
    pytest.importorskip("magicgui")
    from napari.components import ViewerModel

    from cvtinfer.napari.widget import analyze_widget

    viewer = ViewerModel()
    (data, kw, _), = sample_raw()
    layer = viewer.add_image(data, **kw)
    widget = analyze_widget()
    widget(viewer=viewer, image=layer, infer=False)
    names = [l.name for l in viewer.layers]
    assert names == ["synthetic_raw", "synthetic_raw labels", "synthetic_raw (p)", "synthetic_raw: junction network"]
    cells = viewer.layers["synthetic_raw (p)"]
    assert set(cells.features.columns) >= {"p", "n_sides", "elongation", "label"}
    from cvtinfer.napari.widget import text_overlay

    assert "cells" in text_overlay(viewer).text and text_overlay(viewer).visible
