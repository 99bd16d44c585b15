"""Finishing a library: everything the model card stores so that no later process recomputes it.

:func:`finalize` chooses the features and targets, calibrates the intervals (conformal, from
grouped out-of-fold predictions), stores the neighbour-metric weights, calibrates the adequacy
test on held-out library tissues and records the cross-validated accuracy. The fitted trees are
written beside the library by :meth:`~cvtinfer.inference.library.Library.save`.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np
import pandas as pd

from cvtinfer.inference.card import MIN_FINITE
from cvtinfer.inference.features import select_features
from cvtinfer.inference.model import OPTIONAL_TARGETS, PHASE_DEFINITIONS, TARGETS

__all__ = ["finalize", "default_targets", "INFERENCE_FORMAT"]

#: Version of the card's ``inference`` block (2: targets, adequacy).
INFERENCE_FORMAT = 2


def default_targets(table) -> tuple:
    """e, p0, p0_eff, plus each optional target the table varies (``sigma_area``, ``sigma_p0``)
    and ``shear_modulus`` where it was measured for at least :data:`MIN_FINITE` of the rows."""
    extra = []
    for t in OPTIONAL_TARGETS:
        if t in table:
            v = pd.to_numeric(table[t], errors="coerce").to_numpy(float)
            if np.isfinite(v).mean() >= MIN_FINITE and np.nanstd(v) > 1e-9:
                extra.append(t)
    return (*TARGETS, *extra)


def finalize(lib, *, method: str | None = None, k: int | None = None, targets: Sequence[str] | None = None) -> dict:
    """The ``inference`` block of ``lib``'s card (see the module docstring)."""
    from cvtinfer.inference.adequacy import Adequacy
    from cvtinfer.inference.validation import calibrate_intervals, cross_validate, summarize_errors

    inf = dict(lib.card.get("inference", {}))
    inf["format"] = INFERENCE_FORMAT
    inf["method"] = method or inf.get("method", "knn")
    inf["k"] = int(k or inf.get("k", 10))
    table = lib.training_table
    inf["targets"] = list(targets or default_targets(table))
    # a library that measured G says what solid means by G itself: with a spread of p0 between
    # cells, tissues with p0_eff above 3.81 stay rigid (docs/rigidity.md)
    inf["phase_by"] = "shear_modulus" if "shear_modulus" in inf["targets"] else "p0_eff"
    inf["phase_definition"] = PHASE_DEFINITIONS[inf["phase_by"]]
    feats = select_features(table.columns, table=table)
    # hook: a library may add observables the default selection leaves out (tensor libraries,
    # cvtinfer/inference/tensor.py: rotation-invariant anisotropy observables)
    for f in inf.get("extra_features", ()):
        v = table[f].to_numpy(float) if f in table and f not in feats else np.zeros(0)
        if v.size and np.isfinite(v).mean() > 0.95 and np.nanstd(v) > 1e-12:
            feats.append(f)
    inf["features"] = feats
    common = dict(method=inf["method"], k=inf["k"], targets=inf["targets"])
    inf["calibration"] = calibrate_intervals(table, features=feats, phase_by=inf["phase_by"], **common)
    inf["calibration_e_known"] = calibrate_intervals(table, features=[*feats, "e_known"], condition_on_e=True,
                                                     phase_by=inf["phase_by"], **common)
    for key in ("weights", "weights_e_known", "adequacy"):
        inf.pop(key, None)
    lib.card["inference"] = inf
    lib._models.clear()
    inf["weights"] = {t: list(map(float, w)) for t, w in lib.model().weights.items()}
    inf["weights_e_known"] = {t: list(map(float, w)) for t, w in lib.model(condition_on_e=True).weights.items()}
    cv = cross_validate(table, features=feats, calibration=inf["calibration"], phase_by=inf["phase_by"], **common)
    summary = summarize_errors(cv, targets=inf["targets"], phase_by=inf["phase_by"])
    inf["cv"] = {idx: {c: _finite(v) for c, v in row.items()} for idx, row in summary.to_dict("index").items()}
    inf["cv_protocol"] = "4 folds by seed, tissues dealt to folds at random (all views of a tissue in one fold), image views only"
    model = lib.model()
    adequacy = Adequacy.fit(table, model.features, targets=model.targets, k=10)
    inf["adequacy"] = adequacy.calibrate(table, cv)
    lib.card["inference"] = inf
    lib._models.clear()
    if isinstance(lib.card.get("tensor"), dict):  # hook: the axis of a stretch-tensor library
        from cvtinfer.inference.tensor import calibrate_theta

        lib.card["tensor"] = calibrate_theta(table, lib.model(), k=inf["k"])
    return inf


def _finite(v):
    v = float(v)
    return v if math.isfinite(v) else None
