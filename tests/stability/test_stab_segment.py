"""Segmentation on pathological images: a valid network or a clear one-line InputError.

Each image goes through the whole front end (:func:`cvtinfer.analyze` without inference:
read, detect kind, segment, labels -> network, measure). Whatever comes out must be
finite and geometrically valid; whatever is refused must be refused with one line that
names the input. Nothing else (no IndexError, ZeroDivisionError, MemoryError, warning)
may escape.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
import tifffile

import cvtinfer
from cvtinfer.errors import InputError
from cvtinfer.front.render import render_network, voronoi_network

from stabhelpers import self_intersects, shoelace


def _check_result(res):
    obs = res.observables
    assert all(np.isfinite(v) for v in obs.values()), {k: v for k, v in obs.items() if not np.isfinite(v)}
    assert obs["n_cells"] >= 1
    net = res.network
    assert np.all(np.isfinite(net.vertices))
    used = res.cells["used"].to_numpy()
    for c in np.flatnonzero(used):
        xy = net.cell_coordinates(c)
        assert shoelace(xy) > 0, f"used cell {c} has area {shoelace(xy)}"
        assert not self_intersects(xy), f"used cell {c} self-intersects"
    assert np.all(np.isfinite(res.cells.loc[used, "shape_index"]))
    assert res.cells.loc[used, "shape_index"].min() >= 2 * np.sqrt(np.pi) - 1e-9  # isoperimetric bound


def analyze_or_refuse(image, tmp_path=None, name="img.tif", **kw):
    """Run the front end on an array (or a TIFF of it): a checked result, or None if refused."""
    src = image
    if tmp_path is not None:
        src = tmp_path / name
        tifffile.imwrite(src, image)
    try:
        res = cvtinfer.analyze(src, infer=False, **kw)
    except InputError as exc:
        msg = str(exc)
        assert msg and "\n" not in msg and len(msg) < 500, msg
        if tmp_path is not None:
            assert msg.startswith(str(src)), msg
        return None
    _check_result(res)
    return res


H = 96


@functools.lru_cache(maxsize=None)
def _net():
    return voronoi_network(40, seed=3, lloyd=10)


def _rendered(**kw):
    return render_network(_net(), cell_diameter_px=18, seed=1, **kw)


def _half_nan():
    img = _rendered().image.astype(np.float32)
    img[:, : img.shape[1] // 2] = np.nan
    return img


def _labels_with_holes():
    lab = _rendered(snr=None).labels.copy()
    lab[::7, ::5] = 0  # scattered background pixels inside cells
    return lab


def _rng(name: str):
    """One generator per case, so a case's image does not depend on which cases ran before it."""
    return np.random.default_rng([12345, *name.encode()])


# Built when a test asks for them (not at collection): name -> maker of the image.
CASES = {
    "zeros": lambda r: np.zeros((H, H), np.uint8),
    "constant 7": lambda r: np.full((H, H), 7, np.uint16),
    "2x2": lambda r: np.array([[0, 1], [1, 0]], np.uint8),
    "1xN strip": lambda r: r.integers(0, 255, (1, 300)).astype(np.uint8),
    "3xN strip": lambda r: r.integers(0, 255, (3, 300)).astype(np.uint8),
    "all NaN": lambda r: np.full((H, H), np.nan, np.float32),
    "all inf": lambda r: np.full((H, H), np.inf, np.float64),
    "gaussian noise float": lambda r: r.normal(size=(H, H)).astype(np.float32),
    "uniform noise uint8": lambda r: r.integers(0, 256, (H, H)).astype(np.uint8),
    "salt and pepper 0/255": lambda r: (r.random((H, H)) < 0.5).astype(np.uint8) * 255,
    "sparse dots": lambda r: ((r.random((H, H)) < 0.01) * 255).astype(np.uint8),
    "one pixel on": lambda r: np.pad(np.full((1, 1), 255, np.uint8), ((40, 55), (40, 55))),
    "one pixel off": lambda r: np.pad(np.zeros((1, 1), np.uint8), ((40, 55), (40, 55)), constant_values=255),
    "stripes": lambda r: np.tile((np.arange(H) % 12 == 0).astype(np.uint8) * 255, (H, 1)),
    "grid lines": lambda r: (((np.arange(H) % 12 == 0)[:, None] | (np.arange(H) % 12 == 0)[None, :]) * 255
                             ).astype(np.uint8),
    "checkerboard labels": lambda r: (np.indices((H, H)).sum(axis=0) % 2 + 1).astype(np.uint16),
    "every pixel a label": lambda r: np.arange(1, 48 * 48 + 1, dtype=np.uint32).reshape(48, 48),
    "two labels": lambda r: np.repeat(np.array([[1, 2]], np.uint16), H, axis=0).repeat(H // 2, axis=1),
    "huge label values": lambda r: (np.arange(64, dtype=np.uint64).reshape(8, 8).repeat(12, 0).repeat(12, 1)
                                    + 2**40),
    "spike 1e30": lambda r: np.where(np.arange(H * H).reshape(H, H) == 777, 1e30, 0.0),
    "tiny floats": lambda r: r.random((H, H)) * 1e-300,
    "rendered x 1e300 (float64)": lambda r: _rendered().image.astype(np.float64) * 1e300,
    "negative floats": lambda r: -r.random((H, H)) * 1e6,
    "int64 extremes": lambda r: np.where(r.random((H, H)) < 0.5, np.iinfo(np.int64).min, np.iinfo(np.int64).max),
    "half NaN raw": lambda r: _half_nan(),
    "rendered SNR 1": lambda r: _rendered(snr=1.0, blur_px=2.0).image,
    "rendered no junction contrast": lambda r: _rendered(intensity_cv=0.0, background=0.98, snr=None).image,
    "labels with holes": lambda r: _labels_with_holes(),
    "rendered 3-px cells": lambda r: render_network(voronoi_network(200, seed=4), cell_diameter_px=3, seed=2).image,
    "elongated 6x2000": lambda r: np.tile(_rendered(snr=None).skeleton[:6], (1, 20))[:, :2000],
}


def case(name: str) -> np.ndarray:
    """The image of one pathological case."""
    return CASES[name](_rng(name))


@pytest.mark.parametrize("name", list(CASES))
def test_pathological_image_array(name):
    analyze_or_refuse(case(name))


@pytest.mark.parametrize("name", ["zeros", "2x2", "all NaN", "salt and pepper 0/255", "every pixel a label",
                                  "spike 1e30", "rendered SNR 1", "labels with holes"])
def test_pathological_image_file_names_the_file(name, tmp_path):
    analyze_or_refuse(case(name), tmp_path)


@pytest.mark.parametrize("kind", ["raw", "labels", "skeleton"])
@pytest.mark.parametrize("name", ["gaussian noise float", "salt and pepper 0/255", "checkerboard labels",
                                  "grid lines", "tiny floats"])
def test_forced_kind_on_the_wrong_image(kind, name):
    analyze_or_refuse(case(name), kind=kind)


@pytest.mark.parametrize("d", [0.5, 1.0, 2.0, 300.0, 1e6])
def test_absurd_cell_diameter(d):
    analyze_or_refuse(_rendered().image, cell_diameter=d)


def test_clean_labels_agree_with_the_exact_network():
    """The reference case: exact labels of a rendered tissue give its ⟨p⟩ and P(6)."""
    r = _rendered(snr=None)
    res = analyze_or_refuse(r.labels, kind="labels")
    assert res is not None
    truth = cvtinfer.measure(r.network, extended=False)
    assert abs(res.observables["mean_p"] - truth["mean_p"]) < 0.05
    assert abs(res.observables["p6"] - truth["p6"]) <= 0.15


def test_label_ids_beyond_int32_are_names_not_a_reason_to_refuse():
    """64 labels whose ids start at 2**40: the same network as ids 1..64 (was refused)."""
    big = analyze_or_refuse(case("huge label values"), kind="labels")
    small = analyze_or_refuse((case("huge label values") - 2**40 + 1).astype(np.uint16), kind="labels")
    assert big is not None and small is not None
    assert big.observables == small.observables
