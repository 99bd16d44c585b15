"""cvtinfer.analyze on rendered images with known ground truth, and its output files."""

import json

import numpy as np
import pandas as pd
import pytest
import tifffile

import cvtinfer
from cvtinfer.pipeline import AnalysisResult, analyze
from cvtinfer.errors import InputError
from cvtinfer.geometry.network import load_network
from cvtinfer.io.results import OUTPUT_SUFFIXES
from cvtinfer.front.render import render_network, voronoi_network

CELL_COLUMNS = ["cell", "label", "n_sides", "area", "perimeter", "shape_index", "centroid_x", "centroid_y", "delta_cvt", "border"]


class FakeLibrary:
    """Stands in for a calibration library: records what it was asked, answers in the design's format."""

    def __init__(self):
        self.calls = []

    def infer(self, observables, *, reference_area=None, pixel_size=None):
        self.calls.append((dict(observables), reference_area, pixel_size))
        return {
            "scene": "static", "library": "fake",
            "e": {"value": 0.1, "low": 0.0, "high": 0.2},
            "p0": {"value": 3.9, "low": 3.8, "high": 4.0},
            "p0_eff": {"value": 3.55, "low": 3.4, "high": 3.7},
            "phase": "solid", "p_solid": 0.9, "in_distribution": True,
        }


@pytest.fixture(scope="module")
def rendered():
    return render_network(voronoi_network(64, seed=5, lloyd=10), cell_diameter_px=20, seed=1)


@pytest.fixture(scope="module")
def files(rendered, tmp_path_factory):
    d = tmp_path_factory.mktemp("inputs")
    tifffile.imwrite(d / "cells_labels.tif", rendered.labels.astype(np.uint16))
    tifffile.imwrite(d / "cells_skeleton.tif", rendered.skeleton.astype(np.uint8) * 255)
    tifffile.imwrite(d / "cells_raw.tif", rendered.image)
    rendered.network.save(d / "cells_network.npz")
    return d


@pytest.fixture(scope="module")
def truth(rendered):
    return cvtinfer.measure(rendered.network)


def test_labels_image_matches_the_exact_network(files, truth):
    res = analyze(files / "cells_labels.tif", infer=False)
    assert isinstance(res, AnalysisResult)
    assert res.kind == "labels" and res.kind_reason
    assert res.inference is None
    assert res.observables["n_cells"] == pytest.approx(truth["n_cells"], abs=3)
    assert res.observables["mean_p"] == pytest.approx(truth["mean_p"], abs=0.03)
    assert res.observables["p6"] == pytest.approx(truth["p6"], abs=0.1)
    assert res.labels.shape == res.image.shape
    assert list(res.cells.columns[: len(CELL_COLUMNS)]) == CELL_COLUMNS
    assert len(res.cells) == res.network.n_cells
    # The table is the network's own geometry.
    np.testing.assert_allclose(res.cells["perimeter"], res.network.cell_perimeter())


def test_skeleton_input_goes_through_labels(files, truth, rendered):
    res = analyze(files / "cells_skeleton.tif", infer=False)
    assert res.kind == "skeleton"
    assert res.image.dtype == bool
    assert res.observables["mean_p"] == pytest.approx(truth["mean_p"], abs=0.03)
    assert res.labels.max() >= (~rendered.network.border).sum()


def test_network_file_skips_segmentation(files, truth):
    res = analyze(files / "cells_network.npz", infer=False)
    assert res.kind == "network" and res.labels is None and res.image is None
    for k in ("n_cells", "mean_p", "var_p", "p6", "delta_cvt"):
        assert res.observables[k] == pytest.approx(truth[k], rel=1e-12)


def test_raw_image_is_segmented(files, truth):
    res = analyze(files / "cells_raw.tif", kind="raw", infer=False, cell_diameter=20)
    assert res.kind == "raw"
    assert res.observables["mean_p"] == pytest.approx(truth["mean_p"], abs=0.05)


def test_in_memory_inputs(rendered, truth):
    res = analyze(rendered.labels, kind="labels", infer=False)
    assert res.input == "<array>" and res.stem == "array"
    res = analyze(rendered.network, infer=False)
    assert res.observables["mean_p"] == pytest.approx(truth["mean_p"], rel=1e-12)


def test_inference_gets_the_observables_and_the_scale(files):
    lib = FakeLibrary()
    res = analyze(files / "cells_labels.tif", library=lib, pixel_size=0.5, reference_area=30.0)
    assert res.inference["phase"] == "solid"
    (obs, ref, px), = lib.calls
    assert ref == 30.0 and px == 0.5
    # The observables carry the mean area (px²) of the cells the statistics use, to pin e.
    used = res.cells[res.cells.used]
    assert obs["mean_area"] == pytest.approx(used.area.mean(), rel=1e-12)
    assert obs == res.observables
    lib2 = FakeLibrary()
    analyze(files / "cells_labels.tif", library=lib2)
    assert lib2.calls[0][0]["mean_area"] == pytest.approx(used.area.mean(), rel=1e-12)  # always measured
    np.testing.assert_allclose(res.cells["area_um2"], res.cells["area"] * 0.25)
    np.testing.assert_allclose(res.cells["perimeter_um"], res.cells["perimeter"] * 0.5)
    doc = json.loads(res.to_json())
    assert {"input", "kind", "observables", "inference"} <= set(doc)
    assert doc["inference"]["e"] == {"value": 0.1, "low": 0.0, "high": 0.2}
    assert doc["image_info"]["pixel_size_um"] == 0.5


def test_save_writes_every_file_with_the_documented_columns(files, tmp_path):
    res = analyze(files / "cells_labels.tif", library=FakeLibrary())
    written = res.save(tmp_path / "out")
    assert set(written) == set(OUTPUT_SUFFIXES)
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == sorted(
        f"cells_labels{s}" for s in OUTPUT_SUFFIXES.values()
    )
    doc = json.loads(written["json"].read_text())
    assert doc["kind"] == "labels" and doc["observables"]["n_cells"] == res.observables["n_cells"]
    cells = pd.read_csv(written["cells"])
    # the CSV has DESIGN.md's order, with the input's label IDs second
    assert list(cells.columns[: len(CELL_COLUMNS)]) == CELL_COLUMNS
    net = load_network(written["network"])
    np.testing.assert_array_equal(net.vertices, res.network.vertices)
    np.testing.assert_array_equal(net.border, res.network.border)
    verts = pd.read_csv(written["vertices"])
    assert list(verts.columns) == ["vertex", "x", "y", "n_cells_meeting"]
    np.testing.assert_allclose(verts[["x", "y"]].to_numpy(), net.vertices)
    # n_cells_meeting counted independently from the cell loops.
    counts = np.zeros(net.n_vertices, int)
    for c in range(net.n_cells):
        counts[net.cell(c)] += 1
    np.testing.assert_array_equal(verts["n_cells_meeting"], counts)
    edges = pd.read_csv(written["edges"])
    assert list(edges.columns) == ["edge", "vertex_a", "vertex_b", "cell_a", "cell_b", "length"]
    a, b = net.vertices[edges.vertex_a], net.vertices[edges.vertex_b]
    np.testing.assert_allclose(edges.length, np.hypot(*(a - b).T))
    # Each edge is a consecutive vertex pair of the cells on both of its sides.
    for row in edges.sample(20, random_state=0).itertuples():
        for c in (row.cell_a, row.cell_b):
            if c >= 0:
                loop = list(net.cell(c))
                i = loop.index(row.vertex_a)
                assert row.vertex_b in (loop[(i + 1) % len(loop)], loop[i - 1])
    assert written["overlay"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_failed_save_leaves_nothing_behind(files, tmp_path, monkeypatch):
    res = analyze(files / "cells_labels.tif", infer=False)
    out = tmp_path / "out"
    res.save(out, plot=False)
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def boom(*a, **k):
        raise RuntimeError("disk full")

    import cvtinfer.plots.overlay

    monkeypatch.setattr(cvtinfer.plots.overlay, "overlay_for_result", boom)  # what save draws with
    with pytest.raises(RuntimeError, match="disk full"):
        res.save(out)
    after = {p.name: p.read_bytes() for p in out.iterdir()}
    assert after == before  # earlier files intact, no temporary or partial file left


def test_plot_is_an_agg_figure(files):
    res = analyze(files / "cells_labels.tif", library=FakeLibrary())
    fig = res.plot()
    ax = fig.axes[0]
    title = ax.get_title(loc="left")
    assert "P(6)" in title and "Δ_CVT" in title and "e = 0.10" in title and "solid" in title
    assert len(fig.axes) == 2  # image + colour bar
    fig.canvas.draw()


def test_overlay_draws_the_voronoi_of_the_centroids():
    from scipy.spatial import Voronoi

    from cvtinfer.plots.overlay import voronoi_segments

    rng = np.random.default_rng(0)
    pts = rng.uniform(0, 10, size=(40, 2))
    seg = voronoi_segments(pts)
    vor = Voronoi(pts)
    n_finite = sum(1 for rv in vor.ridge_vertices if -1 not in rv)
    assert seg.shape == (n_finite, 2, 2)
    # Every ridge is equidistant from the two seeds it separates (midpoint test).
    for (i, j), rv in zip(vor.ridge_points, vor.ridge_vertices):
        if -1 not in rv:
            m = vor.vertices[rv].mean(axis=0)
            assert np.linalg.norm(m - pts[i]) == pytest.approx(np.linalg.norm(m - pts[j]))
    keep = np.zeros(40, bool)
    keep[:5] = True
    assert len(voronoi_segments(pts, keep)) < n_finite
    assert voronoi_segments(pts[:2]).shape == (0, 2, 2)


@pytest.mark.parametrize(
    "content, match",
    [(b"", "empty"), (b"not an image at all", "TIFF|read|image")],
)
def test_bad_files_raise_one_clear_error_naming_the_file(tmp_path, content, match):
    f = tmp_path / "bad.tif"
    f.write_bytes(content)
    with pytest.raises(InputError, match=match) as info:
        analyze(f, infer=False)
    assert str(f) in str(info.value)
    assert "\n" not in str(info.value)


def test_degenerate_images_are_refused(tmp_path):
    one = np.ones((40, 40), np.uint16)
    tifffile.imwrite(tmp_path / "one.tif", one)
    with pytest.raises(InputError, match="one.tif"):
        analyze(tmp_path / "one.tif", kind="labels", infer=False)
    two = np.ones((40, 40), np.uint16)
    two[:, 20:] = 2
    tifffile.imwrite(tmp_path / "two.tif", two)
    with pytest.raises(InputError, match="two.tif"):
        analyze(tmp_path / "two.tif", kind="labels", infer=False)


@pytest.mark.parametrize("kw", [dict(kind="photo"), dict(pixel_size=-1), dict(cell_diameter=0)])
def test_bad_arguments(files, kw):
    with pytest.raises(InputError):
        analyze(files / "cells_labels.tif", infer=False, **kw)


def test_public_api_names(rendered):
    # The package attribute may be the function or (once imported) the module: both run it.
    res = cvtinfer.analyze(rendered.network, infer=False)
    assert isinstance(res, AnalysisResult)
    assert cvtinfer.AnalysisResult is AnalysisResult
    assert cvtinfer.render_network is render_network


def test_periodic_network_input_plots_without_an_image(tmp_path):
    net = voronoi_network(49, seed=3, lloyd=5)
    res = analyze(net, infer=False)
    assert res.observables["n_cells"] == 49  # every cell of a periodic tissue counts
    fig = res.plot()
    ax = fig.axes[0]
    assert ax.get_xlim() == pytest.approx((-0.14, 7.14), abs=0.01)
    paths = res.save(tmp_path)
    assert load_network(paths["network"]).periodic


def test_periodic_voronoi_regions_tile_the_box():
    from cvtinfer.plots.overlay import voronoi_segments

    rng = np.random.default_rng(1)
    box = np.array([6.0, 4.0])
    pts = rng.uniform(0, 1, size=(30, 2)) * box
    seg = voronoi_segments(pts, box=box)
    # Each seed's region, as triangles (seed, ridge ends): together they tile the box once.
    # Ridges between two seeds count for both; the nearer seed (of each ridge's two) is found by distance.
    total = 0.0
    for a, b in seg:
        mid = 0.5 * (a + b)
        d = np.linalg.norm(pts - mid, axis=1)
        for i in np.flatnonzero(np.isclose(d, d.min(), rtol=1e-9, atol=1e-9)):
            u, v = a - pts[i], b - pts[i]
            total += 0.5 * abs(u[0] * v[1] - u[1] * v[0])
    assert total == pytest.approx(box.prod(), rel=1e-9)
