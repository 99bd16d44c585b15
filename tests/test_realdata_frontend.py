"""Every file in the shared real-data folder loads and segments (skipped when it is absent)."""

from __future__ import annotations


import numpy as np
import pytest

from cvtinfer.io.images import read_image
from cvtinfer.front.labels import network_from_labels
from cvtinfer.front.segmentation import segment
from realdata_path import real_root

pytestmark = pytest.mark.realdata


ROOT = real_root()
needs_data = pytest.mark.skipif(ROOT is None, reason="real data folder (../shared/data/real) not present")

# file -> (kind auto picks, minimum interior cells found)
EXPECTED = {
    "armengol2023_mdck/data/tif/Image1.tif": ("raw", 80),
    "armengol2023_mdck/data/tif/Image53.tif": ("raw", 50),
    "armengol2023_mdck/scripts/Example/Image.tif": ("raw", 50),
    "epitools/_datasets/8bitDataset/test_image.tif": ("raw", 30),
    "epitools/sample_data/8bitDataset/test_image-projected.tif": ("raw", 30),
    "epitools/sample_data/8bitDataset/test_image-projected-segmented.tif": ("labels", 55),
    "forsys/examples/data/in_vivo/t_0.tif": ("skeleton", 20),
    "forsys/examples/data/in_vivo/t_4.tif": ("skeleton", 20),
    "skeletor_pupal_abdomen/Final_Skeleton/Final_Skeleton_Frame_1.tif": ("skeleton", 300),
    "skeletor_pupal_abdomen/Final_Skeleton/Final_Skeleton_Frame_4.tif": ("skeleton", 1500),
    "skeletor_pupal_abdomen/Raw_Skeleton/RS_Frame_1.tif": ("skeleton", 300),
    "skeletor_pupal_abdomen/Images/Frame_1.tif": ("raw", 200),
    "skeletor_pupal_abdomen/Images/Frame_4.tif": ("raw", 1000),
}


@needs_data
def test_every_image_is_covered():
    found = {str(p.relative_to(ROOT)) for p in ROOT.rglob("*.tif")}
    assert found == set(EXPECTED)


@needs_data
@pytest.mark.parametrize("rel", sorted(EXPECTED))
def test_real_file_loads_and_segments(rel):
    kind, min_cells = EXPECTED[rel]
    img = read_image(ROOT / rel)
    assert img.kind == kind, img.reason
    assert img.data.ndim == 2
    labels, info = segment(img, return_info=True)
    net = network_from_labels(labels, path=ROOT / rel, vertex_exclusion=info.get("vertex_exclusion"))
    inner = ~net.border
    assert inner.sum() >= min_cells
    p = net.cell_perimeter()[inner] / np.sqrt(net.cell_area()[inner])
    assert 3.6 < p.mean() < 5.0


@needs_data
def test_mdck_junction_channel_and_projection():
    img = read_image(ROOT / "armengol2023_mdck/data/tif/Image1.tif")
    assert img.info["channel"] == 1
    assert img.info["projection"].startswith("max over 3")


@needs_data
def test_skeletor_short_stack_and_epitools_labels():
    img = read_image(ROOT / "skeletor_pupal_abdomen/Images/Frame_1.tif")
    assert img.data.shape == (1027, 1931) and "1 page" in img.info["note"]
    lab = read_image(ROOT / "epitools/sample_data/8bitDataset/test_image-projected-segmented.tif")
    assert lab.data.min() == 1 and lab.data.max() == 94
    net = network_from_labels(segment(lab))
    assert net.n_cells == 94


@needs_data
def test_mdck_vertices_are_reproducible_across_z_planes():
    """Each z-plane of the MDCK stack segmented alone gives the same vertices to a few tenths of a pixel:
    the ~1.5 px disagreement with the published hand polygons is not our noise (FINDINGS.md)."""
    import tifffile
    from scipy.spatial import cKDTree

    from cvtinfer.front.segmentation import segment_raw
    from cvtinfer.front.vertices import refine_vertices

    stack = tifffile.imread(ROOT / "armengol2023_mdck/data/tif/Image53.tif")
    nets = []
    for z in (0, 1):
        plane = stack[z, 1].astype(np.float32)
        labels, info = segment_raw(plane, cell_diameter=43)
        net = network_from_labels(labels, vertex_exclusion=info["vertex_exclusion"])
        nets.append(refine_vertices(net, plane, line_sigma=info["ridge_sigma"]))
    d = cKDTree(nets[1].vertices).query(nets[0].vertices)[0]
    assert np.median(d[d < 5]) < 0.5
    assert (d < 5).mean() > 0.9
