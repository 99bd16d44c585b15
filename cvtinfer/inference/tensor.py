"""The stretch tensor: principal stretches ``e1 >= e2``, their anisotropy and the axis θ of ``e1``.

A tensor library (:mod:`cvtinfer.calibration.aniso`; its card has a ``tensor`` block) infers, with
the generic model (:mod:`cvtinfer.inference.model`), the scalar targets ``e1``, ``e2`` and
``e_aniso`` (``(1 + e1)/(1 + e2) = (1 + e_aniso)**2``) beside ``e`` (the areal stretch,
``(1 + e)**2 = (1 + e1)(1 + e2)``), ``p0`` and ``p0_eff``, from rotation-invariant observables
(:mod:`cvtinfer.observables.anisotropy`). Being invariant, they cannot tell the direction, so:

* **θ** is the measured axis of the cells' mean elongation (``elong_axis_deg``, in pixel
  coordinates x = column, y = row) plus an offset that is zero on average (the library is mirror
  symmetric); its 90 % half width is ``q (σ(x) + floor)``, ``σ(x)`` the root-mean-square offset
  between true and measured axis over the ``k`` library tissues nearest in the metric of
  ``e_aniso``, ``q`` and the floor calibrated on held-out library tissues (each tissue's own views
  left out) exactly as the scalar intervals are, with one ``q`` for sharp axes
  (``σ < SHARP_AXIS_DEG``) and one for diffuse ones (Mondrian: each group covers 90 %). Where the neighbours' offsets are spread over
  all angles (an isotropic tissue, a fluid that forgot its stretch) the interval is the whole
  half turn and θ is reported as not identified.
* ``e1 >= e2`` is kept: should the point estimates cross (near isotropy, where the two are one
  number), the larger is reported as ``e1``.

* **Is anisotropy detected?** ``e_aniso`` is a magnitude, so an isotropic tissue's truth, 0, is
  the library's boundary and the point estimate there is biased upwards: a symmetric interval
  around it misses 0 more often than 10 % of the time. The test statistic is the point estimate in
  units of its interval normaliser, ``z = e_aniso / (σ + floor)``; its threshold ``t`` is the
  conformal 90 % quantile of ``z`` over the library's *isotropic* tissues, out of fold, for the
  answer's predicted phase (:func:`calibrate_isotropy`). Where ``z <= t`` (or the calibrated interval reaches 0 anyway)
  anisotropy is not detected and the interval's lower end is the boundary, 0, so that isotropic
  tissues read ``e_aniso ≈ 0`` within their interval in at least 90 % (a one-sided,
  class-conditional conformal bound); otherwise the interval is the calibrated one and the tissue
  is reported as anisotropic, at a false alarm rate of at most 10 % among isotropic tissues.
* A library with label-image rows fits one model per input class
  (:meth:`~cvtinfer.inference.library.Library.for_input`); the θ and isotropy calibrations of
  the other classes are in the block's ``by_input``.

:func:`add_tensor` adds ``theta_deg`` and the identifiability of the anisotropy to an answer of
:func:`cvtinfer.inference.answer.infer`; :func:`calibrate_theta` is what
:func:`cvtinfer.inference.finalize.finalize` stores in the card's ``tensor`` block
(:func:`cvtinfer.calibration.aniso.finalize_tensor_library` finishes a built library).
"""

from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

import numpy as np

from cvtinfer.errors import LibraryError
from cvtinfer.inference.validation import conformal_quantile

__all__ = ["TENSOR_TARGETS", "TENSOR_FEATURES", "THETA_AXIS", "theta_spread", "calibrate_theta", "predict_theta",
           "calibrate_isotropy", "isotropy_statistic", "add_tensor", "is_tensor_library", "tensor_block"]

#: Targets a tensor library infers, with the defaults e, p0, p0_eff.
TENSOR_TARGETS = ("e_aniso", "e1", "e2")
#: Rotation-invariant anisotropy observables a tensor library adds to the default features.
TENSOR_FEATURES = ("shape_log_ratio", "gamma2_mean", "gamma6_mean", "gamma2_order", "edge_order", "edge_q_along",
                   "dcvt_along", "dcvt_across", "dcvt_aniso")
#: The measured direction θ is read from.
THETA_AXIS = "elong_axis_deg"
#: Half a turn: an axis interval this wide says nothing.
HALF_TURN = 90.0
#: Interval half width (degrees) below which θ counts as identified.
THETA_IDENTIFIED = 30.0
#: Truths at or below this count as isotropic (the design's isotropic tissues have exactly 0).
ISOTROPIC = 1e-9
#: Fewest isotropic rows of one predicted phase for a threshold of its own (else the common one).
MIN_PHASE_ISOTROPIC = 20
#: RMS axis offset of the neighbours (degrees) below which an axis is "sharp": the θ intervals
#: take one conformal quantile for sharp and one for diffuse axes.
SHARP_AXIS_DEG = 10.0
#: Fewest rows of a θ group for a quantile of its own (else one quantile for all).
MIN_THETA_GROUP = 200


def is_tensor_library(lib) -> bool:
    """Whether a library infers the stretch tensor (its card has a ``tensor`` block)."""
    return isinstance(lib.card.get("tensor"), Mapping)


def tensor_block(lib) -> dict:
    """The calibration block of ``lib``'s input class: the card's ``tensor`` block, or its
    ``by_input`` entry for a library serving another input class (label images)."""
    cal = lib.card["tensor"]
    kind = getattr(lib, "input_kind", "raw")
    return (cal.get("by_input") or {}).get(kind, cal)


def _wrap(deg):
    return (np.asarray(deg, dtype=np.float64) + 90.0) % 180.0 - 90.0


def _metric(model):
    w = model.weights.get("e_aniso")
    return np.ones(len(model.features)) if w is None else np.asarray(w, dtype=np.float64)


def theta_spread(model, rows, offsets: np.ndarray, k: int, *, groups: np.ndarray | None = None,
                 row_groups: np.ndarray | None = None) -> np.ndarray:
    """RMS axis offset (degrees) over the ``k`` library tissues nearest to each row.

    Parameters
    ----------
    model : FittedModel
        Fitted on the library's training rows (its standardised features are the library's).
    rows : DataFrame or mapping
        Observations.
    offsets : (N,) ndarray
        The library rows' true-minus-measured axis, degrees in ``[-90, 90)``.
    k : int
    groups, row_groups : ndarray, optional
        Tissue of every library row and of every query row: a query's own tissue is left out.
    """
    from cvtinfer.inference.model import neighbours

    w = _metric(model)
    Z = model.standardized(rows) * w
    extra = 0
    if groups is not None:
        extra = int(np.max(np.unique(groups, return_counts=True)[1]))
    dist, idx = neighbours(model.Z * w, Z, k + extra)
    d2 = np.asarray(offsets, dtype=np.float64)[idx] ** 2
    wt = 1.0 / (dist + 1e-3)
    if groups is not None and row_groups is not None:
        wt = np.where(groups[idx] == np.asarray(row_groups)[:, None], 0.0, wt)
        # keep the k nearest of the others
        rank = np.cumsum(wt > 0, axis=1)
        wt = np.where(rank <= k, wt, 0.0)
    return np.sqrt((wt * d2).sum(axis=1) / wt.sum(axis=1))


def calibrate_theta(table, model, *, k: int = 10, coverage: float = 0.90) -> dict:
    """Conformal calibration of the θ intervals on the library's own training rows (own tissue left out).

    Returns
    -------
    dict
        ``{"axis", "k", "q", "q_group", "sharp_deg", "floor", "cv": {...}}`` for the card's
        ``tensor`` block: ``q`` for all rows, ``q_group`` per axis group (``"sharp"``,
        ``"diffuse"``; empty when a group has fewer than :data:`MIN_THETA_GROUP` rows); ``cv``
        holds the out-of-fold MAE of θ and the coverage of its intervals, overall and on solid
        tissues with ``e_aniso >= 0.1``.
    """
    if "theta_offset_deg" not in table:
        raise LibraryError("a tensor library needs the column theta_offset_deg (true minus measured axis)")
    table = table.reset_index(drop=True)
    off = _wrap(table["theta_offset_deg"].to_numpy(float))
    groups = table["seed"].to_numpy()
    sigma = theta_spread(model, table, off, k, groups=groups, row_groups=groups)
    floor = max(0.1 * float(np.median(sigma)), 0.5)
    score = np.abs(off) / (sigma + floor)
    q = conformal_quantile(score, coverage)
    # Mondrian by the neighbours' own spread: where it is small (an axis the shapes keep) the
    # scores are smaller than where it is large, and one quantile would over-cover the first
    group = _theta_group(sigma)
    q_group = {g: conformal_quantile(score[group == g], coverage) for g in ("sharp", "diffuse")
               if (group == g).sum() >= MIN_THETA_GROUP}
    if len(q_group) < 2:
        q_group = {}
    qrow = np.array([q_group.get(g, q) for g in group], dtype=np.float64)
    half = np.minimum(qrow * (sigma + floor), HALF_TURN)
    cover = np.abs(off) <= half + 1e-9
    solid = (table["p0_eff"].to_numpy(float) < 3.81) & (table["e_aniso"].to_numpy(float) >= 0.1)
    cv = {"mae_theta_deg": float(np.mean(np.abs(off))), "cover_theta": float(cover.mean()),
          "width_theta_deg": float(np.mean(2 * half)),
          "mae_theta_deg_solid_aniso": float(np.mean(np.abs(off[solid]))) if solid.any() else None,
          "cover_theta_solid_aniso": float(cover[solid].mean()) if solid.any() else None,
          "n_solid_aniso": int(solid.sum())}
    return {"axis": THETA_AXIS, "k": int(k), "q": q, "q_group": q_group, "sharp_deg": SHARP_AXIS_DEG,
            "floor": floor, "cv": cv}


def _theta_group(sigma) -> np.ndarray:
    return np.where(np.asarray(sigma, dtype=np.float64) < SHARP_AXIS_DEG, "sharp", "diffuse")


def isotropy_statistic(points: Mapping[str, np.ndarray], calibration: Mapping[str, Any]) -> np.ndarray:
    """``z = e_aniso / (σ + floor)``: the point estimate of ``e_aniso`` in units of its interval normaliser.

    Parameters
    ----------
    points : mapping
        Point predictions with ``e_aniso`` and ``e_aniso_sigma``
        (:meth:`~cvtinfer.inference.model.FittedModel.predict_points`, or the ``_pred``/``_sigma``
        columns of :func:`~cvtinfer.inference.validation.cross_validate` renamed).
    calibration : mapping
        The model's interval calibration (its ``sigma_floor``).
    """
    floor = float(calibration.get("sigma_floor", {}).get("e_aniso", 0.0))
    sigma = np.asarray(points["e_aniso_sigma"], dtype=np.float64)
    return np.asarray(points["e_aniso"], dtype=np.float64) / np.maximum(sigma + floor, 1e-12)


def calibrate_isotropy(table, *, method: str, features: Sequence[str], k: int, calibration: Mapping[str, Any],
                       condition_on_e: bool = False, coverage: float = 0.90, phase_by: str = "p0_eff") -> dict:
    """The threshold of the anisotropy test, from out-of-fold predictions of the library's isotropic tissues.

    Each row's ``z`` (:func:`isotropy_statistic`) is predicted by a model that never saw its
    tissue (:func:`~cvtinfer.inference.validation.cross_validate`, grouped by tissue, the same
    folds as the intervals' calibration); the threshold is the conformal ``coverage`` quantile of
    ``z`` over the isotropic rows (``e_aniso = 0``), so that a new isotropic tissue has ``z``
    at or below it with probability at least ``coverage``. The threshold is calibrated separately
    for the rows the model calls solid and those it calls fluid (Mondrian conformal prediction
    by the predicted phase, which every answer has): isotropic fluids read larger ``z``.

    Parameters
    ----------
    table : DataFrame
        The library's training rows (one input class).
    method, features, k, calibration, condition_on_e, phase_by
        The model's settings and interval calibration (the card's ``inference`` block).
    coverage : float, default 0.90
        Share of isotropic tissues the test must leave consistent with isotropy.

    Returns
    -------
    dict
        ``{"threshold", "threshold_by_phase", "coverage", "n_isotropic", "n_isotropic_solid",
        "cv"}``: the common threshold, and one per predicted phase (``"solid"``, ``"fluid"``;
        the common one where a phase has fewer than :data:`MIN_PHASE_ISOTROPIC` isotropic rows);
        ``cv`` holds, out of fold, the share of isotropic rows whose interval reaches 0 with the
        symmetric interval alone (``iso_reads_zero_symmetric``) and with the test
        (``iso_reads_zero``, also by true phase), the share of rows with ``e_aniso >= 0.1``
        detected as anisotropic (solid and fluid) and the coverage of the ``e_aniso`` intervals
        before and after.
    """
    from cvtinfer.inference.model import P_RIGIDITY
    from cvtinfer.inference.validation import cross_validate

    table = table.reset_index(drop=True)
    if "e_aniso" not in table or "e_aniso" not in calibration.get("q", {}):
        raise LibraryError("the anisotropy test needs the target e_aniso and its interval calibration")
    # e_aniso alone (its regressor and neighbour metric do not depend on the other targets), with
    # sigma_area where the intervals' groups are read from it (cvtinfer.inference.model.interval_groups)
    targets = ("e_aniso", "sigma_area") if "sigma_area" in calibration.get("q", {}) else ("e_aniso",)
    oof = cross_validate(table, method=method, features=features, targets=targets, k=k,
                         condition_on_e=condition_on_e, calibration=calibration, phase_by=phase_by)
    z = isotropy_statistic({"e_aniso": oof["e_aniso_pred"], "e_aniso_sigma": oof["e_aniso_sigma"]}, calibration)
    y = table["e_aniso"].to_numpy(float)
    iso = y <= ISOTROPIC
    ok = iso & np.isfinite(z)
    if ok.sum() < 10:
        raise LibraryError(f"the anisotropy test needs isotropic tissues (e_aniso = 0) in the library; it has "
                           f"{int(ok.sum())} such rows")
    t = conformal_quantile(z[ok], coverage)
    # Mondrian by the predicted phase (known at prediction time): a fluid's isotropic tissues read a
    # larger z than a solid's, and one threshold for both would leave the fluids short of coverage
    pred_solid = oof["p_solid"].to_numpy(float) >= 0.5
    by_phase = {name: (conformal_quantile(z[ok & m], coverage) if (ok & m).sum() >= MIN_PHASE_ISOTROPIC else t)
                for name, m in (("solid", pred_solid), ("fluid", ~pred_solid))}
    t_row = np.where(pred_solid, by_phase["solid"], by_phase["fluid"])
    lo, hi = oof["e_aniso_low"].to_numpy(float), oof["e_aniso_high"].to_numpy(float)
    bound = float(np.nanmin(y))
    detected = (z > t_row) & (lo > bound)  # as add_tensor: the test rejects and the interval leaves the boundary
    lo_test = np.where(detected, lo, bound)
    solid = table["p0_eff"].to_numpy(float) < P_RIGIDITY
    strong = y >= 0.1

    def share(hit, m):
        return float(np.mean(hit[m])) if m.any() else None

    zero, zero_sym = lo_test <= ISOTROPIC, lo <= ISOTROPIC
    cv = {"iso_reads_zero_symmetric": share(zero_sym, iso), "iso_reads_zero": share(zero, iso),
          "iso_reads_zero_solid": share(zero, iso & solid), "iso_reads_zero_fluid": share(zero, iso & ~solid),
          "detected_aniso_ge_0.1_solid": share(detected, strong & solid),
          "detected_aniso_ge_0.1_fluid": share(detected, strong & ~solid),
          "cover_e_aniso_symmetric": float(np.mean((y >= lo - 1e-9) & (y <= hi + 1e-9))),
          "cover_e_aniso": float(np.mean((y >= lo_test - 1e-9) & (y <= hi + 1e-9)))}
    return {"threshold": t, "threshold_by_phase": by_phase, "coverage": float(coverage),
            "n_isotropic": int(ok.sum()), "n_isotropic_solid": int((ok & pred_solid).sum()), "cv": cv}


def predict_theta(lib, observables: Mapping[str, Any]) -> tuple[float, float]:
    """``(theta_deg, half_width_deg)`` of one image: the measured axis and the calibrated 90 % half width."""
    cal = tensor_block(lib)
    axis = float(observables.get(cal.get("axis", THETA_AXIS), math.nan))
    model = lib.model()
    table = lib.training_table
    off = _wrap(table["theta_offset_deg"].to_numpy(float))
    sigma = float(theta_spread(model, dict(observables), off, int(cal.get("k", 10)))[0])
    q = (cal.get("q_group") or {}).get(str(_theta_group(sigma)), cal["q"])
    half = min(float(q) * (sigma + float(cal["floor"])), HALF_TURN)
    return axis % 180.0, half


def add_tensor(res: dict, lib, observables: Mapping[str, Any]) -> dict:
    """Add ``theta_deg`` (and order ``e1 >= e2``) to an answer of a tensor library; returns ``res``.

    ``theta_deg`` is ``{"value", "low", "high"}`` in degrees: ``value`` in ``[0, 180)``, ``low``
    and ``high`` the ends of the 90 % interval around it (they may leave ``[0, 180)``: an axis
    interval is read modulo 180). When the answer is not confident, or the interval is a whole
    half turn, it is ``value ± 90``.
    """
    if "e1" in res and "e2" in res and res["e1"]["value"] < res["e2"]["value"]:
        res["e1"], res["e2"] = res["e2"], res["e1"]
    theta, half = predict_theta(lib, observables)
    if not math.isfinite(theta):
        theta, half = 0.0, HALF_TURN
    if not res.get("confident", False):
        half = HALF_TURN
    res["theta_deg"] = {"value": theta, "low": theta - half, "high": theta + half}
    ident = res.setdefault("identifiable", {})
    ident["theta_deg"] = bool(half <= THETA_IDENTIFIED)
    ea = res.get("e_aniso")
    notes = [ident["note"]] if ident.get("note") and ident["note"] != "all quantities identified by the image's geometry" else []
    test = tensor_block(lib).get("isotropy", {}).get("e_known" if "e_known" in observables else "plain")
    if ea is not None and res.get("confident", False):
        if test is not None:
            model = lib.model(condition_on_e="e_known" in observables)
            z = float(isotropy_statistic(model.predict_points(dict(observables)), model.calibration)[0])
            bound = float(model.ranges["e_aniso"][0])
            # anisotropic where the test rejects isotropy and the interval leaves the boundary;
            # otherwise the interval reaches the boundary
            t = (test.get("threshold_by_phase") or {}).get(res.get("phase"), test["threshold"])
            aniso = bool(z > float(t) and ea["low"] > bound)
            if not aniso:
                ea["low"] = min(bound, ea["low"])
        else:  # a card from before the test was calibrated
            aniso = ea["low"] > 0.02
        ident["anisotropic"] = bool(aniso)
        if not aniso:
            notes.append(f"e_aniso = {ea['value']:.3f} [{ea['low']:.3f}, {ea['high']:.3f}]: consistent with an "
                         "isotropic stretch")
    if not ident["theta_deg"]:
        notes.append(f"theta_deg: the 90 % interval is ±{half:.0f}°" + (" (no direction)" if half >= HALF_TURN else ""))
    ident["note"] = "; ".join(notes) if notes else "all quantities identified by the image's geometry"
    return res
