"""The fitted inference model: observables -> e, p0, p0_eff, phase, with 90 % intervals.

A model is always refitted from a library table (nothing is unpickled); what takes time to
compute -- the conformal calibration of the intervals, which needs cross-validated
predictions -- is a handful of numbers that the model card stores and :func:`fit_model`
accepts back.

The pieces, in the order the data flows:

1. **Features.** Dimensionless, scale-free observables only (:func:`select_features`): the mean,
   variance and quantiles of the shape index, the full side-number distribution P(n), Δ_CVT and
   its quantiles, E_q and its steepness, area dispersion, neighbour correlations. Anything that
   carries a length (mean area in pixels) is excluded, because an image's pixel size is unknown.
2. **Standardisation.** Centre by the library median and scale by the library standard deviation
   (:class:`Standardizer`); constant or non-finite columns are dropped.
3. **Regressors.** One per target (``e``, ``p0``, ``p0_eff``); ``method`` picks distance-weighted
   k nearest neighbours (``"knn"``), histogram gradient boosting (``"gbr"``) or extremely randomised
   trees (``"trees"``). The benchmark ``benchmarks/accuracy_vs_cost.py`` chooses among them.
4. **Intervals.** Normalised split-conformal: the score ``|y - ŷ| / σ(x)``, where ``σ(x)`` is the
   spread of the target over the ``k`` nearest library tissues in feature space, is calibrated on
   out-of-fold predictions (grouped by seed) and its 90 % quantile scales every interval. Where the
   observables do not determine a quantity (``e`` in a stretched solid) the neighbours disagree,
   ``σ`` is large and the interval says so.
5. **Phase.** ``p_solid`` is a classifier's probability that ``p0_eff < 3.81``.
6. **Domain.** :meth:`FittedModel.domain` flags observables far from the library.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
import pandas as pd

from cvtinfer.errors import LibraryError

__all__ = [
    "P_RIGIDITY",
    "TARGETS",
    "METHODS",
    "select_features",
    "Standardizer",
    "FittedModel",
    "fit_model",
    "cross_validate",
    "calibrate_intervals",
    "feature_weights",
    "summarize_errors",
]

#: Rigidity transition of the vertex model: solid when p0_eff < P_RIGIDITY.
P_RIGIDITY = 3.81
#: Quantities inferred, in this order.
TARGETS = ("e", "p0", "p0_eff")
#: Regression methods :func:`fit_model` offers.
METHODS = ("knn", "gbr", "trees")
#: Nominal coverage of the intervals.
COVERAGE = 0.90

# Scale-free observables, in order of preference; any column of the table whose name is here
# (or matches a prefix below) is a candidate feature.
_FEATURES = (
    "mean_p", "var_p", "p6", "delta_cvt", "eq", "area_cv", "mean_n", "mu2", "frac_4fold", "eq_steepness",
    "eq_voronoi", "p_nn_corr", "n_nn_corr", "aw_a",
)
_FEATURE_PREFIXES = ("pn_", "p_q", "dcvt_q", "corr_", "nn_", "neighbour_", "neighbor_")
# Never features: bookkeeping, truth, and anything carrying a length.
_NOT_FEATURES = {
    "n_cells", "n_border", "n_cells_sim", "p0", "e", "e_eff", "p0_eff", "seed", "sim_seed",
    "mean_area", "median_area", "area_mean", "cell_diameter_px", "snr", "blur_px", "view",
}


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
    chosen += sorted(
        (c for c in cols if c.startswith(_FEATURE_PREFIXES) and c not in chosen and c not in _NOT_FEATURES),
        key=_natural_key,
    )
    if table is not None:
        keep = []
        for c in chosen:
            v = pd.to_numeric(table[c], errors="coerce").to_numpy(dtype=float)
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


def _neighbours(Zlib: np.ndarray, Z: np.ndarray, k: int, *, exclude_self: bool = False):
    """Indices (N, k) and distances of the k nearest library rows to each row of Z."""
    dist, idx = _Index(Zlib, k + int(exclude_self)).query(Z)
    if exclude_self:
        dist, idx = dist[:, 1:], idx[:, 1:]
    return dist, idx


def _weighted_spread(values: np.ndarray, idx: np.ndarray, dist: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverse-distance weighted mean and standard deviation of ``values[idx]`` per row."""
    w = 1.0 / (dist + 1e-3)
    w /= w.sum(axis=1, keepdims=True)
    v = values[idx]
    mean = (w * v).sum(axis=1)
    var = (w * (v - mean[:, None]) ** 2).sum(axis=1)
    return mean, np.sqrt(var)


def _make_regressor(method: str, seed: int):
    if method == "gbr":
        from sklearn.ensemble import HistGradientBoostingRegressor

        return HistGradientBoostingRegressor(max_iter=300, learning_rate=0.06, max_leaf_nodes=15,
                                             min_samples_leaf=8, l2_regularization=1e-3, random_state=seed)
    if method == "trees":
        from sklearn.ensemble import ExtraTreesRegressor

        return ExtraTreesRegressor(n_estimators=150, min_samples_leaf=2, max_features=0.5, n_jobs=1,
                                   random_state=seed)
    raise LibraryError(f"unknown inference method {method!r}; expected one of {', '.join(METHODS)}")


def _make_classifier(method: str, seed: int):
    if method == "gbr":
        from sklearn.ensemble import HistGradientBoostingClassifier

        return HistGradientBoostingClassifier(max_iter=200, learning_rate=0.06, max_leaf_nodes=15,
                                              min_samples_leaf=8, random_state=seed)
    from sklearn.ensemble import ExtraTreesClassifier

    return ExtraTreesClassifier(n_estimators=150, min_samples_leaf=2, max_features=0.5, n_jobs=1,
                                random_state=seed)


@dataclass(frozen=True)
class FittedModel:
    """A model fitted on a library table; built once by :func:`fit_model`, never changed after.

    Attributes
    ----------
    features : list of str
        Feature columns, in order (the last may be ``"e_known"`` for a model conditioned on e).
    method : str
        Regression method.
    k : int
        Neighbours used for the kNN regressor and for the interval normaliser.
    standardizer : Standardizer
    Z : (N, F) ndarray
        The library's standardised features.
    Y : dict of target -> (N,) ndarray
    solid : (N,) ndarray of float
        1 where the library tissue is solid (``p0_eff < P_RIGIDITY``).
    ranges : dict
        ``{target: (min, max)}`` over the library; intervals are clipped to them.
    calibration : dict
        ``{"q": {target: float}, "sigma_floor": {target: float}, "distance_q99": float}``: the
        conformal quantiles, the normaliser floors and the 99th percentile of the library's
        leave-one-out nearest-neighbour distance (JSON-serialisable; stored in model cards).
    feature_ranges : dict
        ``{feature: (min, max)}`` over the library.
    weights : dict of target -> (F,) ndarray
        Feature weights of each target's neighbour metric (empty: the plain metric).
    regressors : dict of target -> TreeEnsemble
        Point regressors (empty for ``method="knn"``).
    classifier : TreeEnsemble or None
        P(solid) (None for ``method="knn"`` or a library on one side of the transition).
    """

    features: list[str]
    method: str
    k: int
    standardizer: Standardizer
    Z: np.ndarray
    Y: dict[str, np.ndarray]
    solid: np.ndarray
    ranges: dict[str, tuple[float, float]]
    calibration: dict[str, Any]
    feature_ranges: dict[str, tuple[float, float]]
    weights: dict[str, np.ndarray] = field(default_factory=dict)
    regressors: dict[str, Any] = field(default_factory=dict)
    classifier: Any = None
    _index: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)  # k-d trees, built lazily

    def _nn(self, key: str, Z: np.ndarray):
        """Neighbours of standardised rows ``Z`` in the metric of ``key`` (a target, or "plain")."""
        w = self.weights.get(key) if key != "plain" else None
        if key not in self._index:
            self._index[key] = _Index(self.Z if w is None else self.Z * w, self.k)
        return self._index[key].query(Z if w is None else Z * w)

    def trees(self) -> dict[str, Any]:
        """The fitted tree ensembles by name (``"e"``, ``"p0"``, ``"p0_eff"``, ``"solid"``)."""
        out = dict(self.regressors)
        if self.classifier is not None:
            out["solid"] = self.classifier
        return out

    # -- prediction -------------------------------------------------------------------------
    def _matrix(self, rows: pd.DataFrame | Mapping[str, Any]) -> np.ndarray:
        if isinstance(rows, Mapping):
            rows = pd.DataFrame([dict(rows)])
        X = np.empty((len(rows), len(self.features)))
        for j, f in enumerate(self.features):
            X[:, j] = pd.to_numeric(rows[f], errors="coerce") if f in rows else np.nan
        return X

    def predict_points(self, rows: pd.DataFrame | Mapping[str, Any]) -> dict[str, np.ndarray]:
        """Point predictions, normalisers and p_solid for every row (arrays of length N)."""
        Z = self.standardizer.transform(self._matrix(rows))
        dist, idx = self._nn("plain", Z)
        out: dict[str, np.ndarray] = {"nn_distance": dist[:, 0]}
        for t in TARGETS:
            if t in self.weights:
                dist, idx = self._nn(t, Z)
            mean, sd = _weighted_spread(self.Y[t], idx, dist)
            point = mean if self.method == "knn" else self.regressors[t].predict(Z)
            out[t] = point
            out[f"{t}_sigma"] = sd
        if self.method == "knn" or self.classifier is None:
            dist, idx = self._nn("p0_eff" if "p0_eff" in self.weights else "plain", Z)
            w = 1.0 / (dist + 1e-3)
            out["p_solid"] = (w * self.solid[idx]).sum(axis=1) / w.sum(axis=1)
        else:
            out["p_solid"] = self.classifier.predict(Z)
        return out

    def predict(self, rows: pd.DataFrame | Mapping[str, Any]) -> pd.DataFrame:
        """Predictions with 90 % intervals and phase, one row per input row.

        Returns
        -------
        pandas.DataFrame
            Columns ``<t>``, ``<t>_low``, ``<t>_high`` for t in e, p0, p0_eff, and ``p_solid``,
            ``phase``, ``nn_distance``.
        """
        pts = self.predict_points(rows)
        df = pd.DataFrame({"nn_distance": pts["nn_distance"], "p_solid": pts["p_solid"]})
        q = self.calibration.get("q", {})
        floor = self.calibration.get("sigma_floor", {})
        for t in TARGETS:
            lo_r, hi_r = self.ranges[t]
            half = q.get(t, 1.645) * (pts[f"{t}_sigma"] + floor.get(t, 0.0))
            df[t] = np.clip(pts[t], lo_r, hi_r)
            df[f"{t}_low"] = np.clip(pts[t] - half, lo_r, hi_r)
            df[f"{t}_high"] = np.clip(pts[t] + half, lo_r, hi_r)
        df["phase"] = np.where(df["p_solid"] >= 0.5, "solid", "fluid")
        return df

    # -- domain -----------------------------------------------------------------------------
    def domain(self, row: Mapping[str, Any], *, nn_distance: float | None = None) -> tuple[bool, str | None]:
        """Whether one observation lies within the library, and if not, why.

        Out of distribution when a feature is missing or not finite, lies outside the library's
        range widened by a quarter of that range on each side, or when the distance to the
        nearest library tissue exceeds twice the library's own 99th-percentile nearest-neighbour
        distance.
        """
        reasons = []
        for f in self.features:
            if f == "e_known":
                continue
            v = row.get(f)
            v = float(v) if v is not None else math.nan
            if not math.isfinite(v):
                reasons.append(f"{f} is missing")
                continue
            lo, hi = self.feature_ranges[f]
            pad = 0.25 * (hi - lo)
            if v < lo - pad or v > hi + pad:
                reasons.append(f"{f} = {v:.4g} outside the library's range [{lo:.4g}, {hi:.4g}]")
        limit = self.calibration.get("distance_q99")
        if nn_distance is not None and limit and nn_distance > 2.0 * limit:
            reasons.append(
                f"observables are {nn_distance:.2f} standardised units from the nearest library tissue "
                f"(library tissues are within {limit:.2f} of each other)"
            )
        return (not reasons), ("; ".join(reasons[:4]) if reasons else None)


def _table_matrix(table: pd.DataFrame, features: Sequence[str]) -> np.ndarray:
    return np.column_stack([pd.to_numeric(table[f], errors="coerce").to_numpy(float) for f in features])


def fit_model(
    table: pd.DataFrame,
    *,
    method: str = "knn",
    features: Sequence[str] | None = None,
    k: int = 10,
    calibration: Mapping[str, Any] | None = None,
    condition_on_e: bool = False,
    seed: int = 0,
    weights: Mapping[str, Sequence[float]] | None | bool = None,
    trees: Mapping[str, Any] | None = None,
) -> FittedModel:
    """Fit the inference model on a library table.

    Parameters
    ----------
    table : pandas.DataFrame
        One row per measured tissue, with columns ``e``, ``p0``, ``p0_eff``, ``seed`` and the
        observables.
    method : {"knn", "gbr", "trees"}
        Regressor for the point predictions.
    features : sequence of str, optional
        Feature columns; default :func:`select_features` on the table.
    k : int
        Neighbours for the kNN regressor and the interval normaliser.
    calibration : mapping, optional
        Conformal calibration from a model card; if absent it is computed here by grouped
        cross-validation (slower: one refit per fold).
    condition_on_e : bool
        Add the true ``e`` as a feature (column ``e_known``): the model used when a reference area
        pins the stretch.
    seed : int
        Random state of the tree ensembles.
    weights : mapping or bool, optional
        Per-target feature weights of the neighbour metric (``{target: [w_1 ... w_F]}``, e.g.
        from a model card). ``None`` computes them (:func:`feature_weights`); ``False`` uses
        the plain standardised metric.
    trees : mapping of name -> TreeEnsemble, optional
        Already fitted regressors (``"e"``, ``"p0"``, ``"p0_eff"``) and classifier (``"solid"``),
        e.g. read back from a library's stored model file: nothing is fitted then.

    Returns
    -------
    FittedModel

    Raises
    ------
    LibraryError
        If the table lacks targets, has too few rows or no usable features.
    """
    missing = [c for c in (*TARGETS, "seed") if c not in table]
    if missing:
        raise LibraryError(f"library table lacks column(s) {', '.join(missing)}")
    table = table.reset_index(drop=True)
    if condition_on_e:
        table = table.assign(e_known=table["e"].to_numpy(float))
    if features is None:
        features = select_features(table.columns, table=table)
        if condition_on_e:
            features = [*features, "e_known"]
    features = list(features)
    if not features:
        raise LibraryError("library table has no usable observable columns")
    if len(table) < max(2 * k, 20):
        raise LibraryError(f"library has {len(table)} rows; need at least {max(2 * k, 20)} to fit a model")
    X = _table_matrix(table, features)
    std = Standardizer.fit(X)
    Z = std.transform(X)
    if condition_on_e:
        # The known stretch must dominate the neighbour search: weight it like five features.
        j = features.index("e_known")
        Z[:, j] *= 5.0
        std = Standardizer(center=std.center, scale=std.scale.copy())
        std.scale[j] /= 5.0
    Y = {t: table[t].to_numpy(float) for t in TARGETS}
    solid = Y["p0_eff"] < P_RIGIDITY
    if method not in METHODS:
        raise LibraryError(f"unknown inference method {method!r}; expected one of {', '.join(METHODS)}")
    if weights is None:
        weights = feature_weights(Z, Y, seed=seed)
    weights = {t: np.asarray(w, dtype=float) for t, w in (weights or {}).items()}
    if any(w.shape != (len(features),) for w in weights.values()):
        raise LibraryError(f"feature weights must have one entry per feature ({len(features)})")
    if method == "knn":
        regressors, classifier = {}, None
    elif trees is not None:
        regressors = {t: trees[t] for t in TARGETS}
        classifier = trees.get("solid")
        if any(tr.n_features != len(features) for tr in trees.values()):
            raise LibraryError(f"stored trees expect another number of features than {len(features)}")
    else:
        regressors, classifier = _fit_trees(Z, Y, solid, method=method, seed=seed)
    if calibration is None:
        calibration = calibrate_intervals(table, method=method, features=features, k=k,
                                          condition_on_e=condition_on_e, seed=seed)
    return FittedModel(
        features=features, method=method, k=int(k), standardizer=std, Z=Z, Y=Y, solid=solid.astype(float),
        ranges={t: (float(Y[t].min()), float(Y[t].max())) for t in TARGETS},
        calibration=dict(calibration),
        feature_ranges={f: (float(np.nanmin(X[:, j])), float(np.nanmax(X[:, j]))) for j, f in enumerate(features)},
        weights=weights, regressors=regressors, classifier=classifier,
    )


def _fit_trees(Z: np.ndarray, Y: Mapping[str, np.ndarray], solid: np.ndarray, *, method: str, seed: int):
    """Fit the point regressors and the phase classifier, exported as :class:`TreeEnsemble`.

    The fit runs with one native thread: scikit-learn's OpenMP pool spin-waits when other
    processes share the cores (a fit took 24-239 s instead of 1.3 s with one other busy process).
    """
    from threadpoolctl import threadpool_limits

    from cvtinfer.inference.trees import export_estimator

    with threadpool_limits(limits=1):
        regressors = {t: export_estimator(_make_regressor(method, seed).fit(Z, Y[t])) for t in TARGETS}
        classifier = None
        if 0 < solid.sum() < len(solid):
            classifier = export_estimator(_make_classifier(method, seed).fit(Z, solid))
    return regressors, classifier


def feature_weights(Z: np.ndarray, Y: Mapping[str, np.ndarray], *, seed: int = 0) -> dict[str, list[float]]:
    """Per-target weights of the neighbour metric from extremely randomised trees' importances.

    ``w_j = sqrt(F * importance_j)``, so that equally important features all weigh 1 and a feature
    that does not help predict the target drops out of that target's neighbour search.

    Parameters
    ----------
    Z : (N, F) ndarray
        Standardised features.
    Y : mapping of target -> (N,) ndarray

    Returns
    -------
    dict of target -> list of float (JSON-serialisable)
    """
    from sklearn.ensemble import ExtraTreesRegressor

    out = {}
    F = Z.shape[1]
    for t in TARGETS:
        et = ExtraTreesRegressor(n_estimators=25, min_samples_leaf=5, max_features=0.5, n_jobs=1,
                                 random_state=seed).fit(Z, Y[t])
        imp = np.clip(et.feature_importances_, 0.0, None)
        imp = imp / imp.sum() if imp.sum() > 0 else np.full(F, 1.0 / F)
        out[t] = np.sqrt(F * imp).round(6).tolist()
    return out


def _groups(table: pd.DataFrame) -> np.ndarray:
    return table["seed"].to_numpy()


def cross_validate(
    table: pd.DataFrame,
    *,
    method: str = "knn",
    features: Sequence[str] | None = None,
    k: int = 10,
    condition_on_e: bool = False,
    n_folds: int = 4,
    seed: int = 0,
    calibration: Mapping[str, Any] | None = None,
) -> pd.DataFrame:
    """Out-of-fold predictions, grouped by seed (every view of a tissue stays in one fold).

    Returns
    -------
    pandas.DataFrame
        The table's truth columns (``p0``, ``e``, ``p0_eff``, ``seed``) and, per target, the
        out-of-fold point ``<t>_pred`` and normaliser ``<t>_sigma``; also ``p_solid`` and, when
        ``calibration`` is given, interval columns ``<t>_low``/``<t>_high``.
    """
    from sklearn.model_selection import GroupKFold

    table = table.reset_index(drop=True)
    groups = _groups(table)
    n_groups = len(np.unique(groups))
    if n_groups < 2:
        raise LibraryError("cross-validation grouped by seed needs at least two seeds")
    folds = GroupKFold(n_splits=min(n_folds, n_groups))
    out = table[[c for c in ("p0", "e", "p0_eff", "seed", "view") if c in table]].copy()
    dummy = {"q": {t: 1.0 for t in TARGETS}, "sigma_floor": {t: 0.0 for t in TARGETS}}
    cols: dict[str, np.ndarray] = {}
    for train, test in folds.split(table, groups=groups):
        m = fit_model(table.iloc[train], method=method, features=features, k=k,
                      calibration=calibration or dummy, condition_on_e=condition_on_e, seed=seed)
        test_rows = table.iloc[test]
        if condition_on_e:
            test_rows = test_rows.assign(e_known=test_rows["e"].to_numpy(float))
        pts = m.predict_points(test_rows)
        pred = m.predict(test_rows) if calibration is not None else None
        for name, v in pts.items():
            cols.setdefault(name, np.full(len(table), np.nan))[test] = v
        if pred is not None:
            for t in TARGETS:
                for s in ("low", "high"):
                    cols.setdefault(f"{t}_{s}", np.full(len(table), np.nan))[test] = pred[f"{t}_{s}"]
    for t in TARGETS:
        out[f"{t}_pred"] = cols[t]
        out[f"{t}_sigma"] = cols[f"{t}_sigma"]
        if f"{t}_low" in cols:
            out[f"{t}_low"] = cols[f"{t}_low"]
            out[f"{t}_high"] = cols[f"{t}_high"]
    out["p_solid"] = cols["p_solid"]
    out["nn_distance"] = cols["nn_distance"]
    return out


def calibrate_intervals(
    table: pd.DataFrame,
    *,
    method: str = "knn",
    features: Sequence[str] | None = None,
    k: int = 10,
    condition_on_e: bool = False,
    seed: int = 0,
) -> dict[str, Any]:
    """Conformal calibration of the 90 % intervals from grouped out-of-fold predictions.

    Returns
    -------
    dict
        ``{"q": {t: ...}, "sigma_floor": {t: ...}, "distance_q99": ...}`` (JSON-serialisable).
    """
    oof = cross_validate(table, method=method, features=features, k=k, condition_on_e=condition_on_e, seed=seed)
    q, floor = {}, {}
    for t in TARGETS:
        resid = np.abs(oof[t] - oof[f"{t}_pred"]).to_numpy()
        sigma = oof[f"{t}_sigma"].to_numpy()
        span = float(np.ptp(table[t].to_numpy(float))) or 1.0
        floor[t] = max(float(np.median(sigma)) * 0.1, 1e-3 * span)
        score = resid / (sigma + floor[t])
        n = np.isfinite(score).sum()
        level = min(1.0, math.ceil((n + 1) * COVERAGE) / max(n, 1))
        q[t] = float(np.quantile(score[np.isfinite(score)], level))
    # nearest-neighbour distances inside the library, leaving each tissue's own seed out
    if features is None:
        features = select_features(table.columns, table=table)
    feats = [f for f in features if f != "e_known"]
    X = _table_matrix(table.reset_index(drop=True), feats)
    Z = Standardizer.fit(X).transform(X)
    dist, _ = _neighbours(Z, Z, 1, exclude_self=True)
    return {"q": q, "sigma_floor": floor, "distance_q99": float(np.quantile(dist[:, 0], 0.99))}


def summarize_errors(pred: pd.DataFrame, *, truth: pd.DataFrame | None = None) -> pd.DataFrame:
    """MAE, phase accuracy and interval coverage, overall and for solid/fluid separately.

    Parameters
    ----------
    pred : pandas.DataFrame
        Predictions with columns ``<t>_pred`` (or ``<t>``), optionally ``<t>_low``/``<t>_high``,
        and ``p_solid``; truth columns ``e``, ``p0``, ``p0_eff`` unless ``truth`` is given.
    truth : pandas.DataFrame, optional
        Truth columns, row-aligned with ``pred``.

    Returns
    -------
    pandas.DataFrame
        Index ``all``, ``solid``, ``fluid`` (true phase); columns ``n``, ``mae_<t>``,
        ``cover_<t>``, ``phase_acc``.
    """
    truth = pred if truth is None else truth.reset_index(drop=True)
    pred = pred.reset_index(drop=True)
    true_solid = truth["p0_eff"].to_numpy(float) < P_RIGIDITY
    rows = {}
    for name, mask in (("all", np.ones_like(true_solid)), ("solid", true_solid), ("fluid", ~true_solid)):
        r: dict[str, float] = {"n": int(mask.sum())}
        for t in TARGETS:
            col = f"{t}_pred" if f"{t}_pred" in pred else t
            err = np.abs(pred[col].to_numpy(float) - truth[t].to_numpy(float))[mask]
            r[f"mae_{t}"] = float(err.mean()) if mask.any() else math.nan
            if f"{t}_low" in pred:
                y = truth[t].to_numpy(float)[mask]
                lo = pred[f"{t}_low"].to_numpy(float)[mask] - 1e-9
                hi = pred[f"{t}_high"].to_numpy(float)[mask] + 1e-9
                r[f"cover_{t}"] = float(((y >= lo) & (y <= hi)).mean()) if mask.any() else math.nan
                r[f"width_{t}"] = float((hi - lo).mean()) if mask.any() else math.nan
        ps = pred["p_solid"].to_numpy(float)[mask]
        r["phase_acc"] = float(((ps >= 0.5) == true_solid[mask]).mean()) if mask.any() else math.nan
        rows[name] = r
    return pd.DataFrame.from_dict(rows, orient="index")
