"""The fitted inference model: observables -> targets (e, p0, p0_eff, ...) and phase, with 90 % intervals.

The pieces, in the order the data flows:

1. **Features** (:mod:`cvtinfer.inference.features`): scale-free observables, standardised by the
   library's median and standard deviation.
2. **Regressors**, one per target (``e``, ``p0``, ``p0_eff`` by default; a library may add others,
   e.g. the variability ``sigma_area``, ``sigma_p0``): ``method`` picks distance-weighted k
   nearest neighbours (``"knn"``), histogram gradient boosting (``"gbr"``) or extremely randomised
   trees (``"trees"``). Fitted trees are exported to arrays (:mod:`cvtinfer.inference.trees`) and
   stored, so no process refits them.
3. **Intervals**: normalised split-conformal. The score ``|y - ŷ| / σ(x)``, where ``σ(x)`` is the
   spread of the target over the ``k`` nearest library tissues in an importance-weighted feature
   metric, is calibrated on out-of-fold predictions (:mod:`cvtinfer.inference.validation`) and its
   90 % quantile scales every interval. Where the observables do not determine a quantity the
   neighbours disagree, ``σ`` is large and the interval says so. The quantile is taken per
   *interval group* (:func:`interval_groups`: predicted phase × predicted cell-size spread; Mondrian
   conformal), so that coverage holds within each group, not only on average over the prior.
4. **Phase**: ``p_solid`` is a classifier's probability that the tissue is solid, by the library's
   *phase definition* (:data:`PHASE_DEFINITIONS`): rigid (shear modulus ``G >= 1e-4 K_A A0``) where
   the library measured G, else ``p0_eff < 3.81``. With a spread of p0 between cells the two differ:
   tissues with p0_eff above 3.81 stay rigid (``docs/rigidity.md``).
5. **Domain**: :meth:`FittedModel.domain` flags observables outside the library's ranges; the joint
   test of whether the library can reproduce an image at all is :mod:`cvtinfer.inference.adequacy`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np
import pandas as pd

from cvtinfer.errors import LibraryError
from cvtinfer.inference.features import Standardizer, select_features, table_matrix

__all__ = ["P_RIGIDITY", "G_SOLID", "PHASE_DEFINITIONS", "solid_labels", "interval_groups", "SPREAD_SPLIT",
           "MIN_GROUP", "TARGETS", "OPTIONAL_TARGETS", "METHODS",
           "COVERAGE", "FittedModel", "fit_model", "feature_weights", "UNCALIBRATED"]

#: Rigidity transition of the vertex model: solid when p0_eff < P_RIGIDITY.
P_RIGIDITY = 3.81
#: Shear modulus (units of K_A A0) at and above which a tissue counts as rigid (solid). Measured
#: moduli of fluid tissues are numerical zeros (1e-9 to 1e-5); 1e-4 and 1e-5 split the shipped
#: static library's tissues the same way but for one.
G_SOLID = 1e-4
#: What "solid" means, by a library's ``phase_by`` setting.
PHASE_DEFINITIONS = {
    "p0_eff": f"p0_eff < {P_RIGIDITY}",
    "shear_modulus": f"rigid: shear modulus G >= {G_SOLID:g} K_A A0",
}
#: Predicted cell-size spread (``sigma_area``) above which an answer is in the "spread" interval group.
SPREAD_SPLIT = 0.15
#: Fewest out-of-fold rows an interval group needs for its own conformal quantile (else the global one).
MIN_GROUP = 200
#: Quantities inferred by default, in this order.
TARGETS = ("e", "p0", "p0_eff")
#: Quantities a library adds when it varies or measured them (:func:`~cvtinfer.inference.finalize.default_targets`).
OPTIONAL_TARGETS = ("sigma_area", "sigma_p0", "shear_modulus")
#: Targets that are non-negative by definition: their intervals never reach below 0.
NONNEGATIVE_TARGETS = ("sigma_area", "sigma_p0", "shear_modulus")
#: Regression methods :func:`fit_model` offers.
METHODS = ("knn", "gbr", "trees")
#: Nominal coverage of the intervals.
COVERAGE = 0.90
#: Interval settings before conformal calibration (Gaussian-like: 1.645 normaliser widths).
UNCALIBRATED = {"q": {}, "sigma_floor": {}}


class _Index:
    """Exact k-nearest-neighbour queries on a fixed set of rows (a k-d tree; milliseconds to build)."""

    def __init__(self, rows: np.ndarray, k: int):
        from scipy.spatial import cKDTree

        self.k = min(int(k), len(rows))
        self.tree = cKDTree(np.ascontiguousarray(rows, dtype=np.float64))

    def query(self, Z: np.ndarray, k: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Distances and indices, both (N, k), nearest first."""
        Z = np.atleast_2d(Z)
        k = self.k if k is None else min(int(k), self.tree.n)
        dist, idx = self.tree.query(Z, k=k)
        return dist.reshape(len(Z), k), idx.reshape(len(Z), k)


def neighbours(Zlib: np.ndarray, Z: np.ndarray, k: int, *, exclude_self: bool = False):
    """Distances and indices (N, k) of the k nearest library rows to each row of Z."""
    dist, idx = _Index(Zlib, k + int(exclude_self)).query(Z)
    if exclude_self:
        dist, idx = dist[:, 1:], idx[:, 1:]
    return dist, idx


def _weighted_spread(values: np.ndarray, idx: np.ndarray, dist: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverse-distance weighted mean and standard deviation of ``values[idx]`` per row.

    Neighbours without a value (NaN: a target not measured for that tissue) do not count; a
    row none of whose neighbours has one gets NaN.
    """
    v = values[idx]
    have = np.isfinite(v)
    w = np.where(have, 1.0 / (dist + 1e-3), 0.0)
    total = w.sum(axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        w = w / total
        v = np.where(have, v, 0.0)
        mean = (w * v).sum(axis=1)
        var = (w * (v - mean[:, None]) ** 2).sum(axis=1)
    none = total[:, 0] == 0
    mean[none], var[none] = np.nan, np.nan
    return mean, np.sqrt(var)


def solid_labels(table: pd.DataFrame, phase_by: str = "p0_eff") -> np.ndarray:
    """1.0 where a library tissue is solid by definition ``phase_by``, 0.0 where fluid, NaN where unknown.

    Parameters
    ----------
    table : pandas.DataFrame
        Library rows with ``p0_eff`` (and ``shear_modulus`` for ``phase_by="shear_modulus"``; a
        tissue whose relaxation failed has none and is NaN here).
    phase_by : {"p0_eff", "shear_modulus"}
        The phase definition (:data:`PHASE_DEFINITIONS`).
    """
    if phase_by == "p0_eff":
        return (table["p0_eff"].to_numpy(float) < P_RIGIDITY).astype(float)
    if phase_by == "shear_modulus":
        if "shear_modulus" not in table:
            raise LibraryError("phase by shear modulus needs a library with a 'shear_modulus' column "
                               "(build it with calibrate --rigidity)")
        g = pd.to_numeric(table["shear_modulus"], errors="coerce").to_numpy(float)
        return np.where(np.isfinite(g), (g >= G_SOLID).astype(float), np.nan)
    raise LibraryError(f"unknown phase definition {phase_by!r}; expected one of {', '.join(PHASE_DEFINITIONS)}")


def interval_groups(p_solid: np.ndarray, sigma_area: np.ndarray | None = None) -> np.ndarray:
    """The interval group of each answer: ``"solid"``/``"fluid"`` by ``p_solid >= 0.5``, with
    ``"/spread"`` or ``"/uniform"`` by the predicted ``sigma_area`` against :data:`SPREAD_SPLIT`
    when the library infers it.

    Groups are functions of the observables only (through the model's own predictions), so an
    image's group is known at inference; each gets its own conformal quantile.
    """
    phase = np.where(np.asarray(p_solid, float) >= 0.5, "solid", "fluid").astype(object)
    if sigma_area is None:
        return phase
    spread = np.where(np.asarray(sigma_area, float) > SPREAD_SPLIT, "/spread", "/uniform")
    return phase + spread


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
    targets : tuple of str
        The quantities inferred.
    method : str
        Regression method.
    k : int
        Neighbours used for the kNN regressor and for the interval normaliser.
    standardizer : Standardizer
    Z : (N, F) ndarray
        The library's standardised features.
    Y : dict of target -> (N,) ndarray
    solid : (N,) ndarray of float
        1 where the library tissue is solid by ``phase_by``, 0 where fluid, NaN where unknown.
    ranges : dict
        ``{target: (min, max)}`` over the library; intervals are clipped to them.
    calibration : dict
        ``{"q": {target: float}, "q_group": {target: {group: float}}, "sigma_floor": {target: float},
        "distance_q99": float}``: the conformal quantiles (overall and per :func:`interval_groups`
        group), the normaliser floors and the 99th percentile of the library's
        leave-one-out nearest-neighbour distance (JSON-serialisable; stored in model cards).
    feature_ranges : dict
        ``{feature: (min, max)}`` over the library.
    weights : dict of target -> (F,) ndarray
        Feature weights of each target's neighbour metric (empty: the plain metric).
    regressors : dict of target -> TreeEnsemble
        Point regressors (empty for ``method="knn"``).
    classifier : TreeEnsemble or None
        P(solid) (None for ``method="knn"`` or a library on one side of the transition).
    phase_by : str
        The phase definition (a key of :data:`PHASE_DEFINITIONS`).
    """

    features: list[str]
    targets: tuple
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
    phase_by: str = "p0_eff"
    _index: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)  # k-d trees, built lazily

    def _nn(self, key: str, Z: np.ndarray):
        """Neighbours of standardised rows ``Z`` in the metric of ``key`` (a target, or "plain")."""
        w = self.weights.get(key) if key != "plain" else None
        if key not in self._index:
            self._index[key] = _Index(self.Z if w is None else self.Z * w, self.k)
        return self._index[key].query(Z if w is None else Z * w)

    def trees(self) -> dict[str, Any]:
        """The fitted tree ensembles by name (the targets, and ``"solid"``)."""
        out = dict(self.regressors)
        if self.classifier is not None:
            out["solid"] = self.classifier
        return out

    # -- prediction -------------------------------------------------------------------------
    def matrix(self, rows: pd.DataFrame | Mapping[str, Any]) -> np.ndarray:
        """(N, F) feature array of observation rows (a mapping is one row)."""
        if isinstance(rows, Mapping):
            rows = pd.DataFrame([dict(rows)])
        return table_matrix(rows, self.features)

    def standardized(self, rows: pd.DataFrame | Mapping[str, Any]) -> np.ndarray:
        """(N, F) standardised features of observation rows."""
        return self.standardizer.transform(self.matrix(rows))

    def predict_points(self, rows: pd.DataFrame | Mapping[str, Any]) -> dict[str, np.ndarray]:
        """Point predictions, normalisers and p_solid for every row (arrays of length N)."""
        Z = self.standardized(rows)
        dist, idx = self._nn("plain", Z)
        out: dict[str, np.ndarray] = {"nn_distance": dist[:, 0]}
        for t in self.targets:
            if t in self.weights:
                dist, idx = self._nn(t, Z)
            mean, sd = _weighted_spread(self.Y[t], idx, dist)
            point = mean if self.method == "knn" else self.regressors[t].predict(Z)
            out[t] = point
            out[f"{t}_sigma"] = sd
        if self.method == "knn" or self.classifier is None:
            dist, idx = self._nn("p0_eff" if "p0_eff" in self.weights else "plain", Z)
            out["p_solid"], _ = _weighted_spread(self.solid, idx, dist)
        else:
            out["p_solid"] = self.classifier.predict(Z)
        return out

    def predict(self, rows: pd.DataFrame | Mapping[str, Any]) -> pd.DataFrame:
        """Predictions with 90 % intervals and phase, one row per input row.

        Returns
        -------
        pandas.DataFrame
            Columns ``<t>``, ``<t>_low``, ``<t>_high`` for every target, and ``p_solid``,
            ``phase``, ``nn_distance``.
        """
        pts = self.predict_points(rows)
        df = pd.DataFrame({"nn_distance": pts["nn_distance"], "p_solid": pts["p_solid"]})
        q = self.calibration.get("q", {})
        q_group = self.calibration.get("q_group", {})
        floor = self.calibration.get("sigma_floor", {})
        groups = interval_groups(pts["p_solid"], pts.get("sigma_area")) if q_group else None
        for t in self.targets:
            lo_r, hi_r = self.ranges[t]
            qt = q.get(t, 1.645)
            if groups is not None and q_group.get(t):
                qt = np.array([q_group[t].get(g, qt) for g in groups], dtype=float)
            half = qt * (pts[f"{t}_sigma"] + floor.get(t, 0.0))
            df[t] = np.clip(pts[t], lo_r, hi_r)
            df[f"{t}_low"] = np.clip(pts[t] - half, lo_r, hi_r)
            df[f"{t}_high"] = np.clip(pts[t] + half, lo_r, hi_r)
        df["phase"] = np.where(df["p_solid"] >= 0.5, "solid", "fluid")
        return df

    # -- domain -----------------------------------------------------------------------------
    def domain(self, row: Mapping[str, Any]) -> tuple[bool, str | None]:
        """Whether every feature of one observation is present and within the library's range.

        Out of range means outside the library's range widened by a quarter of that range on each
        side. This is the coarse per-feature check; the joint one is
        :class:`cvtinfer.inference.adequacy.Adequacy`.
        """
        reasons = []
        values = self.matrix(row)[0]
        for f, v in zip(self.features, values):
            if f == "e_known":
                continue
            if not math.isfinite(v):
                reasons.append(f"{f} is missing")
                continue
            lo, hi = self.feature_ranges[f]
            pad = 0.25 * (hi - lo)
            if v < lo - pad or v > hi + pad:
                reasons.append(f"{f} = {v:.4g} outside the library's range [{lo:.4g}, {hi:.4g}]")
        return (not reasons), ("; ".join(reasons[:4]) if reasons else None)


def fit_model(
    table: pd.DataFrame,
    *,
    method: str = "knn",
    features: Sequence[str] | None = None,
    targets: Sequence[str] = TARGETS,
    k: int = 10,
    calibration: Mapping[str, Any] | None = None,
    condition_on_e: bool = False,
    seed: int = 0,
    weights: Mapping[str, Sequence[float]] | None | bool = None,
    trees: Mapping[str, Any] | None = None,
    phase_by: str = "p0_eff",
) -> FittedModel:
    """Fit the inference model on a library table.

    Parameters
    ----------
    table : pandas.DataFrame
        One row per measured tissue, with the target columns, ``p0_eff``, ``seed`` and the
        observables.
    method : {"knn", "gbr", "trees"}
        Regressor for the point predictions.
    features : sequence of str, optional
        Feature columns; default :func:`select_features` on the table.
    targets : sequence of str
        The quantities to infer (columns of the table), default ``("e", "p0", "p0_eff")``.
    k : int
        Neighbours for the kNN regressor and the interval normaliser.
    calibration : mapping, optional
        Conformal calibration (from a model card, or
        :func:`cvtinfer.inference.validation.calibrate_intervals`); without it the intervals are
        the uncalibrated ±1.645 normaliser widths.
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
        Already fitted regressors (one per target) and classifier (``"solid"``), e.g. read back
        from a library's stored model file: nothing is fitted then.
    phase_by : {"p0_eff", "shear_modulus"}
        What ``p_solid`` is the probability of (:data:`PHASE_DEFINITIONS`); tissues whose phase
        is unknown by that definition do not enter the classifier.

    Returns
    -------
    FittedModel

    Raises
    ------
    LibraryError
        If the table lacks targets, has too few rows or no usable features.
    """
    targets = tuple(targets)
    missing = [c for c in (*targets, "p0_eff", "seed") if c not in table]
    if missing:
        raise LibraryError(f"library table lacks column(s) {', '.join(dict.fromkeys(missing))}")
    if method not in METHODS:
        raise LibraryError(f"unknown inference method {method!r}; expected one of {', '.join(METHODS)}")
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
    X = table_matrix(table, features)
    std = Standardizer.fit(X)
    Z = std.transform(X)
    if condition_on_e:
        # The known stretch must dominate the neighbour search: weight it like five features.
        j = features.index("e_known")
        Z[:, j] *= 5.0
        std = Standardizer(center=std.center, scale=std.scale.copy())
        std.scale[j] /= 5.0
    Y = {t: table[t].to_numpy(float) for t in targets}
    # the default targets are known for every tissue; an optional one (a shear modulus whose
    # relaxation failed) may be missing for some, which then only leave that target's fit
    bad = [t for t, y in Y.items() if not (np.isfinite(y).all() if t in TARGETS else np.isfinite(y).sum() >= 2 * k)]
    if bad:
        raise LibraryError(f"library targets must be finite; {', '.join(bad)} is not")
    solid = solid_labels(table, phase_by)
    if weights is None:
        weights = feature_weights(Z, Y, seed=seed)
    weights = {t: np.asarray(w, dtype=float) for t, w in (weights or {}).items() if t in targets}
    if any(w.shape != (len(features),) for w in weights.values()):
        raise LibraryError(f"feature weights must have one entry per feature ({len(features)})")
    if method == "knn":
        regressors, classifier = {}, None
    elif trees is not None:
        regressors = {t: trees[t] for t in targets}
        classifier = trees.get("solid")
        if any(tr.n_features != len(features) for tr in trees.values()):
            raise LibraryError(f"stored trees expect another number of features than {len(features)}")
    else:
        regressors, classifier = _fit_trees(Z, Y, solid, method=method, seed=seed)
    if calibration is None:
        calibration = UNCALIBRATED
    return FittedModel(
        features=features, targets=targets, method=method, k=int(k), standardizer=std, Z=Z, Y=Y,
        solid=solid, ranges={t: _target_range(t, Y[t]) for t in targets},
        calibration=dict(calibration),
        feature_ranges={f: (float(np.nanmin(X[:, j])), float(np.nanmax(X[:, j]))) for j, f in enumerate(features)},
        weights=weights, regressors=regressors, classifier=classifier, phase_by=phase_by,
    )


def _target_range(target: str, y: np.ndarray) -> tuple[float, float]:
    """The library's range of a target; a quantity that cannot be negative (a spread, a modulus)
    starts at 0 even where measured values of fluids are numerical zeros like -1e-6."""
    lo, hi = float(np.nanmin(y)), float(np.nanmax(y))
    if target in NONNEGATIVE_TARGETS:
        lo = max(lo, 0.0)
    return lo, max(hi, lo)


def _fit_trees(Z: np.ndarray, Y: Mapping[str, np.ndarray], solid: np.ndarray, *, method: str, seed: int):
    """Fit the point regressors and the phase classifier, exported as :class:`TreeEnsemble`.

    The fit runs with one native thread: scikit-learn's OpenMP pool spin-waits when other
    processes share the cores (a fit took 24-239 s instead of 1.3 s with one other busy process).
    """
    from threadpoolctl import threadpool_limits

    from cvtinfer.inference.trees import export_estimator

    with threadpool_limits(limits=1):
        regressors = {t: export_estimator(_make_regressor(method, seed).fit(Z[np.isfinite(y)], y[np.isfinite(y)]))
                      for t, y in Y.items()}
        classifier = None
        known = np.isfinite(solid)
        if 0 < solid[known].sum() < known.sum():
            classifier = export_estimator(_make_classifier(method, seed).fit(Z[known], solid[known] > 0.5))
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
    from threadpoolctl import threadpool_limits

    out = {}
    F = Z.shape[1]
    with threadpool_limits(limits=1):
        for t, y in Y.items():
            have = np.isfinite(y)
            et = ExtraTreesRegressor(n_estimators=25, min_samples_leaf=5, max_features=0.5, n_jobs=1,
                                     random_state=seed).fit(Z[have], y[have])
            imp = np.clip(et.feature_importances_, 0.0, None)
            imp = imp / imp.sum() if imp.sum() > 0 else np.full(F, 1.0 / F)
            out[t] = np.sqrt(F * imp).round(6).tolist()
    return out
