"""One image's answer: the inferred quantities, whether they are identified, and whether the
model can back them at all.

:func:`infer` is what :meth:`cvtinfer.inference.library.Library.infer` returns. An answer is
*confident* only when the image is among the library's tissues (:mod:`~cvtinfer.inference.adequacy`:
joint distance and posterior predictive check), has enough cells, and every feature is in range.
An answer that is not confident keeps its point values but reports the library's whole range as
its interval (``model_interval`` keeps what the model said): it must not look confident.
"""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from cvtinfer.errors import InputError
from cvtinfer.inference.model import G_SOLID, P_RIGIDITY, PHASE_DEFINITIONS

__all__ = ["infer", "stretch_from_area", "area_error_quantiles", "IDENTIFIED_WIDTH", "MIN_CELLS"]

#: Interval width, as a fraction of the library's range, below which a quantity counts as identified.
IDENTIFIED_WIDTH = 0.4
#: Fewest interior cells an image needs for a confident answer.
MIN_CELLS = 30


def infer(lib, observables: Mapping[str, Any], *, reference_area: float | None = None,
          pixel_size: float | None = None) -> dict:
    """The answer of library ``lib`` for one image's observables (see the module docstring).

    Returns
    -------
    dict
        ``scene, library``, every target (``e, p0, p0_eff`` and any the library adds, each
        ``{"value", "low", "high"}``, 90 % interval), ``phase``, ``p_solid``,
        ``phase_definition`` (what solid means: rigid by the shear modulus where the library
        measured it, else ``p0_eff < 3.81``), ``in_distribution``,
        ``why_out_of_distribution``, ``adequacy`` (:meth:`Adequacy.assess`), ``confident``,
        ``identifiable`` (per quantity, with a note) and ``e_source``.
    """
    obs = dict(observables)
    e_pinned = None
    if reference_area is not None:
        # the front end's area error differs between solids and fluids: take the phase the image
        # shows (the plain model's), or both where it is not clear
        p = float(lib.model().predict_points(obs)["p_solid"][0])
        phase = True if p >= 0.9 else False if p <= 0.1 else None
        e_pinned = stretch_from_area(lib, obs, reference_area, pixel_size, solid=phase)
        model = lib.model(condition_on_e=True)
        obs["e_known"] = e_pinned[0]
    else:
        model = lib.model()
    pred = model.predict(obs).iloc[0]
    res: dict[str, Any] = {"scene": lib.card.get("scene"), "library": lib.name}
    for t in model.targets:
        res[t] = {"value": float(pred[t]), "low": float(pred[f"{t}_low"]), "high": float(pred[f"{t}_high"])}
    if e_pinned is not None:
        res["e"] = {"value": e_pinned[0], "low": e_pinned[1], "high": e_pinned[2]}
    res["phase"] = str(pred["phase"])
    res["p_solid"] = float(pred["p_solid"])
    res["phase_definition"] = PHASE_DEFINITIONS[model.phase_by]

    in_range, why = model.domain(obs)
    reasons = [why] if why else []
    n = obs.get("n_cells")
    few = n is not None and np.isfinite(float(n)) and float(n) < MIN_CELLS
    if few:
        reasons.insert(0, f"only {int(n)} interior cells (need >= {MIN_CELLS})")
    adequacy = lib.adequacy().assess(obs, {t: res[t] for t in model.targets})
    far = adequacy["distance"] > adequacy["distance_threshold"]
    if far:
        reasons.append(f"its observables combine as no library tissue's do (distance {adequacy['distance']:.2f}, "
                       f"library tissues within {adequacy['distance_threshold']:.2f})")
    outside = adequacy["outside_envelope"]
    for name, o in list(outside.items())[:2]:
        reasons.append(f"{name} = {o['value']:.3g} is outside every library tissue's ({o['low']:.3g} to {o['high']:.3g})")
    res["in_distribution"] = bool(in_range and not few and not far and not outside)
    res["why_out_of_distribution"] = "; ".join(reasons) if reasons else None
    res["adequacy"] = adequacy
    res["confident"] = bool(res["in_distribution"] and adequacy["ok"])
    if not res["confident"]:
        for t in model.targets:
            if t == "e" and e_pinned is not None:
                continue
            lo, hi = model.ranges[t]
            res[t]["model_interval"] = [res[t]["low"], res[t]["high"]]
            res[t]["low"], res[t]["high"] = min(lo, res[t]["value"]), max(hi, res[t]["value"])
    res["identifiable"] = _identifiable(res, model, pinned=e_pinned is not None)
    res["e_source"] = "reference_area" if e_pinned is not None else "geometry"
    if isinstance(lib.card.get("tensor"), Mapping):  # hook: stretch-tensor libraries add theta_deg
        from cvtinfer.inference.tensor import add_tensor

        add_tensor(res, lib, obs)
    return res


def stretch_from_area(lib, obs: Mapping[str, Any], reference_area: float, pixel_size: float | None, *,
                      solid: bool | None = None):
    """``(e, low, high)`` from the image's mean cell area and a control's (``e = sqrt(A / A_ref) - 1``).

    The 90 % interval holds the sampling error of the image's mean area and the front end's
    error of a mean area measured on the library's own renders (:func:`area_error_quantiles`,
    over the library's solid or fluid tissues when ``solid`` says which the image is).

    Raises
    ------
    InputError
        If the scene's images are not taken at the applied stretch, or an input is missing or
        not positive.
    """
    ref = float(reference_area)
    if not (math.isfinite(ref) and ref > 0):
        raise InputError(f"reference_area must be a positive area in µm², got {reference_area!r}")
    if not lib.area_pins_e:
        raise InputError(
            f"in scene {lib.card.get('scene')!r} the imaged tissue is not stretched by the applied e "
            f"(e.g. cyclic stretch ends unstretched, a quench does not stretch), so a reference area "
            f"does not pin e; omit --reference-area"
        )
    area = obs.get("mean_area")
    if area is None or not math.isfinite(float(area)):
        raise InputError("the observables carry no finite 'mean_area' (mean interior cell area), "
                         "which --reference-area needs")
    if pixel_size is None:
        raise InputError("--reference-area needs --pixel-size (µm per pixel) to convert the image's cell areas")
    px = float(pixel_size)
    if not (math.isfinite(px) and px > 0):
        raise InputError(f"pixel_size must be positive (µm per pixel), got {pixel_size!r}")
    a = float(area) * px * px
    n = max(float(obs.get("n_cells", 1) or 1), 1.0)
    cv = float(obs.get("area_cv", 0.0) or 0.0)
    rel = 1.645 * cv / math.sqrt(n)  # 90 % of the sampling error of the mean area (in log area)
    # and the front end's own error of the mean area, as the library's renders measured it
    # (segmentation merges and splits cells in raw images): log(measured / true) 5 %, 95 %
    below, above = area_error_quantiles(lib, solid=solid)
    log_lo = -math.sqrt(max(above, 0.0) ** 2 + rel ** 2)  # the true area can be this much smaller ...
    log_hi = math.sqrt(min(below, 0.0) ** 2 + rel ** 2)   # ... or this much larger than measured
    value = math.sqrt(a / ref) - 1.0
    return value, math.sqrt(a * math.exp(log_lo) / ref) - 1.0, math.sqrt(a * math.exp(log_hi) / ref) - 1.0


def area_error_quantiles(lib, *, solid: bool | None = None) -> tuple[float, float]:
    """The 5 % and 95 % quantiles of ``log(measured / true mean cell area)`` over the library's image rows.

    ``solid`` restricts them to the library's solid (True) or fluid (False) tissues, by its own
    phase definition: raw segmentation errs far more on a fluid's irregular cells (static
    library, raw: −0.05 to +0.05 in solids, −0.36 to +0.30 in fluids).

    A render's true mean cell area in pixels is ``π d² / 4`` (``d``: its ``cell_diameter_px``,
    the renderer's scale); ``mean_area`` is what the front end measured on it, for this
    library's input kind. ``(0, 0)`` for a library without image rows (only the sampling error
    of the mean then enters the reference-area interval).
    """
    t = lib.training_table
    if not {"mean_area", "cell_diameter_px"} <= set(t.columns):
        return 0.0, 0.0
    d = t["cell_diameter_px"].to_numpy(float)
    a = t["mean_area"].to_numpy(float)
    ok = np.isfinite(d) & np.isfinite(a) & (d > 0) & (a > 0)
    if solid is not None:
        from cvtinfer.inference.model import solid_labels

        phase = solid_labels(t, lib.model().phase_by)
        ok &= phase == (1.0 if solid else 0.0)
    if ok.sum() < 20:
        return 0.0, 0.0
    r = np.log(a[ok] / (math.pi * d[ok] ** 2 / 4.0))
    return float(np.quantile(r, 0.05)), float(np.quantile(r, 0.95))


def _identifiable(res: dict, model, *, pinned: bool) -> dict:
    out: dict[str, Any] = {}
    notes = []
    if not res["confident"]:
        notes.append("not backed by the model (" + (res["why_out_of_distribution"] or res["adequacy"]["verdict"])
                     + "): intervals are the library's whole range")
    for t in model.targets:
        lo, hi = model.ranges[t]
        span = (hi - lo) or 1.0
        width = res[t]["high"] - res[t]["low"]
        out[t] = bool(width <= IDENTIFIED_WIDTH * span)
        if not out[t] and res["confident"]:
            notes.append(f"{t}: the 90 % interval spans {100 * width / span:.0f} % of the library's range")
    if pinned:
        out["e"] = True
        notes.append("e: pinned by the reference area")
    out["phase"] = bool(res["confident"] and (res["p_solid"] <= 0.1 or res["p_solid"] >= 0.9))
    if res["confident"] and not out["phase"]:
        notes.append(f"phase: p_solid = {res['p_solid']:.2f}, near the transition")
    # The classifier and the regression of the quantity that defines the phase are fitted
    # separately; where they disagree about the side of the transition, the phase is not settled
    # by the image, whatever p_solid says. By p0_eff: its point on the other side, or its interval
    # straddling 3.81. By G (whose point regression of a fluid is a small number, not 0): its
    # whole interval on the other side of G_SOLID.
    if model.phase_by == "shear_modulus" and "shear_modulus" in res:
        g = res["shear_modulus"]
        solid = res["phase"] == "solid"
        disagrees = g["high"] < G_SOLID if solid else g["low"] >= G_SOLID
        if res["confident"] and disagrees:
            # neither the classifier nor the regression settles the phase, and a narrow interval
            # of G on the other side of it must not read as a measurement
            out["phase"] = False
            out["shear_modulus"] = False
            notes.append(f"phase and shear_modulus: the shear modulus [{g['low']:.3g}, {g['high']:.3g}] says "
                         f"{'fluid' if solid else 'rigid'} (rigid at G >= {G_SOLID:g}), the classifier {res['phase']} "
                         f"(p_solid {res['p_solid']:.2f}): neither is identified")
    else:
        pe = res["p0_eff"]
        straddles = pe["low"] < P_RIGIDITY < pe["high"]
        disagrees = (pe["value"] < P_RIGIDITY) != (res["phase"] == "solid")
        if out["phase"] and (straddles or disagrees):
            out["phase"] = False
            why = "disagrees with" if disagrees else "straddles"
            notes.append(f"phase: p0_eff = {pe['value']:.3f} [{pe['low']:.3f}, {pe['high']:.3f}] {why} "
                         f"the transition at {P_RIGIDITY}")
    out["note"] = "; ".join(notes) if notes else "all quantities identified by the image's geometry"
    return out
