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
  left out) exactly as the scalar intervals are. Where the neighbours' offsets are spread over
  all angles (an isotropic tissue, a fluid that forgot its stretch) the interval is the whole
  half turn and θ is reported as not identified.
* ``e1 >= e2`` is kept: should the point estimates cross (near isotropy, where the two are one
  number), the larger is reported as ``e1``.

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

__all__ = ["TENSOR_TARGETS", "TENSOR_FEATURES", "THETA_AXIS", "theta_spread", "calibrate_theta", "predict_theta",
           "add_tensor", "is_tensor_library"]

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


def is_tensor_library(lib) -> bool:
    """Whether a library infers the stretch tensor (its card has a ``tensor`` block)."""
    return isinstance(lib.card.get("tensor"), Mapping)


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
        ``{"axis", "k", "q", "floor", "cv": {...}}`` for the card's ``tensor`` block; ``cv`` holds
        the out-of-fold MAE of θ and the coverage of its intervals, overall and on solid tissues
        with ``e_aniso >= 0.1``.
    """
    if "theta_offset_deg" not in table:
        raise LibraryError("a tensor library needs the column theta_offset_deg (true minus measured axis)")
    table = table.reset_index(drop=True)
    off = _wrap(table["theta_offset_deg"].to_numpy(float))
    groups = table["seed"].to_numpy()
    sigma = theta_spread(model, table, off, k, groups=groups, row_groups=groups)
    floor = max(0.1 * float(np.median(sigma)), 0.5)
    score = np.abs(off) / (sigma + floor)
    n = len(score)
    level = min(1.0, math.ceil((n + 1) * coverage) / n)
    q = float(np.quantile(score, level))
    half = np.minimum(q * (sigma + floor), HALF_TURN)
    cover = np.abs(off) <= half + 1e-9
    solid = (table["p0_eff"].to_numpy(float) < 3.81) & (table["e_aniso"].to_numpy(float) >= 0.1)
    cv = {"mae_theta_deg": float(np.mean(np.abs(off))), "cover_theta": float(cover.mean()),
          "width_theta_deg": float(np.mean(2 * half)),
          "mae_theta_deg_solid_aniso": float(np.mean(np.abs(off[solid]))) if solid.any() else None,
          "cover_theta_solid_aniso": float(cover[solid].mean()) if solid.any() else None,
          "n_solid_aniso": int(solid.sum())}
    return {"axis": THETA_AXIS, "k": int(k), "q": q, "floor": floor, "cv": cv}


def predict_theta(lib, observables: Mapping[str, Any]) -> tuple[float, float]:
    """``(theta_deg, half_width_deg)`` of one image: the measured axis and the calibrated 90 % half width."""
    cal = lib.card["tensor"]
    axis = float(observables.get(cal.get("axis", THETA_AXIS), math.nan))
    model = lib.model()
    table = lib.training_table
    off = _wrap(table["theta_offset_deg"].to_numpy(float))
    sigma = float(theta_spread(model, dict(observables), off, int(cal.get("k", 10)))[0])
    half = min(float(cal["q"]) * (sigma + float(cal["floor"])), HALF_TURN)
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
    if ea is not None and res.get("confident", False):
        aniso = ea["low"] > 0.02
        ident["anisotropic"] = bool(aniso)
        if not aniso:
            notes.append(f"e_aniso = {ea['value']:.3f} [{ea['low']:.3f}, {ea['high']:.3f}]: consistent with an "
                         "isotropic stretch")
    if not ident["theta_deg"]:
        notes.append(f"theta_deg: the 90 % interval is ±{half:.0f}°" + (" (no direction)" if half >= HALF_TURN else ""))
    ident["note"] = "; ".join(notes) if notes else "all quantities identified by the image's geometry"
    return res
