"""Observables on real published segmentations (skipped where ../shared/data/real is absent).

Nothing from that folder is copied into the repository: the tests read it in place.
"""

import json
import os
from pathlib import Path

import numpy as np
import pytest

from cvtinfer.geometry.network import Network
from cvtinfer.observables.summary import cell_table, measure

pytestmark = pytest.mark.realdata

REAL = Path(os.environ.get("CVTINFER_REAL_DATA", Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "real"))


def need(rel):
    path = REAL / rel
    if not path.exists():
        pytest.skip(f"real data not available: {path}")
    return path


@pytest.mark.parametrize("image", ["Image1", "Image53"])
def test_published_mdck_polygons_keep_their_coordination_numbers(image):
    # Armengol-Collado et al. 2023: cells as tricellular-junction polygons (closed, 1-based x, y)
    cells = json.loads(need(f"armengol2023_mdck/derived/{image}_Polygon.json").read_text())["cells"]
    polys = [np.asarray(c["vertices"], float)[:-1] - 1 for c in cells]
    net = Network.from_polygons(polys)
    table = cell_table(net)
    used = table.used.to_numpy()
    assert used.sum() >= 50
    n_published = np.array([len(p) for p in polys])
    np.testing.assert_array_equal(table.n_sides.to_numpy()[used], n_published[used])
    obs = measure(net)
    assert all(np.isfinite(v) for v in obs.values())
    assert obs["n_self_intersecting"] == 0 and obs["dcvt_frac_fallback"] < 0.05
    # a real epithelium: close to, but measurably off, a CVT; shapes near the rigidity transition
    assert 0.03 < obs["delta_cvt"] < 0.3 and 3.8 < obs["mean_p"] < 4.2


def test_epitools_labels_measure_like_epitools():
    import pandas as pd
    import tifffile

    from cvtinfer.front import labels as labels_mod

    d = need("epitools/sample_data/8bitDataset")
    lab = tifffile.imread(d / "test_image-projected-segmented.tif")
    net = labels_mod.network_from_labels(lab)
    obs = measure(net)
    # 60 of the 94 cells do not touch the image border; a few may be left out as self-intersecting
    assert obs["n_cells_total"] - obs["n_border"] == 60
    assert obs["n_cells"] >= 55 and obs["n_cells"] + obs["n_self_intersecting"] + obs["n_degenerate"] >= 60
    assert all(np.isfinite(v) for v in obs.values())
    table = cell_table(net)
    table["label"] = net.meta["label"]
    ref = pd.read_csv(d / "test_image-projected-segmented-stats.csv")
    m = table[table.used].merge(ref, on="label", suffixes=("", "_epitools"))
    assert len(m) == obs["n_cells"]
    # polygon areas vs EpiTools' pixel counts (different definitions, same cells)
    assert np.median(m.area / m.area_epitools) == pytest.approx(1.0, abs=0.05)
    assert np.median(m.perimeter / m.perimeter_epitools) == pytest.approx(1.0, abs=0.1)
