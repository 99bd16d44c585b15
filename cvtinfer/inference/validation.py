"""Out-of-fold validation: cross-validated predictions, the conformal calibration of the
intervals, and error summaries (solid / fluid).

Folds are grouped by ``seed`` (a tissue's replicate number), so every view of one tissue lies in
one fold and a tissue is never predicted from its own other images.
"""

from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

import numpy as np
import pandas as pd

from cvtinfer.errors import LibraryError
from cvtinfer.inference.features import Standardizer, select_features, table_matrix
from cvtinfer.inference.model import (COVERAGE, MIN_GROUP, NONNEGATIVE_TARGETS, P_RIGIDITY, TARGETS, fit_model,
                                      interval_groups, neighbours, solid_labels)

__all__ = ["cross_validate", "calibrate_intervals", "conformal_quantile", "summarize_errors", "fold_groups",
           "group_folds", "coverage"]


def fold_groups(table: pd.DataFrame) -> np.ndarray:
    """The fold groups of a table's rows (its ``seed`` column)."""
    return table["seed"].to_numpy()


def group_folds(groups: np.ndarray, n_folds: int, *, seed: int = 0) -> list[tuple[np.ndarray, np.ndarray]]:
    """``(train, test)`` row indices of ``n_folds`` folds that keep every group in one fold, the
    groups dealt to the folds in a seeded random order.

    Not scikit-learn's ``GroupKFold``: with groups of equal size it deals them in label order,
    and a Sobol design's index (the ``seed`` of its tissues) is correlated with its coordinates
    in its low bits, so the folds split the library along ``e`` (half of them ``e < 0.25``, half
    above) and every out-of-fold prediction was an extrapolation.

    Examples
    --------
    >>> folds = group_folds(np.repeat(np.arange(8), 2), 4)
    >>> [len(test) for _, test in folds]
    [4, 4, 4, 4]
    """
    uniq, inv = np.unique(groups, return_inverse=True)
    fold_of = np.random.default_rng([int(seed), 20261215]).permutation(len(uniq)) % int(n_folds)
    fold = fold_of[inv]
    rows = np.arange(len(groups))
    return [(rows[fold != k], rows[fold == k]) for k in range(int(n_folds))]


def coverage(truth: Any, low: Any, high: Any, *, target: str | None = None) -> float:
    """Share of finite truths inside their intervals ``[low, high]`` (1e-9 of slack for rounding).

    A nonnegative target's truth (:data:`~cvtinfer.inference.model.NONNEGATIVE_TARGETS`) is
    clipped at 0 first: a fluid's measured shear modulus of -1e-6 is the numerical zero its
    interval starts at. NaN when no truth is finite.

    Examples
    --------
    >>> coverage([0.1, 0.5, float("nan")], [0.0, 0.0, 0.0], [0.2, 0.2, 0.2])
    0.5
    >>> coverage([-1e-6], [0.0], [0.1], target="shear_modulus")
    1.0
    """
    y, lo, hi = (np.asarray(v, dtype=float) for v in (truth, low, high))
    if target in NONNEGATIVE_TARGETS:
        y = np.maximum(y, 0.0)
    ok = np.isfinite(y)
    if not ok.any():
        return math.nan
    return float(((y[ok] >= lo[ok] - 1e-9) & (y[ok] <= hi[ok] + 1e-9)).mean())


def cross_validate(
    table: pd.DataFrame,
    *,
    method: str = "knn",
    features: Sequence[str] | None = None,
    targets: Sequence[str] = TARGETS,
    k: int = 10,
    condition_on_e: bool = False,
    n_folds: int = 4,
    seed: int = 0,
    calibration: Mapping[str, Any] | None = None,
    phase_by: str = "p0_eff",
) -> pd.DataFrame:
    """Out-of-fold predictions, grouped by seed (every view of a tissue stays in one fold).

    ``phase_by`` is the phase definition of ``p_solid`` (:data:`~cvtinfer.inference.model.PHASE_DEFINITIONS`);
    the other arguments are those of :func:`~cvtinfer.inference.model.fit_model`.

    Returns
    -------
    pandas.DataFrame
        The table's truth columns (``p0``, ``e``, ``p0_eff``, ``seed``, the targets) and, per
        target, the out-of-fold point ``<t>_pred`` and normaliser ``<t>_sigma``; also ``p_solid``,
        ``nn_distance`` and, when ``calibration`` is given, interval columns ``<t>_low``/``<t>_high``.
    """
    targets = tuple(targets)
    table = table.reset_index(drop=True)
    groups = fold_groups(table)
    n_groups = len(np.unique(groups))
    if n_groups < 2:
        raise LibraryError("cross-validation grouped by seed needs at least two seeds")
    keep = ("p0", "e", "p0_eff", "shear_modulus", "seed", "view", *targets)
    out = table[list(dict.fromkeys(c for c in keep if c in table))].copy()
    dummy = {"q": {t: 1.0 for t in targets}, "sigma_floor": {t: 0.0 for t in targets}}
    cols: dict[str, np.ndarray] = {}
    for train, test in group_folds(groups, min(n_folds, n_groups), seed=seed):
        m = fit_model(table.iloc[train], method=method, features=features, targets=targets, k=k,
                      calibration=calibration or dummy, condition_on_e=condition_on_e, seed=seed, phase_by=phase_by)
        test_rows = table.iloc[test]
        if condition_on_e:
            test_rows = test_rows.assign(e_known=test_rows["e"].to_numpy(float))
        pts = m.predict_points(test_rows)
        pred = m.predict(test_rows) if calibration is not None else None
        for name, v in pts.items():
            cols.setdefault(name, np.full(len(table), np.nan))[test] = v
        if pred is not None:
            for t in targets:
                for s in ("low", "high"):
                    cols.setdefault(f"{t}_{s}", np.full(len(table), np.nan))[test] = pred[f"{t}_{s}"]
    for t in targets:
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
    targets: Sequence[str] = TARGETS,
    k: int = 10,
    condition_on_e: bool = False,
    seed: int = 0,
    phase_by: str = "p0_eff",
) -> dict[str, Any]:
    """Conformal calibration of the 90 % intervals from grouped out-of-fold predictions.

    The arguments are those of :func:`cross_validate`.

    Returns
    -------
    dict
        ``{"q": {t: ...}, "q_group": {t: {group: ...}}, "sigma_floor": {t: ...}, "distance_q99": ...}``
        (JSON-serialisable); ``q_group`` holds the quantile of each interval group
        (:func:`~cvtinfer.inference.model.interval_groups`) with at least
        :data:`~cvtinfer.inference.model.MIN_GROUP` rows, for targets where there are two or more.
    """
    targets = tuple(targets)
    oof = cross_validate(table, method=method, features=features, targets=targets, k=k,
                         condition_on_e=condition_on_e, seed=seed, phase_by=phase_by)
    q, q_group, floor = {}, {}, {}
    groups = interval_groups(oof["p_solid"].to_numpy(float),
                             oof["sigma_area_pred"].to_numpy(float) if "sigma_area" in targets else None)
    for t in targets:
        resid = np.abs(oof[t] - oof[f"{t}_pred"]).to_numpy()
        sigma = oof[f"{t}_sigma"].to_numpy()
        y = table[t].to_numpy(float)
        span = float(np.nanmax(y) - np.nanmin(y)) or 1.0
        med = float(np.nanmedian(sigma)) if np.isfinite(sigma).any() else 0.0
        floor[t] = max(med * 0.1, 1e-3 * span)
        score = resid / (sigma + floor[t])
        n = int(np.isfinite(score).sum())
        if n == 0:  # pragma: no cover - a target with no measured value among the folds
            raise LibraryError(f"target {t} has no out-of-fold prediction to calibrate its intervals on")
        q[t] = conformal_quantile(score)
        # Mondrian conformal: one quantile per interval group with enough rows, so that the
        # coverage holds in each group (solid/fluid x uniform/spread cells), not only on average
        per = {g: conformal_quantile(score[groups == g]) for g in np.unique(groups)
               if np.isfinite(score[groups == g]).sum() >= MIN_GROUP}
        if len(per) > 1:
            q_group[t] = per
    # nearest-neighbour distances inside the library, leaving each tissue's own seed out
    if features is None:
        features = select_features(table.columns, table=table)
    feats = [f for f in features if f != "e_known"]
    X = table_matrix(table.reset_index(drop=True), feats)
    Z = Standardizer.fit(X).transform(X)
    dist, _ = neighbours(Z, Z, 1, exclude_self=True)
    return {"q": q, "q_group": q_group, "sigma_floor": floor, "distance_q99": float(np.quantile(dist[:, 0], 0.99))}


def conformal_quantile(score: np.ndarray, coverage: float = COVERAGE) -> float:
    """The split-conformal quantile of the finite scores: at level ``ceil((n + 1) coverage) / n``,
    so that a new exchangeable score lies at or below it with probability at least ``coverage``."""
    s = np.asarray(score, dtype=np.float64)
    s = s[np.isfinite(s)]
    level = min(1.0, math.ceil((len(s) + 1) * coverage) / len(s))
    return float(np.quantile(s, level))


def summarize_errors(pred: pd.DataFrame, *, truth: pd.DataFrame | None = None,
                     targets: Sequence[str] = TARGETS, phase_by: str = "p0_eff") -> pd.DataFrame:
    """MAE, phase accuracy and interval coverage, overall and for solid/fluid separately.

    Parameters
    ----------
    pred : pandas.DataFrame
        Predictions with columns ``<t>_pred`` (or ``<t>``), optionally ``<t>_low``/``<t>_high``,
        and ``p_solid``; truth columns ``e``, ``p0``, ``p0_eff`` unless ``truth`` is given.
    truth : pandas.DataFrame, optional
        Truth columns, row-aligned with ``pred``.
    phase_by : str
        The phase definition ``p_solid`` predicts; ``phase_acc`` is scored against it (over the
        tissues whose phase is known by it). The ``solid``/``fluid`` rows split by ``p0_eff``.

    Returns
    -------
    pandas.DataFrame
        Index ``all``, ``solid``, ``fluid`` (true phase by ``p0_eff``); columns ``n``, ``mae_<t>``,
        ``cover_<t>``, ``phase_acc``.
    """
    targets = tuple(targets)
    truth = pred if truth is None else truth.reset_index(drop=True)
    pred = pred.reset_index(drop=True)
    true_solid = truth["p0_eff"].to_numpy(float) < P_RIGIDITY
    phase_truth = solid_labels(truth, phase_by)
    rows = {}
    for name, mask in (("all", np.ones_like(true_solid)), ("solid", true_solid), ("fluid", ~true_solid)):
        r: dict[str, float] = {"n": int(mask.sum())}
        for t in targets:
            col = f"{t}_pred" if f"{t}_pred" in pred else t
            known = mask & np.isfinite(truth[t].to_numpy(float))  # an optional target may be unmeasured
            err = np.abs(pred[col].to_numpy(float) - truth[t].to_numpy(float))[known]
            r[f"mae_{t}"] = float(err.mean()) if known.any() else math.nan
            if f"{t}_low" in pred:
                lo, hi = pred[f"{t}_low"].to_numpy(float)[known], pred[f"{t}_high"].to_numpy(float)[known]
                r[f"cover_{t}"] = coverage(truth[t].to_numpy(float)[known], lo, hi, target=t)
                r[f"width_{t}"] = float((hi - lo).mean()) if known.any() else math.nan
        known = mask & np.isfinite(phase_truth)
        ps = pred["p_solid"].to_numpy(float)[known]
        r["phase_acc"] = float(((ps >= 0.5) == (phase_truth[known] > 0.5)).mean()) if known.any() else math.nan
        rows[name] = r
    return pd.DataFrame.from_dict(rows, orient="index")
