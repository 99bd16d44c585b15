"""The overlay (outlines by default, scaled, with IDs) and the library-map figure."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from matplotlib.collections import LineCollection, PolyCollection

from cvtinfer.front.render import render_network, voronoi_network
from cvtinfer.pipeline import analyze
from cvtinfer.plots.overlay import library_map_figure, overlay_for_result


@pytest.fixture(scope="module")
def result():
    r = render_network(voronoi_network(80, seed=2, lloyd=10), cell_diameter_px=22, snr=10, seed=1)
    return analyze(r.image, kind="raw", infer=False)


def _legend_texts(fig):
    return [t.get_text() for t in fig.axes[0].get_legend().get_texts()]


def test_outlines_keep_the_stain_visible_and_count_left_out_cells_like_the_console(result):
    fig = overlay_for_result(result)
    polys = [c for c in fig.axes[0].collections if isinstance(c, PolyCollection)]
    assert polys and all(len(c.get_facecolor()) == 0 or np.all(c.get_facecolor()[:, 3] == 0) for c in polys)
    left_out = result.network.n_cells - result.observables["n_cells"]
    assert f"left out ({left_out} cells)" in _legend_texts(fig)
    filled = overlay_for_result(result, style="fill")
    assert any(np.any(c.get_facecolor()[:, 3] > 0) for c in filled.axes[0].collections
               if isinstance(c, PolyCollection))


def test_cell_ids_are_the_label_column(result):
    from cvtinfer.io.results import cell_labels

    fig = overlay_for_result(result, show_ids=True)
    texts = {t.get_text() for t in fig.axes[0].texts}
    used = result.cells["used"].to_numpy(bool)
    assert texts == {str(v) for v in cell_labels(result)[used]}
    assert not overlay_for_result(result, show_ids=False).axes[0].texts


def test_line_width_scales_with_the_image(result):
    small = overlay_for_result(result, show_ids=False)
    big_img = np.kron(result.image, np.ones((4, 4), np.float32))
    big = analyze(big_img, kind="raw", infer=False, cell_diameter=88)

    def widths(fig):
        return max(float(np.max(c.get_linewidths())) for c in fig.axes[0].collections
                   if isinstance(c, (LineCollection, PolyCollection)))

    assert widths(overlay_for_result(big, show_ids=False)) < widths(small)


def test_library_map_places_the_tissue_and_its_interval():
    rng = np.random.default_rng(0)
    table = pd.DataFrame({"view": ["img24"] * 50, "mean_p": rng.uniform(3.7, 4.3, 50), "p6": rng.uniform(.3, .7, 50),
                          "delta_cvt": rng.uniform(0, .2, 50), "e": rng.uniform(0, .5, 50),
                          "p0_eff": rng.uniform(3, 4.5, 50)})
    obs = {"mean_p": 3.9, "p6": 0.5, "delta_cvt": 0.05}
    inf = {"e": {"value": 0.2, "low": 0.1, "high": 0.3}, "p0_eff": {"value": 3.7, "low": 3.6, "high": 3.8},
           "in_distribution": False, "why_out_of_distribution": "far away"}
    fig = library_map_figure(obs, inf, table, title="x")
    axes = [a for a in fig.axes if a.get_xlabel()]
    assert [a.get_xlabel() for a in axes] == ["⟨p⟩", "⟨p⟩", "p0_eff"]
    stars = [c for c in axes[0].collections if c.get_offsets().shape == (1, 2)]
    np.testing.assert_allclose(stars[0].get_offsets()[0], [3.9, 0.5])
    assert "do not trust" in fig._suptitle.get_text()


def test_the_overlay_shows_cell_axes_principal_axes_and_the_stretch_ellipse():
    from matplotlib.patches import Ellipse

    from cvtinfer.geometry.network import Network
    from cvtinfer.plots.overlay import cell_axis_segments, overlay_figure

    base = voronoi_network(80, seed=4, lloyd=10)
    net = Network(base.vertices * [1.5, 1.0], base.cell_vertices, base.cell_offsets, border=base.border)
    from cvtinfer.observables.summary import cell_table, measure

    obs = measure(net, extended=False)
    inf = {"e1": {"value": 0.3, "low": 0.2, "high": 0.4}, "e2": {"value": 0.0, "low": -0.05, "high": 0.05},
           "theta_deg": {"value": 10.0, "low": 4.0, "high": 16.0}, "e": {"value": 0.1, "low": 0, "high": 0.2}}
    fig = overlay_figure(net, observables=obs, inference=inf)
    ax = fig.axes[0]
    used = cell_table(net)["used"].to_numpy(bool)
    bars = [c for c in ax.collections if isinstance(c, LineCollection) and len(c.get_segments()) == used.sum()]
    assert bars, "one elongation bar per used cell"
    # the bars of a tissue stretched along x point along x
    d = np.array([s[1] - s[0] for s in bars[0].get_segments()])
    assert np.median(np.abs(d[:, 0]) > np.abs(d[:, 1])) == 1
    ellipses = [p for p in ax.patches if isinstance(p, Ellipse)]
    assert len(ellipses) == 3  # the estimate and the two ends of its interval
    main = max(ellipses, key=lambda p: p.get_linewidth())
    assert main.angle == pytest.approx(10.0) and main.width / main.height == pytest.approx(1.3)
    labels = _legend_texts(fig)
    assert any("principal axes" in t for t in labels) and any("inferred stretch" in t for t in labels)
    assert "θ = 10°" in ax.get_title(loc="left")
    # no tensor inference: no ellipse, the axes stay
    plain = overlay_figure(net, observables=obs, inference={"e": {"value": 0.1, "low": 0, "high": 0.2}})
    assert not [p for p in plain.axes[0].patches if isinstance(p, Ellipse)]
    off = overlay_figure(net, observables=obs, anisotropy=False)
    assert not any("elongation" in t for t in _legend_texts(off))
    seg = cell_axis_segments(np.array([[0.0, 0.0], [1.0, 1.0]]), np.array([0.0, np.nan]), np.array([0.0, 0.0]),
                             np.array([1.0, 1.0]))
    assert seg.shape == (1, 2, 2) and np.allclose(seg[0], 0.0)
