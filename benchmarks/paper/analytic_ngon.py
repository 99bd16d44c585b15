"""The supplement's analytic numbers for regular n-gons, computed exactly.

The supplement states that regular n-gons of constant area satisfy
``m0/p0^2 ∝ (1/n^2)[1 + 3 cot(pi/n)]``, "which for n = 5-7 varies as 0.267, 0.278, 0.284
(within 3 percent)", where ``m0`` is the moment of inertia (second polar moment about the
centroid) of the undeformed regular n-gon and ``p0 = P/sqrt(A)`` its shape index.

This script computes ``m0/p0^2`` exactly (closed form, checked against the polygon integral
of the vertex coordinates), the printed formula, and the formula that does give the printed
numbers, ``(1/n^2)[1 + 3 cot^2(pi/n)] = 24 m0/p0^2`` (cot *squared*, and a factor 24 that a
proportionality hides). It also checks the two other analytic steps of the supplement that
feed the E_q ∝ E_VM argument, for an area-preserving affine map ``y = D x`` of a regular
n-gon:

* the polar moment of the deformed polygon is exactly ``(m0/2) ||D||_F^2`` (the paper writes
  ``I ≈ m0 ||D||^2``: the same up to the constant 1/2);
* the perimeter to second order is ``P_reg [1 + (15/32)(1 + 3/5 cos 2θ) M^2]`` with
  ``D_xx - 1 = M cos θ``, ``D_xy = M sin θ`` (true for every n except 4, whose square has a
  fourth harmonic that makes the coefficient depend on orientation).

Writes ``benchmarks/results/paper/analytic_ngon.csv`` and prints the table.

Run: ``python benchmarks/paper/analytic_ngon.py``
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parents[1] / "results" / "paper"

#: the numbers the supplement prints for n = 5, 6, 7
PRINTED = {5: 0.267, 6: 0.278, 7: 0.284}


def regular_ngon(n: int, area: float = 1.0, angle: float = 0.0) -> np.ndarray:
    """Vertices (n, 2) of a regular n-gon of the given area, centred at the origin, CCW.

    Parameters
    ----------
    n : int
        Number of sides, >= 3.
    area : float, default 1
        Polygon area.
    angle : float, default 0
        Rotation of the first vertex from the x axis, radians.

    Returns
    -------
    (n, 2) ndarray of float
    """
    if n < 3:
        raise ValueError(f"a polygon needs at least 3 sides, got n={n}")
    radius = math.sqrt(2.0 * area / (n * math.sin(2.0 * math.pi / n)))
    phi = angle + 2.0 * math.pi * np.arange(n) / n
    return radius * np.column_stack([np.cos(phi), np.sin(phi)])


def polygon_moments(xy: np.ndarray) -> tuple[float, np.ndarray, float]:
    """Exact area, centroid and polar second moment about the centroid of a simple polygon.

    Green's theorem on the vertex loop (the standard shoelace-type formulas).

    Parameters
    ----------
    xy : (n, 2) ndarray of float
        Vertices in counter-clockwise order.

    Returns
    -------
    area : float
    centroid : (2,) ndarray
    polar_moment : float
        ``∫ |x - centroid|^2 dA``.
    """
    x, y = xy[:, 0], xy[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    area = cross.sum() / 2.0
    cx = ((x + xn) * cross).sum() / (6.0 * area)
    cy = ((y + yn) * cross).sum() / (6.0 * area)
    ixx_origin = ((y * y + y * yn + yn * yn) * cross).sum() / 12.0   # ∫ y^2
    iyy_origin = ((x * x + x * xn + xn * xn) * cross).sum() / 12.0   # ∫ x^2
    polar = ixx_origin + iyy_origin - area * (cx * cx + cy * cy)
    return float(area), np.array([cx, cy]), float(polar)


def perimeter(xy: np.ndarray) -> float:
    """Perimeter of the closed vertex loop ``xy`` (n, 2)."""
    return float(np.linalg.norm(np.roll(xy, -1, axis=0) - xy, axis=1).sum())


def m0_over_p0sq_exact(n: int) -> float:
    """Closed form of ``m0 / p0^2`` for a regular n-gon: ``(1 + 3 cot^2(pi/n)) / (24 n^2)``.

    ``m0`` is the polar moment of the unit-area n-gon, ``p0 = P / sqrt(A)``; both sides are
    dimensionless (``m0 / A^2`` over ``P^2 / A``).
    """
    cot = 1.0 / math.tan(math.pi / n)
    return (1.0 + 3.0 * cot * cot) / (24.0 * n * n)


def m0_over_p0sq_polygon(n: int) -> float:
    """``m0 / p0^2`` from the exact polygon integral of a unit-area regular n-gon."""
    xy = regular_ngon(n)
    area, _, polar = polygon_moments(xy)
    return (polar / area ** 2) / (perimeter(xy) ** 2 / area)


def printed_formula(n: int) -> float:
    """The supplement's formula as printed: ``(1/n^2) [1 + 3 cot(pi/n)]``."""
    return (1.0 + 3.0 / math.tan(math.pi / n)) / (n * n)


def cot_squared_formula(n: int) -> float:
    """``(1/n^2) [1 + 3 cot^2(pi/n)]``, the formula that reproduces the printed numbers."""
    cot = 1.0 / math.tan(math.pi / n)
    return (1.0 + 3.0 * cot * cot) / (n * n)


def deformation(m: float, theta: float) -> np.ndarray:
    """The supplement's area-preserving map ``D = [[Dxx, 0], [Dxy, 1/Dxx]]``.

    ``Dxx - 1 = m cos(theta)``, ``Dxy = m sin(theta)``.
    """
    dxx = 1.0 + m * math.cos(theta)
    return np.array([[dxx, 0.0], [m * math.sin(theta), 1.0 / dxx]])


def perimeter_coefficient(n: int, theta: float, *, angle: float = 0.0, h: float = 1e-3) -> float:
    """``(P(D x) - P_reg) / (P_reg M^2)`` as ``M -> 0``, by a central second difference.

    The supplement's expansion predicts ``(15/32) (1 + (3/5) cos 2θ)``.
    """
    xy = regular_ngon(n, angle=angle)
    p_reg = perimeter(xy)
    p_plus = perimeter(xy @ deformation(h, theta).T)
    p_minus = perimeter(xy @ deformation(-h, theta).T)
    return (p_plus + p_minus - 2.0 * p_reg) / (2.0 * h * h * p_reg)


def table(ns=range(3, 13)) -> list[dict]:
    """One row per n: exact values, printed and corrected formulas, ratios to the hexagon."""
    hexagon = m0_over_p0sq_exact(6)
    rows = []
    for n in ns:
        exact = m0_over_p0sq_exact(n)
        rows.append({
            "n": n,
            "p0_regular": math.sqrt(4.0 * n * math.tan(math.pi / n)),
            "m0_over_p0sq_exact": exact,
            "m0_over_p0sq_polygon_integral": m0_over_p0sq_polygon(n),
            "24_m0_over_p0sq": 24.0 * exact,
            "cot_squared_formula": cot_squared_formula(n),
            "printed_formula": printed_formula(n),
            "printed_value": PRINTED.get(n, float("nan")),
            "ratio_to_hexagon": exact / hexagon,
            "perimeter_coeff_theta0": perimeter_coefficient(n, 0.0),
            "perimeter_coeff_theta_pi2": perimeter_coefficient(n, math.pi / 2),
        })
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="(no effect: this script is instant)")
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args(argv)
    rows = table()
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "analytic_ngon.csv"
    with open(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    print(f"{'n':>3} {'m0/p0^2':>10} {'24 m0/p0^2':>11} {'printed f.':>11} {'printed':>8} "
          f"{'/hexagon':>9} {'P coeff θ=0':>12} {'θ=π/2':>8}")
    for r in rows:
        print(f"{r['n']:>3} {r['m0_over_p0sq_exact']:>10.6f} {r['24_m0_over_p0sq']:>11.4f} "
              f"{r['printed_formula']:>11.4f} {r['printed_value']:>8.3f} {r['ratio_to_hexagon']:>9.4f} "
              f"{r['perimeter_coeff_theta0']:>12.5f} {r['perimeter_coeff_theta_pi2']:>8.5f}")
    five, seven = (m0_over_p0sq_exact(k) / m0_over_p0sq_exact(6) - 1 for k in (5, 7))
    print(f"n=5..7 relative to the hexagon: {100 * five:+.1f} % .. {100 * seven:+.1f} %; "
          f"supplement's perimeter coefficient (15/32)(1 ± 3/5) = {15 / 32 * 1.6:.5f}, {15 / 32 * 0.4:.5f}")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
