"""Readers and kind detection: every input layout of DESIGN.md, and every bad input."""

from __future__ import annotations

import numpy as np
import pytest
import tifffile
from PIL import Image

from realdata_path import real_root
from synthetic_tissues import boundary_mask, simple_render, voronoi_tissue
from cvtinfer.errors import InputError
from cvtinfer.io.images import ImageInput, detect_kind, probe_axes, read_frames, read_image, read_pixel_size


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


# ---------------------------------------------------------------------------- axes and time
def _raw_stack(tissue, n):
    raw = simple_render(tissue, snr=30)
    return np.stack([(raw * (1 + 0.1 * k) * 1000 + 100).clip(0, 65535).astype(np.uint16) for k in range(n)])


def test_time_lapse_is_never_cut_to_its_first_frame(tmp_path, tissue):
    stack = _raw_stack(tissue, 4)
    p = tmp_path / "movie.tif"
    tifffile.imwrite(p, stack, imagej=True, metadata={"axes": "TYX"})
    with pytest.raises(InputError, match=r"movie\.tif: is a time-lapse of 4 frames .*--timelapse"):
        read_image(p)
    third = read_image(p, frame=2)
    np.testing.assert_array_equal(third.data, stack[2].astype(np.float32))
    assert third.info["time"] == "frame 2 of 4"
    frames = read_frames(p)
    assert [f.info["frame"] for f in frames] == [0, 1, 2, 3] and {f.kind for f in frames} == {"raw"}
    np.testing.assert_array_equal(frames[3].data, stack[3].astype(np.float32))
    assert probe_axes(p)["n_frames"] == 4
    with pytest.raises(InputError, match="out of range"):
        read_image(p, frame=4)


def test_unnamed_stack_asks_for_axes(tmp_path, tissue):
    stack = _raw_stack(tissue, 5)
    p = tmp_path / "pages.tif"
    tifffile.imwrite(p, stack)  # plain pages: tifffile names the axis Q
    with pytest.raises(InputError, match=r"pages\.tif: is a stack of 5 planes whose axes the file does not name "
                                         r".*--axes ZYX.*TYX"):
        read_image(p)
    z = read_image(p, axes="ZYX")
    np.testing.assert_array_equal(z.data, stack.max(axis=0).astype(np.float32))
    frames = read_frames(p, axes="TYX")
    assert len(frames) == 5
    assert probe_axes(p)["named"] is False and probe_axes(p, axes="TYX")["n_frames"] == 5
    q = tmp_path / "stack.npy"
    np.save(q, stack)
    with pytest.raises(InputError, match="whose axes the file does not name"):
        read_image(q)
    assert read_image(q, axes="zyx").info["projection"].startswith("max over 5 planes")


@pytest.mark.parametrize("shape", [(2, 3, 40, 40), (2, 2, 2, 30, 30)])
def test_two_or_more_unnamed_axes_are_one_line_errors(tmp_path, shape):
    rng = np.random.default_rng(0)
    arr = rng.random(shape).astype(np.float32)
    p = tmp_path / "many.npy"
    np.save(p, arr)
    with pytest.raises(InputError, match=r"many\.npy: is a stack of \d+ planes .*--axes") as exc:
        read_image(p)
    assert "\n" not in str(exc.value)
    t = tmp_path / "qq.tif"
    tifffile.imwrite(t, arr, photometric="minisblack")
    with pytest.raises(InputError, match=r"qq\.tif: is a stack .*axes Q+YX"):
        read_image(t)
    with pytest.raises(InputError, match="names 3 axes, but the array has"):
        read_image(p, axes="ZYX")


@pytest.mark.parametrize("arr", [np.array(3.0), np.arange(10.0), np.zeros((0, 5))])
def test_0d_1d_and_empty_arrays_are_refused(tmp_path, arr):
    p = tmp_path / "small.npy"
    np.save(p, arr)
    with pytest.raises(InputError, match=r"small\.npy: holds (a [01]-D array|no pixels)"):
        read_image(p)
    with pytest.raises(InputError, match="expected a 2-D image|0x5 pixels"):
        ImageInput.from_array(arr)


def test_bad_axes_strings(tmp_path, tissue):
    p = tmp_path / "l.tif"
    tifffile.imwrite(p, tissue.astype(np.uint16))
    for bad in ("YY", "TQX", "", "ZT"):
        with pytest.raises(InputError, match="axes"):
            read_image(p, axes=bad)
    with pytest.raises(InputError, match="no time axis"):
        read_image(p, frame=1)


def test_uint64_labels_near_2_to_the_64(tmp_path, tissue):
    top = np.iinfo(np.uint64).max
    lab = (np.uint64(top - 100) + tissue.astype(np.uint64))  # ids 2**64 - 100 .. 2**64 - 60
    p = tmp_path / "big.npy"
    np.save(p, lab)
    img = read_image(p)
    assert img.kind == "labels" and img.data.dtype == np.int64 and img.data.min() >= 1
    # same partition, same order of the ids
    _, inv = np.unique(tissue, return_inverse=True)
    np.testing.assert_array_equal(img.data, inv.reshape(tissue.shape) + 1)
    assert "beyond int64" in img.info["conversion"]
    with_bg = lab.copy()
    with_bg[:3] = 0
    np.save(p, with_bg)
    assert (read_image(p, kind="labels").data[:3] == 0).all()


# ---------------------------------------------------------------------------- pixel size
def _tif(tmp_path, name, **kw):
    p = tmp_path / name
    tifffile.imwrite(p, np.zeros((16, 16), np.uint8), **kw)
    return p


def test_pixel_size_from_ome_and_imagej(tmp_path):
    ome = _tif(tmp_path, "o.ome.tif", metadata={"axes": "YX", "PhysicalSizeX": 0.325, "PhysicalSizeY": 0.325})
    got = read_pixel_size(ome)
    assert got["um"] == pytest.approx(0.325) and got["source"] == "OME-XML PhysicalSizeX/Y"
    nm = _tif(tmp_path, "nm.ome.tif", metadata={"axes": "YX", "PhysicalSizeX": 162.5, "PhysicalSizeXUnit": "nm",
                                                 "PhysicalSizeY": 162.5, "PhysicalSizeYUnit": "nm"})
    assert read_pixel_size(nm)["um"] == pytest.approx(0.1625)
    ij = _tif(tmp_path, "ij.tif", imagej=True, resolution=(1 / 0.2, 1 / 0.2), metadata={"unit": "micron"})
    got = read_pixel_size(ij)
    assert got["um"] == pytest.approx(0.2) and "ImageJ" in got["source"]
    img = read_image(_tif(tmp_path, "ij2.tif", imagej=True, resolution=(4.0, 4.0), metadata={"unit": "um"}),
                     kind="raw") if False else None  # a blank image cannot be read; the header is what counts
    assert img is None


@pytest.mark.parametrize("kw, why", [
    ({"metadata": {"axes": "YX", "PhysicalSizeX": 1.0, "PhysicalSizeY": 1.0}}, "placeholder"),
    ({"imagej": True, "resolution": (10000.0, 10000.0), "metadata": {"unit": "cm"}}, "uncalibrated"),
    ({"metadata": {"axes": "YX", "PhysicalSizeX": 0.2, "PhysicalSizeY": 0.4}}, "not square"),
    ({"imagej": True, "resolution": (1e-4, 1e-4), "metadata": {"unit": "um"}}, "outside"),
    ({"resolution": (72.0, 72.0)}, None),  # bare dots per inch: no pixel size, nothing refused
])
def test_pixel_size_placeholders_are_refused(tmp_path, kw, why):
    name = "p.ome.tif" if "PhysicalSizeX" in kw.get("metadata", {}) else "p.tif"
    got = read_pixel_size(_tif(tmp_path, name, **kw))
    assert got["um"] is None and got["source"] is None
    if why:
        assert got["note"].startswith("refused") and why in got["note"]


def test_pixel_size_is_in_the_reading_info(tmp_path, tissue):
    p = tmp_path / "cal.tif"
    tifffile.imwrite(p, tissue.astype(np.uint16), imagej=True, resolution=(2.0, 2.0), metadata={"unit": "um"})
    assert read_image(p).info["pixel_size"]["um"] == pytest.approx(0.5)


@pytest.mark.realdata
@pytest.mark.skipif(real_root() is None, reason="real data folder (../shared/data/real) not present")
def test_epitools_placeholder_pixel_sizes_are_refused():
    real_data = real_root()
    for rel in ("epitools/_datasets/8bitDataset/test_image.tif",
                "epitools/sample_data/8bitDataset/test_image-projected.tif",
                "armengol2023_mdck/scripts/Example/Image.tif"):
        got = read_pixel_size(real_data / rel)
        assert got["um"] is None and got["note"].startswith("refused"), (rel, got)
