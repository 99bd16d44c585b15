"""The shape functions against Armengol-Collado et al. (2023)'s published per-cell values (skipped
where ../shared/data/real is absent; nothing from it is copied into the repository)."""

import json

import numpy as np
import pytest
from realdata_path import real_root

from cvtinfer.geometry.network import Network
from cvtinfer.observables.anisotropy import shape_functions

pytestmark = pytest.mark.realdata

def need(rel):
    root = real_root()
    path = root / rel if root is not None else None
    if path is None or not path.exists():
        pytest.skip(f"real data not available: {path}")
    return path


@pytest.mark.parametrize("image,number", [("Image1", 1), ("Image53", 53)])
def test_published_shape_functions_are_reproduced_cell_by_cell(image, number):
    """exp_N.dat: centre of mass, then Re and Im of γ_p for p = 2 ... 6, one row per published
    polygon (the vertex mean is their centre of mass)."""
    cells = json.loads(need(f"armengol2023_mdck/derived/{image}_Polygon.json").read_text())["cells"]
    dat = np.loadtxt(need(f"armengol2023_mdck/data/dat/exp_{number}.dat"))
    assert len(dat) == len(cells)
    net = Network.from_polygons([np.asarray(c["vertices"], float) - 1.0 for c in cells], tol=1e-6)
    for j, p in enumerate(range(2, 7)):
        ours = shape_functions(net, p)
        np.testing.assert_allclose(ours.real, dat[:, 2 + 2 * j], atol=1e-9)
        np.testing.assert_allclose(ours.imag, dat[:, 3 + 2 * j], atol=1e-9)
