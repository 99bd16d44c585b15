"""The quantizer energy E_q and the steepness of its landscape (the supplement's Fig. S2).

* :func:`quantizer_energy` — ``E_q = Σ_i ∫_{cell i} |x − x_i|² dx`` over the network's own
  cells about their centroids, exact polygon second moments, made dimensionless by ``N·Ā²``;
* :func:`voronoi_quantizer_energy` and :func:`eq_steepness` — the same energy for the
  Voronoi regions of a set of generators, and its mean fractional rise when every generator is
  displaced by Gaussian noise.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from cvtinfer.errors import InputError
from cvtinfer.geometry.voronoi import CentroidVoronoi, perturbed_polar, region_moments, voronoi_of_centroids

__all__ = ["EQ_SIGMA", "EQ_PAIRS", "auto_pairs", "cell_polar_moment", "quantizer_energy", "voronoi_quantizer_energy",
           "eq_steepness"]

EQ_SIGMA = 0.05
"""Default standard deviation of the centroid displacement in :func:`eq_steepness`, in units of √Ā."""
EQ_PAIRS = 4
"""Antithetic noise pairs (± the same displacement) that :func:`eq_steepness` draws for 256 regions."""


def auto_pairs(n_regions: int) -> int:
    """Antithetic pairs for ``n_regions`` regions: ``ceil(EQ_PAIRS · 256 / n)``, between 1 and 16."""
    return int(min(16, max(1, -(-EQ_PAIRS * 256 // max(n_regions, 1)))))


def cell_polar_moment(net: Any) -> np.ndarray:
    """``J_i = ∫_{cell i} |x − x_i|² dx`` about each cell's own centroid (exact, unwrapped).

    Parameters
    ----------
    net : cvtinfer.geometry.network.Network

    Returns
    -------
    (C,) ndarray
        NaN for zero-area cells; meaningless for self-intersecting cells (flag those first
        with :func:`cvtinfer.geometry.polygon.polygon_is_simple`).
    """
    from cvtinfer.geometry.polygon import polygon_moments, ring_coordinates

    return polygon_moments(ring_coordinates(net), np.asarray(net.cell_offsets))[2]


def quantizer_energy(net: Any, *, cells: Any = None, normalize: bool = True, polar: Any = None) -> float:
    """Quantizer energy of the network's own cells about their centroids.

    Parameters
    ----------
    net : cvtinfer.geometry.network.Network
    cells : (C,) array_like of bool, optional
        Cells to sum over (default all).
    normalize : bool, default True
        Divide by ``N·Ā²`` (N cells summed, Ā their mean area), which makes it dimensionless:
        a honeycomb gives ``5 / (18√3) = 0.16038``, a square lattice ``1/6``.
    polar : (C,) ndarray, optional
        Precomputed :func:`cell_polar_moment`.

    Returns
    -------
    float
        ``E_q = Σ_i ∫_{cell i} |x − x_i|² dx`` (or ``E_q / (N Ā²)``).
    """
    j = cell_polar_moment(net) if polar is None else np.asarray(polar)
    sel = np.ones(net.n_cells, bool) if cells is None else np.asarray(cells, bool)
    e = float(j[sel].sum())
    if not normalize:
        return e
    a = np.asarray(net.cell_area())[sel]
    return e / (a.size * a.mean() ** 2)


def voronoi_quantizer_energy(points: Any, *, box: Any = None, normalize: bool = True, which: Any = None) -> float:
    """Quantizer energy of the Voronoi regions of generators, about the generators.

    ``E^V(X) = Σ_i ∫_{V_i(X)} |x − x_i|² dx``: the CVT energy, whose local minima are the
    centroidal Voronoi tessellations.

    Parameters
    ----------
    points : (n, 2) array_like
    box : (2,) array_like, optional
        Periodic box; open diagrams sum only bounded regions.
    normalize : bool, default True
        Divide by ``N·Ā²`` over the regions summed.
    which : (n,) array_like of bool, optional
        Regions to sum (default: all bounded ones).

    Returns
    -------
    float
    """
    vor = voronoi_of_centroids(points, box=box)
    area, _, polar = vor.region_moments()
    sel = np.isfinite(polar) if which is None else np.asarray(which, bool) & np.isfinite(polar)
    e = float(polar[sel].sum())
    return e / (sel.sum() * area[sel].mean() ** 2) if normalize else e


def eq_steepness(
    points: Any,
    *,
    box: Any = None,
    which: Any = None,
    sigma: float = EQ_SIGMA,
    pairs: int | None = None,
    seed: int = 0,
    vor: CentroidVoronoi | None = None,
) -> tuple[float, float, float]:
    """Steepness of the Voronoi quantizer-energy landscape at the centroids (the supplement's Fig. S2).

    Every generator is displaced by Gaussian noise of standard deviation ``s = sigma·√Ā`` per
    coordinate, the Voronoi energy ``E^V`` is recomputed, and the result is the mean of
    ``ΔE / E_0`` over ``pairs`` antithetic pairs (the same displacement with both signs; that
    cancels the first-order term, pure noise when the generators are not exactly a CVT).

    Parameters
    ----------
    points : (n, 2) array_like
        Generators (cell centroids).
    box : (2,) array_like, optional
        Periodic box.
    which : (n,) array_like of bool, optional
        Regions whose energy is summed (e.g. the interior cells of an open network); every
        generator is displaced. A region unbounded in a sample is left out of that sample.
    sigma : float, default :data:`EQ_SIGMA`
        Noise in units of √Ā (Ā the mean Voronoi-region area over ``which``).
    pairs : int, optional
        Antithetic pairs (2·pairs Voronoi diagrams); 0 skips the Monte-Carlo estimate. By
        default :func:`auto_pairs` of the number of regions summed: enough for about
        ``2·EQ_PAIRS·256`` region samples, so a 256-cell tissue gets 4 pairs, a 10 000-cell
        image 1 (its relative sampling error is ≈ 1/√(2·pairs·N) either way).
    seed : int, default 0
        Seed of the ``numpy.random.Generator``: the same input gives the same value.
    vor : CentroidVoronoi, optional
        The diagram of ``points`` if already computed.

    Returns
    -------
    steepness : float
        ``mean(ΔE / E_0)`` (NaN when ``pairs`` is 0).
    curvature : float
        Its exact small-σ limit divided by σ²: ``Ā Σ_i tr H_ii / (2 E_0)``
        (:meth:`CentroidVoronoi.hessian_trace`), so ``steepness ≈ σ² · curvature``.
        Deterministic, and 2 for generators whose regions do not change with them.
    eq0 : float
        ``E_0 / (N·Ā²)``, the dimensionless Voronoi quantizer energy of the generators.
    """
    pts = np.asarray(points, dtype=np.float64)
    n = len(pts)
    vor = voronoi_of_centroids(pts, box=box) if vor is None else vor
    area0, _, polar0, bnd0 = region_moments(
        vor.tiled, vor.simplices, vor.circumcentres, n, vor.missing | vor.unbounded, edges=True
    )
    sel = np.isfinite(polar0) if which is None else np.asarray(which, bool) & np.isfinite(polar0)
    if not sel.any():
        raise InputError("eq_steepness: no bounded Voronoi region to sum")
    abar = area0[sel].mean()
    e0 = polar0[sel].sum()
    curvature = float(abar * (4.0 * area0[sel] - 2.0 * bnd0[sel]).sum() / (2.0 * e0))
    s = sigma * np.sqrt(abar)
    rng = np.random.default_rng(seed)
    fr = []
    if pairs is None:
        pairs = auto_pairs(int(sel.sum()))
    for _ in range(int(pairs)):
        xi = rng.standard_normal((n, 2)) * s
        for sign in (1.0, -1.0):
            pol = perturbed_polar(vor, sign * xi, need=sel)
            ok = sel & np.isfinite(pol)
            fr.append(pol[ok].sum() / polar0[ok].sum() - 1.0)
    steep = float(np.mean(fr)) if fr else float("nan")
    return steep, curvature, float(e0 / (sel.sum() * abar**2))
