"""The shipped sample images agree with their ground truth and stay small."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest
import tifffile

import cvtinfer.sample_data as samples
from cvtinfer.geometry.network import load_network
from cvtinfer.observables.summary import measure

ROOT = Path(__file__).resolve().parents[1]
TISSUES = ["synthetic", "synthetic_fluid"]


def test_shipped_files_are_listed_and_small():
    names = samples.names()
    for t in TISSUES:
        for suffix in ("_raw.tif", "_labels.tif", "_skeleton.png", "_truth.npz", "_truth.json"):
            assert f"{t}{suffix}" in names
    readme = samples.path("README.md").read_text()
    for n in names:
        if n not in ("README.md",):
            assert n in readme or any(n.startswith(t) for t in TISSUES), n
    if "mdck_composite.tif" in names:
        assert "LICENSE_mdck_composite.md" in names
        assert "MIT License" in samples.path("LICENSE_mdck_composite.md").read_text()
    total = sum(samples.path(n).stat().st_size for n in names)
    assert total < 3 * 1024 * 1024


@pytest.mark.parametrize("tissue", TISSUES)
def test_truth_matches_the_images(tissue):
    truth = json.loads(samples.path(f"{tissue}_truth.json").read_text())
    net = load_network(samples.path(f"{tissue}_truth.npz"))
    obs = measure(net)
    for k in ("n_cells", "mean_p", "var_p", "p6"):  # pure geometry: exact
        assert obs[k] == pytest.approx(truth["observables_image"][k], rel=1e-9, abs=1e-12)
    # Δ_CVT's swapped-junction convention may still be refined: regenerate the samples when it
    # moves by more than this (python benchmarks/make_sample_data.py).
    assert obs["delta_cvt"] == pytest.approx(truth["observables_image"]["delta_cvt"], rel=0.02)
    assert net.meta["source"]["p0"] == truth["p0"] and net.meta["source"]["e"] == truth["e"]
    labels = tifffile.imread(samples.path(f"{tissue}_labels.tif"))
    assert labels.dtype == np.uint16 and labels.max() == net.n_cells
    # Label k + 1 sits inside cell k: its pixels' mean is close to the polygon centroid.
    rows, cols = np.nonzero(labels)
    k = labels[rows, cols].astype(int) - 1
    n = np.bincount(k, minlength=net.n_cells)
    mean = np.stack([np.bincount(k, cols, net.n_cells), np.bincount(k, rows, net.n_cells)], 1) / n[:, None]
    inner = ~net.border
    np.testing.assert_allclose(mean[inner], net.cell_centroid()[inner], atol=0.5)
    raw = tifffile.imread(samples.path(f"{tissue}_raw.tif"))
    assert raw.dtype == np.uint16 and raw.shape == labels.shape
    # Junction pixels are brighter than cell interiors.
    assert np.median(raw[labels == 0]) > np.median(raw[labels > 0]) + 500
    import cv2

    skel = cv2.imread(str(samples.path(f"{tissue}_skeleton.png")), cv2.IMREAD_UNCHANGED)
    assert skel.shape == labels.shape and set(np.unique(skel)) == {0, 255}
    # The physical scale recovers the simulated stretch from the mean area.
    area_um2 = net.cell_area()[inner].mean() * truth["pixel_size_um"] ** 2
    assert np.sqrt(area_um2 / truth["reference_area_um2"]) - 1 == pytest.approx(truth["e"], abs=0.03)


@pytest.mark.slow
@pytest.mark.parametrize("tissue", TISSUES)
def test_sample_data_regenerates_byte_for_byte(tissue, tmp_path):
    spec = importlib.util.spec_from_file_location("make_sample_data", ROOT / "benchmarks" / "make_sample_data.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    mod.make(tissue, tmp_path)
    for suffix in ("_raw.tif", "_labels.tif", "_skeleton.png"):  # the images: byte for byte
        name = f"{tissue}{suffix}"
        assert (tmp_path / name).read_bytes() == samples.path(name).read_bytes(), name
    # The truth network: the same arrays (its meta carries the simulator's own counters).
    new, old = load_network(tmp_path / f"{tissue}_truth.npz"), load_network(samples.path(f"{tissue}_truth.npz"))
    for name in ("cell_vertices", "cell_offsets", "border"):
        np.testing.assert_array_equal(getattr(new, name), getattr(old, name))
    # Simulator refactors move the last bits of the coordinates; the images above stay exact.
    np.testing.assert_allclose(new.vertices, old.vertices, rtol=0, atol=1e-9)
