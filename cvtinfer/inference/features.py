"""Which observables the inference uses, and their standardisation.

Features are dimensionless, scale-free observables only: the mean, variance and quantiles of the
shape index, the full side-number distribution P(n), Δ_CVT and its quantiles, E_q and its
steepness, area dispersion, neighbour correlations, how cell size goes with side number and
shape (Lewis's law and its kin: ``area_n_corr``, ``lewis_slope``, ``area_excess_corr``); and how
many cells the statistics rest on (``cells_in_view``, log of the count capped at
:data:`CELLS_CAP`), which tells the model how much sampling noise to expect. Anything that carries a length (a mean area in pixels) or describes how
the tissue was made or imaged (truth, nuisance, microscope settings) is excluded, because an
image does not know it. ``angle_dev`` (junction angles) is measured but not a feature: it reads
junction-tension fluctuations as much as stretch (``benchmarks/feature_ablation.py``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable

import numpy as np
import pandas as pd

__all__ = ["select_features", "Standardizer", "NOT_FEATURES", "table_matrix"]

# Scale-free observables, in order of preference; any column of the table whose name is here
# (or matches a prefix below) is a candidate feature.
_FEATURES = (
    "mean_p", "var_p", "p6", "delta_cvt", "eq", "area_cv", "mean_n", "mu2", "frac_4fold", "eq_steepness",
    "eq_voronoi", "p_nn_corr", "n_nn_corr", "aw_a", "area_n_corr", "lewis_slope", "area_excess_corr", "log_area_skew", "log_area_kurt", "log_area_moors",
    "elong_mean", "elong_order",
)
_FEATURE_PREFIXES = ("pn_", "p_q", "dcvt_q", "corr_", "nn_", "neighbour_", "neighbor_")
# Never features: bookkeeping, truth, and anything carrying a length.
NOT_FEATURES = {
    "n_cells", "n_border", "n_cells_sim", "p0", "e", "e_eff", "p0_eff", "seed", "sim_seed",
    "mean_area", "median_area", "area_mean", "cell_diameter_px", "snr", "blur_px", "view",
    # nuisance of the library's tissues and of its microscope views
    "start", "prep", "prep_temperature", "motility_v0", "prep_scale", "sigma_area", "sigma_p0", "tension_sigma",
    "junction_width_px", "illumination", "background", "intensity_cv", "noise", "junction_curvature",
    "junction_texture", "vertex_brightness", "cytoplasm", "nuclei", "psf_anisotropy", "psf_angle_deg",
    "elong_axis_deg",  # a direction, not a shape
    "input", "field", "world",  # how the row was made and measured
    "shear_modulus", "shear_modulus_unstretched", "shear_modulus_rel", "t1_rate",  # mechanics, not geometry
}


#: Cells in view saturate here: a library image of a full 256-cell tissue shows ~210; a larger
#: field measures better than any library image, which ``cells_in_view`` must not call unusual.
CELLS_CAP = 200.0
#: Features computed from other columns: name -> (source column, function).
DERIVED = {"cells_in_view": ("n_cells", lambda n: np.log(np.clip(n, 1.0, CELLS_CAP)))}


def select_features(columns: Iterable[str], *, table: pd.DataFrame | None = None) -> list[str]:
    """Pick the scale-free observable columns used as features.

    Parameters
    ----------
    columns : iterable of str
        Candidate column names (e.g. a library table's columns).
    table : pandas.DataFrame, optional
        If given, drop columns that are constant or not finite everywhere in it.

    Returns
    -------
    list of str
        Feature names, in a stable order.

    Examples
    --------
    >>> select_features(["p0", "mean_p", "pn_5", "pn_6", "mean_area", "var_p"])
    ['mean_p', 'var_p', 'pn_5', 'pn_6']
    """
    cols = list(columns)
    chosen = [c for c in _FEATURES if c in cols]
    chosen += [name for name, (source, _) in DERIVED.items() if source in cols]
    chosen += sorted(
        (c for c in cols if c.startswith(_FEATURE_PREFIXES) and c not in chosen and c not in NOT_FEATURES),
        key=_natural_key,
    )
    if table is not None:
        keep = []
        for c in chosen:
            v = table_matrix(table, [c])[:, 0]
            if np.isfinite(v).mean() > 0.95 and np.nanstd(v) > 1e-12:
                keep.append(c)
        chosen = keep
    return chosen


def _natural_key(name: str) -> tuple:
    head, _, tail = name.rpartition("_")
    return (head, int(tail)) if tail.isdigit() else (name, -1)


@dataclass(frozen=True)
class Standardizer:
    """Centre on the median, scale by the standard deviation; NaN becomes the centre.

    Parameters
    ----------
    center, scale : (F,) ndarray of float
        Per-feature location and scale (``scale > 0``).
    """

    center: np.ndarray
    scale: np.ndarray

    @classmethod
    def fit(cls, X: np.ndarray) -> "Standardizer":
        """Fit on a (N, F) array (non-finite entries ignored)."""
        X = np.asarray(X, dtype=float)
        center = np.nanmedian(X, axis=0)
        scale = np.nanstd(X, axis=0)
        scale = np.where(np.isfinite(scale) & (scale > 1e-12), scale, 1.0)
        return cls(center=center, scale=scale)

    def transform(self, X: np.ndarray) -> np.ndarray:
        """Standardise a (N, F) array; non-finite entries map to 0 (the library median)."""
        Z = (np.asarray(X, dtype=float) - self.center) / self.scale
        return np.where(np.isfinite(Z), Z, 0.0)


class _Index:
    """Exact k-nearest-neighbour queries on a fixed set of rows (a k-d tree; milliseconds to build)."""

    def __init__(self, rows: np.ndarray, k: int):
        from scipy.spatial import cKDTree

        self.k = min(int(k), len(rows))
        self.tree = cKDTree(np.ascontiguousarray(rows, dtype=np.float64))

    def query(self, Z: np.ndarray, k: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Distances and indices, both (N, k), nearest first."""
        k = self.k if k is None else min(int(k), self.tree.n)
        dist, idx = self.tree.query(np.atleast_2d(Z), k=k)
        return dist.reshape(len(np.atleast_2d(Z)), k), idx.reshape(len(np.atleast_2d(Z)), k)


def table_matrix(table: pd.DataFrame, features: Iterable[str]) -> np.ndarray:
    """(N, F) float array of the feature columns (non-numeric entries become NaN; absent columns NaN)."""
    cols = []
    for f in features:
        if f in table:
            cols.append(pd.to_numeric(table[f], errors="coerce").to_numpy(float))
        elif f in DERIVED and DERIVED[f][0] in table:
            source, fn = DERIVED[f]
            cols.append(fn(pd.to_numeric(table[source], errors="coerce").to_numpy(float)))
        else:
            cols.append(np.full(len(table), np.nan))
    return np.column_stack(cols) if cols else np.empty((len(table), 0))
