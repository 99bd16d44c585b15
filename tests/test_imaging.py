"""The imaging estimator (cvtinfer.front.imaging) against rendered images of known settings."""

import math

import numpy as np
import pytest

from cvtinfer.errors import InputError
from cvtinfer.front.imaging import IMAGING_KEYS, estimate_imaging
from cvtinfer.front.render import render_network, voronoi_network


@pytest.fixture(scope="module")
def tissue():
    return voronoi_network(150, seed=2, lloyd=15)


def test_estimates_the_basic_settings(tissue):
    r = render_network(tissue, cell_diameter_px=30, blur_px=1.5, junction_width_px=1.5, snr=8, background=0.2,
                       seed=3)
    est = estimate_imaging(r.image)
    assert list(est) == list(IMAGING_KEYS)
    assert est["cell_diameter_px"] == pytest.approx(30, rel=0.05)
    assert est["profile_sd_px"] == pytest.approx(math.sqrt(1.5**2 / 12 + 1.5**2), rel=0.15)
    assert est["snr"] == pytest.approx(8, rel=0.25)
    assert est["background"] == pytest.approx(0.2, abs=0.05)
    assert est["noise_ratio_peak"] == pytest.approx(1.0, abs=0.25)  # Gaussian noise
    assert est["junction_curvature"] < 0.02 and est["junction_texture"] < 0.08
    assert est["n_cells"] > 80


@pytest.mark.slow
@pytest.mark.parametrize("kw, key, lo, hi", [
    (dict(junction_curvature=0.08), "junction_curvature", 0.05, 0.11),
    (dict(junction_texture=0.3), "junction_texture", 0.2, 0.4),
    (dict(noise="poisson", background=0.1), "noise_ratio_peak", 2.3, 4.0),
    (dict(nuclei=0.2, cytoplasm=0.05), "nuclei", 0.14, 0.26),
    (dict(psf_anisotropy=0.6, psf_angle_deg=60.0), "psf_anisotropy", 0.3, 0.7),
    (dict(intensity_cv=0.5), "intensity_cv", 0.4, 0.6),
])
def test_estimates_the_nuisances(tissue, kw, key, lo, hi):
    r = render_network(tissue, cell_diameter_px=30, seed=3, **kw)
    est = estimate_imaging(r.image)
    assert lo <= est[key] <= hi, est
    if key == "psf_anisotropy":
        assert abs(est["psf_angle_deg"] - 60.0) < 10


@pytest.mark.parametrize("bad", [np.zeros((5, 5, 2)), np.ones((40, 40)), np.full((60, 60), np.nan)])
def test_refuses_what_it_cannot_measure(bad):
    with pytest.raises(InputError):
        estimate_imaging(bad)


def test_too_few_cells_is_an_error(tissue):
    r = render_network(tissue, cell_diameter_px=30, seed=3, window=(0, 0, 2.5, 2.5))
    with pytest.raises(InputError, match="complete cells"):
        estimate_imaging(r.image)
