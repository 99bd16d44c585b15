"""Gradient-boosted trees as plain arrays: exported once from scikit-learn, evaluated in NumPy.

A library's regressors and classifier are fitted when the library is built (or the first time a
user's own library is used) and stored as arrays in an ``.npz`` file read with
``allow_pickle=False``: loading them costs milliseconds, needs neither a refit nor scikit-learn,
and runs no thread pool. :func:`export_hist_gradient_boosting` reads a fitted
``HistGradientBoostingRegressor`` / ``HistGradientBoostingClassifier``; the test suite checks
that :meth:`TreeEnsemble.predict` reproduces scikit-learn's own predictions.

Examples
--------
>>> import numpy as np
>>> from sklearn.ensemble import HistGradientBoostingRegressor
>>> X = np.linspace(0, 1, 200)[:, None]
>>> est = HistGradientBoostingRegressor(max_iter=20).fit(X, X[:, 0] ** 2)
>>> trees = export_hist_gradient_boosting(est)
>>> bool(np.allclose(trees.predict(X), est.predict(X)))
True
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from cvtinfer.errors import LibraryError

__all__ = ["TreeEnsemble", "export_hist_gradient_boosting", "export_forest", "export_estimator"]

LINKS = ("identity", "logistic")


@dataclass(frozen=True)
class TreeEnsemble:
    """An additive ensemble of binary decision trees on numeric features.

    Every node ``m`` tests ``X[:, feature[m]] <= threshold[m]`` (NaN goes left where
    ``missing_left[m]``) and continues at ``left[m]`` or ``right[m]``; a leaf adds ``value[m]``.
    Trees start at ``roots``; the raw score is ``baseline`` plus one leaf value per tree.

    Parameters
    ----------
    feature, left, right : (M,) ndarray of int64
        Split feature and children (indices into the node arrays) of every node.
    threshold, value : (M,) ndarray of float64
    leaf, missing_left : (M,) ndarray of bool
    roots : (T,) ndarray of int64
    baseline : float
    link : {"identity", "logistic"}
        ``"logistic"`` turns the raw score into a probability (binary classifier).
    n_features : int
        Number of feature columns expected.
    """

    feature: np.ndarray
    threshold: np.ndarray
    left: np.ndarray
    right: np.ndarray
    value: np.ndarray
    leaf: np.ndarray
    missing_left: np.ndarray
    roots: np.ndarray
    baseline: float
    link: str
    n_features: int

    _FIELDS = ("feature", "threshold", "left", "right", "value", "leaf", "missing_left", "roots")

    def __post_init__(self):
        m = len(self.feature)
        for name in self._FIELDS[:-1]:
            if getattr(self, name).shape != (m,):
                raise LibraryError(f"tree ensemble: {name} must have one entry per node ({m})")
        inner = ~self.leaf
        for name in ("left", "right"):
            child = getattr(self, name)[inner]
            if child.size and (child.min() < 0 or child.max() >= m):
                raise LibraryError(f"tree ensemble: {name} child index out of range")
        if inner.any() and (self.feature[inner].min() < 0 or self.feature[inner].max() >= self.n_features):
            raise LibraryError("tree ensemble: split feature index out of range")
        if self.roots.size and (self.roots.min() < 0 or self.roots.max() >= m):
            raise LibraryError("tree ensemble: root index out of range")
        if self.link not in LINKS:
            raise LibraryError(f"tree ensemble: unknown link {self.link!r}")

    @property
    def n_trees(self) -> int:
        return len(self.roots)

    def raw(self, X: np.ndarray) -> np.ndarray:
        """(N,) raw scores of the rows of the (N, F) array ``X``."""
        X = np.asarray(X, dtype=np.float64)
        if X.ndim != 2 or X.shape[1] != self.n_features:
            raise LibraryError(f"tree ensemble expects (N, {self.n_features}) features, got {X.shape}")
        rows = np.arange(len(X))[:, None]
        node = np.broadcast_to(self.roots, (len(X), self.n_trees)).copy()
        # Every step moves each (sample, tree) pair one level down; leaves stay put.
        for _ in range(len(self.feature)):
            inner = ~self.leaf[node]
            if not inner.any():
                break
            x = X[rows, self.feature[node]]
            go_left = (x <= self.threshold[node]) | (np.isnan(x) & self.missing_left[node])
            node = np.where(inner, np.where(go_left, self.left[node], self.right[node]), node)
        return self.baseline + self.value[node].sum(axis=1)

    def predict(self, X: np.ndarray) -> np.ndarray:
        """(N,) predictions: the raw score, or P(class 1) for a logistic ensemble."""
        r = self.raw(X)
        return r if self.link == "identity" else 1.0 / (1.0 + np.exp(-r))

    # -- plain arrays ---------------------------------------------------------------------------
    def to_arrays(self, prefix: str) -> dict[str, np.ndarray]:
        """The ensemble as ``{prefix + field: array}`` (for :func:`numpy.savez`)."""
        out = {prefix + name: getattr(self, name) for name in self._FIELDS}
        out[prefix + "scalars"] = np.array([self.baseline, float(self.n_features), float(LINKS.index(self.link))])
        return out

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, np.ndarray], prefix: str) -> "TreeEnsemble":
        """Inverse of :meth:`to_arrays`; checks dtypes, shapes and indices."""
        try:
            parts = {name: np.asarray(arrays[prefix + name]) for name in cls._FIELDS}
            scalars = np.asarray(arrays[prefix + "scalars"], dtype=np.float64)
        except KeyError as exc:
            raise LibraryError(f"tree ensemble {prefix!r}: missing array {exc.args[0]!r}") from None
        if scalars.shape != (3,) or not np.isfinite(scalars).all():
            raise LibraryError(f"tree ensemble {prefix!r}: malformed scalars")
        ints = {n: parts[n].astype(np.int64) for n in ("feature", "left", "right", "roots")}
        return cls(feature=ints["feature"], threshold=parts["threshold"].astype(np.float64),
                   left=ints["left"], right=ints["right"], value=parts["value"].astype(np.float64),
                   leaf=parts["leaf"].astype(bool), missing_left=parts["missing_left"].astype(bool),
                   roots=ints["roots"], baseline=float(scalars[0]), n_features=int(scalars[1]),
                   link=LINKS[int(scalars[2]) % len(LINKS)])


def export_hist_gradient_boosting(est: Any) -> TreeEnsemble:
    """Export a fitted scikit-learn histogram gradient-boosting model (regressor or binary
    classifier, numeric features only) as a :class:`TreeEnsemble`.

    Raises
    ------
    LibraryError
        For a multi-class classifier or categorical splits, which are not supported.
    """
    predictors = est._predictors  # one list of trees per boosting iteration
    if any(len(trees) != 1 for trees in predictors):
        raise LibraryError("only regressors and binary classifiers can be exported")
    classifier = hasattr(est, "classes_")
    if classifier and len(est.classes_) != 2:
        raise LibraryError("only binary classifiers can be exported")
    cols = {k: [] for k in ("feature", "threshold", "left", "right", "value", "leaf", "missing_left")}
    roots, offset = [], 0
    for (tree,) in predictors:
        nodes = tree.nodes
        if np.any(nodes["is_categorical"]):
            raise LibraryError("categorical splits cannot be exported")
        roots.append(offset)
        cols["feature"].append(nodes["feature_idx"].astype(np.int64))
        cols["threshold"].append(nodes["num_threshold"].astype(np.float64))
        cols["left"].append(nodes["left"].astype(np.int64) + offset)
        cols["right"].append(nodes["right"].astype(np.int64) + offset)
        cols["value"].append(np.where(nodes["is_leaf"], nodes["value"], 0.0).astype(np.float64))
        cols["leaf"].append(nodes["is_leaf"].astype(bool))
        cols["missing_left"].append(nodes["missing_go_to_left"].astype(bool))
        offset += len(nodes)
    arrays = {k: np.concatenate(v) for k, v in cols.items()}
    return TreeEnsemble(**arrays, roots=np.array(roots, dtype=np.int64),
                        baseline=float(np.ravel(est._baseline_prediction)[0]),
                        link="logistic" if classifier else "identity", n_features=int(est.n_features_in_))


def export_forest(est: Any) -> TreeEnsemble:
    """Export a fitted scikit-learn forest (``ExtraTrees``/``RandomForest`` regressor, or binary
    classifier, whose probability of class 1 is exported) as a :class:`TreeEnsemble` whose score
    is the mean over its trees."""
    classifier = hasattr(est, "classes_")
    if classifier and len(est.classes_) != 2:
        raise LibraryError("only binary classifiers can be exported")
    n = len(est.estimators_)
    cols = {k: [] for k in ("feature", "threshold", "left", "right", "value", "leaf", "missing_left")}
    roots, offset = [], 0
    for tree in est.estimators_:
        tr = tree.tree_
        leaf = tr.children_left < 0
        if classifier:
            counts = tr.value[:, 0, :]
            val = counts[:, 1] / np.maximum(counts.sum(axis=1), 1e-300)
        else:
            val = tr.value[:, 0, 0]
        roots.append(offset)
        cols["feature"].append(np.where(leaf, 0, tr.feature).astype(np.int64))
        cols["threshold"].append(tr.threshold.astype(np.float64))
        cols["left"].append(np.where(leaf, 0, tr.children_left).astype(np.int64) + offset)
        cols["right"].append(np.where(leaf, 0, tr.children_right).astype(np.int64) + offset)
        cols["value"].append(np.where(leaf, val / n, 0.0).astype(np.float64))
        cols["leaf"].append(leaf)
        mgl = getattr(tr, "missing_go_to_left", None)
        cols["missing_left"].append(np.zeros(len(leaf), bool) if mgl is None else np.asarray(mgl, bool))
        offset += len(leaf)
    arrays = {k: np.concatenate(v) for k, v in cols.items()}
    return TreeEnsemble(**arrays, roots=np.array(roots, dtype=np.int64), baseline=0.0, link="identity",
                        n_features=int(est.n_features_in_))


def export_estimator(est: Any) -> TreeEnsemble:
    """Export any supported fitted estimator (histogram gradient boosting or a forest)."""
    if hasattr(est, "_predictors"):
        return export_hist_gradient_boosting(est)
    if hasattr(est, "estimators_"):
        return export_forest(est)
    raise LibraryError(f"cannot export a {type(est).__name__}")
