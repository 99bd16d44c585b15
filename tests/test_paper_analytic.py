"""The supplement's analytic n-gon numbers, checked against exact polygon integrals.

``benchmarks/paper/analytic_ngon.py`` computes them; here every quantity it reports is
recomputed independently: the polar moment by a triangle-fan formula and by scipy quadrature
(not Green's theorem), the perimeter expansion by direct evaluation on shrinking
deformations.
"""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest
from scipy import integrate

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "paper" / "analytic_ngon.py"


@pytest.fixture(scope="module")
def ngon():
    spec = importlib.util.spec_from_file_location("analytic_ngon", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def fan_polar_moment(xy: np.ndarray, centre: np.ndarray) -> float:
    """∫|x - centre|^2 over a star-shaped polygon, as a fan of triangles (centre, a, b).

    For a triangle with one vertex at the origin, ∫|x|^2 dA = (A/6)(|a|^2 + |b|^2 + a·b).
    """
    total = 0.0
    for a, b in zip(xy - centre, np.roll(xy, -1, axis=0) - centre):
        area = 0.5 * (a[0] * b[1] - a[1] * b[0])
        total += area / 6.0 * (a @ a + b @ b + a @ b)
    return total


def quad_polar_moment(xy: np.ndarray) -> float:
    """∫|x|^2 over a polygon star-shaped about the origin, by scipy quadrature per triangle."""
    total = 0.0
    for a, b in zip(xy, np.roll(xy, -1, axis=0)):
        # x = u a + v b, 0 <= v <= 1 - u; Jacobian |a x b|
        jac = abs(a[0] * b[1] - a[1] * b[0])
        f = lambda v, u: float(np.sum((u * a + v * b) ** 2)) * jac  # noqa: E731
        val, err = integrate.dblquad(f, 0.0, 1.0, 0.0, lambda u: 1.0 - u, epsabs=1e-13, epsrel=1e-12)
        total += val
    return total


@pytest.mark.parametrize("n", [3, 4, 5, 6, 7, 9, 12])
def test_closed_form_matches_polygon_integrals(ngon, n):
    xy = ngon.regular_ngon(n, angle=0.37)
    area, centroid, polar = ngon.polygon_moments(xy)
    assert area == pytest.approx(1.0, rel=1e-13)
    np.testing.assert_allclose(centroid, 0.0, atol=1e-14)
    fan = fan_polar_moment(xy, np.zeros(2))
    quad = quad_polar_moment(xy)
    assert polar == pytest.approx(fan, rel=1e-12)
    assert polar == pytest.approx(quad, rel=1e-10)
    p0_sq = ngon.perimeter(xy) ** 2 / area
    assert fan / p0_sq == pytest.approx(ngon.m0_over_p0sq_exact(n), rel=1e-12)
    assert ngon.m0_over_p0sq_polygon(n) == pytest.approx(ngon.m0_over_p0sq_exact(n), rel=1e-12)


def test_hexagon_values_by_hand():
    # unit-area hexagon: side s with (3√3/2) s^2 = 1; polar moment (5√3/8) s^4; perimeter 6 s
    s = math.sqrt(2.0 / (3.0 * math.sqrt(3.0)))
    m0 = 5.0 * math.sqrt(3.0) / 8.0 * s ** 4
    p0_sq = 36.0 * s * s
    assert p0_sq == pytest.approx(8.0 * math.sqrt(3.0), rel=1e-14)   # p = 3.7224 squared
    assert m0 / p0_sq == pytest.approx(10.0 / 864.0, rel=1e-14)      # (1 + 3·3)/(24·36)


def test_printed_numbers_come_from_cot_squared_times_24(ngon):
    for n, printed in ngon.PRINTED.items():
        exact = ngon.m0_over_p0sq_polygon(n)
        # the numbers the supplement prints are 24 m0/p0^2 = (1/n^2)(1 + 3 cot^2(pi/n)), to 3 d.p.
        assert round(24.0 * exact, 3) == printed
        assert ngon.cot_squared_formula(n) == pytest.approx(24.0 * exact, rel=1e-12)
        # the formula as printed, (1/n^2)(1 + 3 cot(pi/n)), gives other numbers altogether
        assert abs(ngon.printed_formula(n) - printed) > 0.05
    # and the printed formula is not even proportional to the exact ratio
    ratio = [ngon.printed_formula(n) / ngon.m0_over_p0sq_exact(n) for n in (5, 6, 7)]
    assert max(ratio) / min(ratio) > 1.3


def test_within_three_percent_claim(ngon):
    hexagon = ngon.m0_over_p0sq_exact(6)
    pent, hept = ngon.m0_over_p0sq_exact(5) / hexagon, ngon.m0_over_p0sq_exact(7) / hexagon
    assert pent == pytest.approx(0.9624, abs=1e-4)     # -3.8 %: a little beyond "3 percent"
    assert hept == pytest.approx(1.0239, abs=1e-4)     # +2.4 %
    values = [ngon.m0_over_p0sq_exact(n) for n in (5, 6, 7)]
    assert (max(values) - min(values)) / np.mean(values) == pytest.approx(0.0619, abs=1e-3)


def random_area_preserving(rng) -> np.ndarray:
    d = rng.normal(size=(2, 2)) * 0.3 + np.eye(2)
    if np.linalg.det(d) < 0:
        d[:, 0] *= -1
    return d / math.sqrt(np.linalg.det(d))


@pytest.mark.parametrize("n", [3, 4, 5, 6, 7, 8])
def test_deformed_polar_moment_is_half_m0_times_frobenius_norm(ngon, n):
    rng = np.random.default_rng(n)
    xy = ngon.regular_ngon(n, angle=0.2)
    m0 = ngon.polygon_moments(xy)[2]
    for _ in range(5):
        d = random_area_preserving(rng)
        area, centroid, polar = ngon.polygon_moments(xy @ d.T)
        assert area == pytest.approx(1.0, rel=1e-12)
        assert polar == pytest.approx(fan_polar_moment(xy @ d.T, centroid), rel=1e-12)
        # exact for any linear map with det 1 (the n-gon's inertia tensor is isotropic):
        # I(D) = (m0/2) ||D||_F^2 -- the paper's "I ≈ m0 ||D||^2" up to the constant 1/2
        assert polar == pytest.approx(0.5 * m0 * np.sum(d * d), rel=1e-12)


def test_frobenius_expansion_of_the_supplement(ngon):
    # ||D||^2 - 2 = 4 Cxx^2 + Cxy^2 + O(M^3) = (5/2) M^2 (1 + 3/5 cos 2θ) + O(M^3)
    for theta in (0.0, 0.4, 1.3, 2.9):
        residuals = []
        for m in (1e-2, 5e-3, 2.5e-3):
            d = ngon.deformation(m, theta)
            exact = np.sum(d * d) - 2.0
            quadratic = 4 * (m * math.cos(theta)) ** 2 + (m * math.sin(theta)) ** 2
            assert quadratic == pytest.approx(2.5 * m * m * (1 + 0.6 * math.cos(2 * theta)), rel=1e-12)
            residuals.append(abs(exact - quadratic))
        if residuals[0] > 1e-12:        # cubic remainder: halving M divides it by ~8
            assert residuals[0] / residuals[1] == pytest.approx(8.0, rel=0.1)


@pytest.mark.parametrize("n", [3, 5, 6, 7, 8, 11])
@pytest.mark.parametrize("theta", [0.0, 0.7, math.pi / 2, 2.5])
def test_perimeter_expansion_15_over_32(ngon, n, theta):
    predicted = 15.0 / 32.0 * (1.0 + 0.6 * math.cos(2.0 * theta))
    for angle in (0.0, 0.41):
        xy = ngon.regular_ngon(n, angle=angle)
        p_reg = ngon.perimeter(xy)
        m = 1e-3
        p = ngon.perimeter(xy @ ngon.deformation(m, theta).T)
        # one-sided: (P - P_reg)/P_reg = c M^2 + O(M^3); the O(M) term vanishes
        assert (p - p_reg) / (p_reg * m * m) == pytest.approx(predicted, abs=5e-3)
        assert ngon.perimeter_coefficient(n, theta, angle=angle) == pytest.approx(predicted, abs=1e-5)


def test_square_breaks_the_perimeter_expansion(ngon):
    # for n = 4 the coefficient depends on the square's orientation (a 4th harmonic survives)
    c0 = ngon.perimeter_coefficient(4, 0.0, angle=0.0)
    c45 = ngon.perimeter_coefficient(4, 0.0, angle=math.pi / 4)
    assert abs(c0 - c45) > 0.1
    assert 15.0 / 32.0 * 1.6 == pytest.approx(0.75)
    assert c0 == pytest.approx(1.0, abs=1e-5)


def test_script_writes_its_table(ngon, tmp_path, capsys):
    assert ngon.main(["--out", str(tmp_path)]) == 0
    import csv
    with open(tmp_path / "analytic_ngon.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["n"]) for r in rows] == list(range(3, 13))
    six = rows[3]
    assert float(six["24_m0_over_p0sq"]) == pytest.approx(10.0 / 36.0, rel=1e-12)
    assert float(six["p0_regular"]) == pytest.approx(math.sqrt(8.0 * math.sqrt(3.0)), rel=1e-12)
    assert "wrote" in capsys.readouterr().out


def test_rejects_degenerate_polygon(ngon):
    with pytest.raises(ValueError, match="at least 3 sides"):
        ngon.regular_ngon(2)
