"""Readers and kind detection: every input layout of DESIGN.md, and every bad input."""

from __future__ import annotations

import numpy as np
import pytest
import tifffile
from PIL import Image

from synthetic_tissues import boundary_mask, simple_render, voronoi_tissue
from cvtinfer.errors import InputError
from cvtinfer.io.images import ImageInput, detect_kind, read_image


@pytest.fixture(scope="module")
def tissue():
    _, labels = voronoi_tissue(40, (120, 130), seed=2)
    return labels


def _skeleton(labels):
    """One-pixel junction lines (right/lower pixel of every boundary)."""
    b = np.zeros(labels.shape, bool)
    b[:, 1:] |= labels[:, 1:] != labels[:, :-1]
    b[1:, :] |= labels[1:, :] != labels[:-1, :]
    return b


# ---------------------------------------------------------------------------- labels
@pytest.mark.parametrize("dtype", [np.uint16, np.uint32, np.int32])
def test_label_tiff(tmp_path, tissue, dtype):
    p = tmp_path / "labels.tif"
    tifffile.imwrite(p, tissue.astype(dtype))
    img = read_image(p)
    assert img.kind == "labels"
    assert img.data.dtype == np.int64
    np.testing.assert_array_equal(img.data, tissue)
    assert "piecewise-constant" in img.reason
    assert img.info["dtype"] == np.dtype(dtype).name


def test_label_png_16bit_cellpose_name(tmp_path, tissue):
    p = tmp_path / "img_cp_masks.png"
    lab = tissue.astype(np.uint16)
    lab[:5] = 0  # background strip
    Image.fromarray(lab).save(p)
    img = read_image(p)
    assert img.kind == "labels"
    np.testing.assert_array_equal(img.data, lab)
    assert "Cellpose" in img.reason


def test_npy_labels_and_pickled_seg_npy_refused(tmp_path, tissue):
    p = tmp_path / "labels.npy"
    np.save(p, tissue)
    assert read_image(p).kind == "labels"
    seg = tmp_path / "img_seg.npy"
    np.save(seg, np.array({"masks": tissue}, dtype=object), allow_pickle=True)
    with pytest.raises(InputError, match=r"img_seg\.npy: .*pickled.*_cp_masks\.png"):
        read_image(seg)


def test_epitools_style_labels_without_background(tmp_path, tissue):
    p = tmp_path / "seg.tif"
    tifffile.imwrite(p, tissue.astype(np.uint32), ome=True)
    img = read_image(p)
    assert img.kind == "labels" and img.data.min() >= 1


# ---------------------------------------------------------------------------- skeletons
@pytest.mark.parametrize("white", [255, 65535])
def test_skeleton_grey(tmp_path, tissue, white):
    sk = _skeleton(tissue)
    p = tmp_path / "sk.tif"
    tifffile.imwrite(p, (sk * white).astype(np.uint8 if white == 255 else np.uint16))
    img = read_image(p)
    assert img.kind == "skeleton"
    assert img.data.dtype == bool
    np.testing.assert_array_equal(img.data, sk)
    assert "thin lines" in img.reason


def test_skeleton_rgb_with_frame_and_thick(tmp_path, tissue):
    sk = boundary_mask(tissue)  # 2 px wide
    sk[0, :] = sk[-1, :] = sk[:, 0] = sk[:, -1] = True
    rgb = np.repeat((sk * 255).astype(np.uint8)[..., None], 3, axis=2)
    p = tmp_path / "sk.tif"
    tifffile.imwrite(p, rgb, photometric="rgb")
    img = read_image(p)
    assert img.kind == "skeleton"
    assert img.info["channel_reason"] == "all 3 channels are identical"
    np.testing.assert_array_equal(img.data, sk)


def test_inverted_skeleton(tmp_path, tissue):
    sk = _skeleton(tissue)
    p = tmp_path / "inv.png"
    Image.fromarray(((~sk) * 255).astype(np.uint8)).save(p)
    img = read_image(p)
    assert img.kind == "skeleton"
    assert "inverted" in img.reason
    np.testing.assert_array_equal(img.data, sk)


@pytest.mark.parametrize("given", ["image", "folder"])
def test_tissue_analyzer_layout(tmp_path, tissue, given):
    raw = simple_render(tissue)
    tifffile.imwrite(tmp_path / "frame1.tif", raw)
    (tmp_path / "frame1").mkdir()
    sk = _skeleton(tissue)
    Image.fromarray((sk * 255).astype(np.uint8)).save(tmp_path / "frame1" / "handCorrection.png")
    img = read_image(tmp_path / ("frame1.tif" if given == "image" else "frame1"))
    assert img.kind == "skeleton"
    assert img.path.name == "handCorrection.png"
    assert "Tissue Analyzer" in img.reason


# ---------------------------------------------------------------------------- raw
@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.float32, np.float64])
def test_raw_dtypes(tmp_path, tissue, dtype):
    raw = simple_render(tissue, snr=8)
    raw = (raw - raw.min()) / (raw.max() - raw.min())
    if np.dtype(dtype).kind == "u":
        raw = raw * np.iinfo(dtype).max
    p = tmp_path / "raw.tif"
    tifffile.imwrite(p, raw.astype(dtype))
    img = read_image(p)
    assert img.kind == "raw"
    assert img.data.dtype == np.float32
    np.testing.assert_allclose(img.data, raw.astype(dtype).astype(np.float32))


def test_zcyx_stack_picks_junction_channel_and_projects(tmp_path, tissue):
    junc = simple_render(tissue, snr=20, seed=1)
    rng = np.random.default_rng(0)
    # channel 0: blurry blobs (nuclei), channel 1: junctions
    blobs = np.zeros(tissue.shape, np.float32)
    yy, xx = np.mgrid[0:tissue.shape[0], 0:tissue.shape[1]]
    for cy, cx in rng.uniform(10, 110, (25, 2)):
        blobs += np.exp(-((yy - cy) ** 2 + (xx - cx) ** 2) / 30.0)
    z = np.stack([np.stack([blobs * s, junc * s]) for s in (0.5, 1.0, 0.8)])  # Z, C, Y, X
    stack = (z / z.max() * 16000).astype(np.uint16)
    p = tmp_path / "zcyx.tif"
    tifffile.imwrite(p, stack, metadata={"axes": "ZCYX"})
    img = read_image(p)
    assert img.kind == "raw"
    assert img.info["channel"] == 1
    assert "ridge" in img.info["channel_reason"]
    np.testing.assert_array_equal(img.data, stack[:, 1].max(axis=0).astype(np.float32))
    mean = read_image(p, channel=1, project="mean")
    np.testing.assert_allclose(mean.data, stack[:, 1].astype(np.float64).mean(axis=0), rtol=1e-6)
    assert read_image(p, channel=0).info["channel"] == 0
    with pytest.raises(InputError, match="channel 5 is out of range.*2 channels"):
        read_image(p, channel=5)
    with pytest.raises(InputError, match="stack of 3 planes.*--project"):
        read_image(p, project="none")


def test_rgb_composite_picks_green(tmp_path, tissue):
    junc = simple_render(tissue, snr=20)
    junc = (np.clip(junc, 0, None) / junc.max() * 255).astype(np.uint8)
    blobs = np.zeros_like(junc)
    blobs[20:40, 20:40] = 200
    blobs[70:95, 60:90] = 180
    rgb = np.stack([np.zeros_like(junc), junc, blobs], axis=2)
    p = tmp_path / "composite.png"
    Image.fromarray(rgb).save(p)
    img = read_image(p)
    assert img.info["channel"] == 1


def test_imagej_header_claims_more_pages_than_exist(tmp_path, tissue):
    raw = (simple_render(tissue) * 100 + 50).clip(0, 255).astype(np.uint8)
    p = tmp_path / "short.tif"
    tifffile.imwrite(p, raw, description="ImageJ=1.53f\nimages=4\nframes=4\nloop=false", metadata=None,
                     compression="zlib")
    with pytest.raises(IndexError):
        tifffile.imread(p)  # the real-world failure this reader works around
    img = read_image(p)
    np.testing.assert_array_equal(img.data, raw.astype(np.float32))
    assert "1 page" in img.info["note"]


def test_nan_pixels_replaced_but_all_nan_refused(tmp_path, tissue):
    raw = simple_render(tissue).astype(np.float32)
    raw[3, 4] = np.nan
    p = tmp_path / "some_nan.tif"
    tifffile.imwrite(p, raw)
    img = read_image(p)
    assert np.isfinite(img.data).all() and "NaN" in img.info["non_finite_pixels"]
    q = tmp_path / "nan.tif"
    tifffile.imwrite(q, np.full((30, 30), np.nan, np.float32))
    with pytest.raises(InputError, match=r"nan\.tif: every pixel is NaN"):
        read_image(q)


# ---------------------------------------------------------------------------- bad input
def test_missing_empty_truncated_and_non_image(tmp_path, tissue):
    with pytest.raises(InputError, match=r"nope\.tif: no such file"):
        read_image(tmp_path / "nope.tif")
    empty = tmp_path / "empty.tif"
    empty.write_bytes(b"")
    with pytest.raises(InputError, match=r"empty\.tif: file is empty"):
        read_image(empty)
    good = tmp_path / "good.png"
    Image.fromarray(tissue.astype(np.uint16)).save(good)
    trunc = tmp_path / "trunc.png"
    trunc.write_bytes(good.read_bytes()[:200])
    with pytest.raises(InputError, match=r"trunc\.png: cannot read"):
        read_image(trunc)
    goodt = tmp_path / "good.tif"
    tifffile.imwrite(goodt, tissue.astype(np.uint16))
    trunct = tmp_path / "trunc.tif"
    trunct.write_bytes(goodt.read_bytes()[:300])
    with pytest.raises(InputError, match=r"trunc\.tif: "):
        read_image(trunct)
    text = tmp_path / "notes.tif"
    text.write_text("this is not an image\n")
    with pytest.raises(InputError, match=r"notes\.tif: not a readable TIFF"):
        read_image(text)
    txt = tmp_path / "notes.txt"
    txt.write_text("hello")
    with pytest.raises(InputError, match=r"notes\.txt: not an image file"):
        read_image(txt)


def test_uniform_and_tiny_images(tmp_path):
    p = tmp_path / "uniform.tif"
    tifffile.imwrite(p, np.full((50, 50), 7, np.uint16))
    with pytest.raises(InputError, match=r"uniform\.tif: image is uniform"):
        read_image(p)
    q = tmp_path / "one.png"
    Image.fromarray(np.array([[3]], np.uint8)).save(q)
    with pytest.raises(InputError, match=r"one\.png: image is 1x1"):
        read_image(q)


def test_bad_options(tmp_path, tissue):
    p = tmp_path / "l.tif"
    tifffile.imwrite(p, tissue.astype(np.uint16))
    with pytest.raises(InputError, match="unknown kind 'mask'"):
        read_image(p, kind="mask")
    with pytest.raises(InputError, match="unknown projection"):
        read_image(p, project="median")
    with pytest.raises(InputError, match="single channel"):
        read_image(p, channel=2)
    with pytest.raises(InputError, match="channel must be an integer"):
        read_image(p, channel="green")
    folder = tmp_path / "dir"
    folder.mkdir()
    with pytest.raises(InputError, match="is a folder"):
        read_image(folder)


def test_ambiguous_kind_refused_with_advice(tmp_path):
    # a posterised image: integer plateaus, but many small regions per value
    rng = np.random.default_rng(0)
    blocks = np.kron(rng.integers(0, 6, (40, 40)), np.ones((3, 3), int)).astype(np.uint8)
    p = tmp_path / "poster.tif"
    tifffile.imwrite(p, blocks)
    with pytest.raises(InputError, match=r"poster\.tif: cannot tell .*pass --kind raw\|labels\|skeleton"):
        read_image(p)
    img = read_image(p, kind="raw")
    assert img.kind == "raw" and img.reason == "--kind raw given"


def test_forced_kinds(tmp_path, tissue):
    raw = simple_render(tissue, snr=50)
    p = tmp_path / "raw.tif"
    tifffile.imwrite(p, raw)
    sk = read_image(p, kind="skeleton")
    assert sk.data.dtype == bool and "Otsu" in sk.info["conversion"]
    with pytest.raises(InputError, match="integer pixel values"):
        read_image(p, kind="labels")


def test_detect_kind_on_arrays(tissue):
    assert detect_kind(tissue)[0] == "labels"
    assert detect_kind(_skeleton(tissue).astype(np.uint8))[0] == "skeleton"
    assert detect_kind(simple_render(tissue))[0] == "raw"
    img = ImageInput.from_array(tissue, kind="auto")
    assert img.kind == "labels" and img.name == "<array>"
    with pytest.raises(InputError, match="<array>: expected a 2-D image"):
        ImageInput.from_array(np.zeros((3, 3, 3)))
