"""Model cards and library tables: the one schema they are checked against, reading and writing.

A library is a CSV table plus its model card (JSON: provenance, checksum, the fitted model's
settings). Both come from files a collaborator may have edited, so they are validated once,
when the library is read (:func:`validate_card`, :func:`validate_table`), against the schema
below, with an error naming the file and the field; nothing downstream (fitting, inference)
sees a value of the wrong type.

Card schema (every field optional unless the card is used to fit, see :data:`CARD_SCHEMA`):

=========================  ==========================================================
field                      value
=========================  ==========================================================
``name``, ``scene``        string (``scene`` may be null)
``protocol_hash``          16 hex digits (:meth:`sim.Scene.protocol_hash`)
``csv_sha256``             64 hex digits (SHA-256 of the CSV's bytes)
``version``                string
``area_pins_e``            boolean
``measured_phase``         string (the phase in which the scene's tissue is imaged)
``grid_drivers``           list of strings (the effects that follow the grid's e)
``grid``                   ``{"p0": [number, ...], "e": [number, ...], "seeds": int >= 1}``, with
                           ``"branch": true`` when each (p0, seed) was prepared once for every e
``views``                  list of objects ``{"name": str, number fields ...}``
``n_tissues`` ...          ``n_tissues``, ``n_rows``, ``n_failed``: int >= 0
``protocol_hash_at_build`` 16 hex digits
``inference.format``       int >= 1
``inference.method``       one of ``knn``, ``gbr``, ``trees``
``inference.k``            int in 1 .. 1000 (and at most half the training rows)
``inference.targets``      non-empty list of distinct strings, each a column of the table, finite in
                           every row (default ``e``, ``p0``, ``p0_eff``)
``inference.adequacy``     ``{"distance_threshold": number >= 0 or null, "ppc_z": number > 0,
                           "k": int in 1 .. 1000}``
``inference.features``     non-empty list of distinct strings, each a numeric column of the table
``inference.views``        list of strings, each a value of the table's ``view`` column
``inference.calibration``  ``{"q": {target: number > 0}, "sigma_floor": {target: number >= 0},
                           "q_group": {target: {group: number > 0}} (optional),
                           "distance_q99": number >= 0 or null}`` (also ``calibration_e_known``)
``inference.weights``      ``{target: [number >= 0, ...]}``, one per feature (``weights_e_known``:
                           one more, for ``e_known``)
``inference_by_input``     ``{"labels": block}``: the model of label-image inputs, a block with the
                           fields of ``inference`` (libraries whose table has an ``input`` column)
=========================  ==========================================================

Other fields (free text such as ``protocol``, measured figures such as ``end_to_end``) are kept
as they are. Numbers must be finite (JSON cannot hold NaN here).
"""

from __future__ import annotations

import json
import math
import os
import re
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from cvtinfer.errors import LibraryError
from cvtinfer.io.atomic import atomic_path
from cvtinfer.io.outputset import file_sha256
from cvtinfer.io.untrusted import read_json

__all__ = ["card_path", "file_sha256", "write_card", "read_card", "validate_card", "validate_table",
           "CARD_SCHEMA", "TABLE_COLUMNS"]

#: Columns every library table has, all numeric; the first three (the targets) finite in every row.
TABLE_COLUMNS = ("e", "p0", "p0_eff", "seed")
_TARGETS = ("e", "p0", "p0_eff")
#: Fewest rows an optional target (not e, p0, p0_eff) must have a value in to be inferred; the
#: rows without one (a shear modulus whose relaxation failed) leave only that target's fit.
MIN_FINITE = 0.8
_METHODS = ("knn", "gbr", "trees")  # == cvtinfer.inference.model.METHODS (tested)
MAX_K = 1000


def card_path(library_csv: str | os.PathLike) -> Path:
    """The model card (JSON) that belongs to a library CSV."""
    p = Path(library_csv)
    return p.with_suffix(".json")


def write_card(path: str | os.PathLike, card: Mapping[str, Any]) -> Path:
    """Write a model card atomically (JSON, sorted keys, NaN/inf refused)."""
    with atomic_path(path) as tmp:
        Path(tmp).write_text(json.dumps(card, indent=1, sort_keys=True, allow_nan=False, default=_plain) + "\n")
    return Path(path)


def _plain(v):
    if isinstance(v, (np.floating, np.integer, np.bool_)):
        return v.item()
    return v


# ------------------------------------------------------------------------------------ schema
class _Bad(Exception):
    """A field that does not fit the schema: where it is and what was expected."""

    def __init__(self, where: str, expected: str, got: Any):
        shown = repr(got)
        super().__init__(f"field {where}: expected {expected}, got {shown[:80]}{'...' if len(shown) > 80 else ''}")


Check = Callable[[Any, str], Any]


def _string(max_length: int = 10_000, pattern: str | None = None, what: str = "a string") -> Check:
    rx = re.compile(pattern) if pattern else None

    def check(v, where):
        if not isinstance(v, str) or len(v) > max_length or (rx is not None and not rx.fullmatch(v)):
            raise _Bad(where, what, v)
        return v
    return check


def _number(lo: float | None = None, *, positive: bool = False, integer: bool = False, hi: float | None = None,
            nullable: bool = False) -> Check:
    kind = "an integer" if integer else "a finite number"
    bounds = (f" > {lo:g}" if positive else f" >= {lo:g}") if lo is not None else ""
    bounds += f" and <= {hi:g}" if hi is not None else ""

    def check(v, where):
        if v is None and nullable:
            return v
        ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
        ok = ok and (not integer or float(v).is_integer())
        ok = ok and (lo is None or (v > lo if positive else v >= lo)) and (hi is None or v <= hi)
        if not ok:
            raise _Bad(where, kind + bounds + (" or null" if nullable else ""), v)
        return v
    return check


def _boolean(v, where):
    if not isinstance(v, bool):
        raise _Bad(where, "true or false", v)
    return v


def _one_of(*values: str) -> Check:
    def check(v, where):
        if v not in values:
            raise _Bad(where, f"one of {', '.join(values)}", v)
        return v
    return check


def _list(item: Check, *, min_items: int = 0, unique: bool = False, max_items: int = 1_000_000) -> Check:
    def check(v, where):
        if not isinstance(v, list) or not min_items <= len(v) <= max_items:
            raise _Bad(where, f"a list of at least {min_items} item(s)" if min_items else "a list", v)
        for i, x in enumerate(v):
            item(x, f"{where}[{i}]")
        if unique and len(set(map(str, v))) != len(v):
            raise _Bad(where, "distinct items", v)
        return v
    return check


def _object(fields: Mapping[str, Check] | None = None, *, values: Check | None = None,
            keys: tuple[str, ...] | None = None) -> Check:
    """An object whose known ``fields`` are checked (others kept), or whose every value is ``values``."""
    def check(v, where):
        if not isinstance(v, dict):
            raise _Bad(where, "an object", v)
        for k, x in v.items():
            sub = f"{where}.{k}"
            if keys is not None and k not in keys:
                raise _Bad(sub, f"a key among {', '.join(keys)}", k)
            if fields is not None and k in fields:
                fields[k](x, sub)
            elif values is not None:
                values(x, sub)
        return v
    return check


_CALIBRATION = _object({
    "q": _object(values=_number(0.0, positive=True)),
    "q_group": _object(values=_object(values=_number(0.0, positive=True))),
    "sigma_floor": _object(values=_number(0.0)),
    "distance_q99": _number(0.0, nullable=True),
})
_WEIGHTS = _object(values=_list(_number(0.0), min_items=1))
_VIEW = _object({"name": _string(200), "cell_diameter_px": _number(0.0), "snr": _number(0.0, nullable=True),
                 "blur_px": _number(0.0), "junction_width_px": _number(0.0)})
_COUNT = _number(0.0, integer=True)

#: The schema of a card's ``inference`` block (one per input class the library has a model for).
_INFERENCE = _object({
    "format": _number(1.0, integer=True),
    "method": _one_of(*_METHODS),
    "k": _number(1.0, integer=True, hi=MAX_K),
    "targets": _list(_string(200), min_items=1, unique=True),
    "adequacy": _object({"distance_threshold": _number(0.0, nullable=True), "ppc_z": _number(0.0, positive=True),
                         "k": _number(1.0, integer=True, hi=MAX_K)}),
    "features": _list(_string(200), min_items=1, unique=True),
    "views": _list(_string(200), min_items=1),
    "calibration": _CALIBRATION, "calibration_e_known": _CALIBRATION,
    "weights": _WEIGHTS, "weights_e_known": _WEIGHTS,
    "cv": _object(values=_object(values=_number(nullable=True))),
    "cv_protocol": _string(),
})

#: The card schema: field -> check (see the module docstring for the same in words).
CARD_SCHEMA: dict[str, Check] = {
    "name": _string(200),
    "scene": lambda v, where: v if v is None else _string(200)(v, where),
    "protocol_hash": _string(pattern=r"[0-9a-f]{16}", what="16 hex digits"),
    "csv_sha256": _string(pattern=r"[0-9a-f]{64}", what="64 hex digits"),
    "version": _string(100),
    "area_pins_e": _boolean,
    "measured_phase": _string(200),
    "grid_drivers": _list(_string(200)),
    "grid": _object({"p0": _list(_number(), min_items=1), "e": _list(_number(), min_items=1),
                     "seeds": _number(1.0, integer=True)}),
    "views": _list(_VIEW),
    "n_tissues": _COUNT, "n_rows": _COUNT, "n_failed": _COUNT,
    "failures": _list(_string()),
    "scene_template": _object(), "overrides": _object(),
    "protocol_hash_at_build": _string(pattern=r"[0-9a-f]{16}", what="16 hex digits"),
    "inference": _INFERENCE,
    "inference_by_input": _object({"labels": _INFERENCE}),
}


def validate_card(card: Any, *, path: str | os.PathLike | None = None) -> dict:
    """Check a model card against :data:`CARD_SCHEMA` (structure and types; the table is not needed).

    Returns
    -------
    dict
        The card, unchanged.

    Raises
    ------
    LibraryError
        Naming ``path`` and the first field that does not fit, e.g. ``field inference.k:
        expected an integer >= 1 and <= 1000, got '10'``.
    """
    if not isinstance(card, dict):
        raise LibraryError(f"model card must be a JSON object, got {type(card).__name__}", path=path)
    try:
        for name, check in CARD_SCHEMA.items():
            if name in card:
                check(card[name], name)
        blocks = [("inference", card.get("inference", {}))]
        blocks += [(f"inference_by_input.{k}", b) for k, b in (card.get("inference_by_input") or {}).items()]
        for where, inf in blocks:
            _check_references(inf, where)
    except _Bad as exc:
        raise LibraryError(f"model card does not fit the schema: {exc}", path=path) from None
    return card


def _check_references(inf: Mapping[str, Any], where: str) -> None:
    """An inference block's weights and calibrations name its targets, with one weight per feature."""
    n_feat = len(inf.get("features", ()))
    targets = inf.get("targets") or _TARGETS
    for key, extra in (("weights", 0), ("weights_e_known", 1)):
        for target, w in inf.get(key, {}).items():
            if target not in targets:
                raise _Bad(f"{where}.{key}.{target}", f"a target among {', '.join(targets)}", target)
            if n_feat and len(w) != n_feat + extra:
                raise _Bad(f"{where}.{key}.{target}", f"{n_feat + extra} weights (one per feature)",
                           f"{len(w)} weights")
    for key in ("calibration", "calibration_e_known"):
        for part in ("q", "sigma_floor", "q_group"):
            for target in inf.get(key, {}).get(part, {}):
                if target not in targets:
                    raise _Bad(f"{where}.{key}.{part}.{target}", f"a target among {', '.join(targets)}", target)


def read_card(path: str | os.PathLike) -> dict:
    """Read a model card (bounded JSON, see :mod:`cvtinfer.io.untrusted`) and validate it."""
    card = read_json(path, what="model card", error=LibraryError)
    return validate_card(card, path=path)


def validate_table(table, card: Mapping[str, Any] | None = None, *, path: str | os.PathLike | None = None,
                   card_file: str | os.PathLike | None = None) -> None:
    """Check a library table, and the card's references into it, before anything is fitted.

    The columns of :data:`TABLE_COLUMNS` must be numeric and the targets finite in every row;
    a ``view`` column, when present, holds strings. With a card: ``inference.features`` must
    be numeric columns with finite values in most training rows, ``inference.views`` values of
    the ``view`` column, and ``inference.k`` small enough for the table.

    Raises
    ------
    LibraryError
        Naming the file (``path`` for the table, ``card_file`` for the card) and the column or field.
    """
    import pandas as pd

    missing = [c for c in TABLE_COLUMNS if c not in table]
    if missing:
        raise LibraryError(f"not a library table: lacks column(s) {', '.join(missing)}", path=path)
    for col in TABLE_COLUMNS:
        values = pd.to_numeric(table[col], errors="coerce").to_numpy(float)
        bad = ~np.isfinite(values)
        if col in _TARGETS and bad.any():
            first = int(np.flatnonzero(bad)[0])
            raise LibraryError(f"column {col!r} is not a finite number in {int(bad.sum())} of {len(values)} rows "
                               f"(first: data row {first + 1}, {table[col].iloc[first]!r}); every row needs its "
                               "truth", path=path)
    if "view" in table and not all(isinstance(v, str) for v in table["view"]):
        raise LibraryError("column 'view' must hold view names (text) in every row", path=path)
    if "input" in table:
        odd = sorted(set(map(str, table["input"])) - {"raw", "labels", "network"})
        if odd:
            raise LibraryError(f"column 'input' must be raw, labels or network in every row, found "
                               f"{', '.join(map(repr, odd[:3]))}", path=path)
    inf = (card or {}).get("inference") or {}
    where = card_file if card_file is not None else path
    for i, col in enumerate(inf.get("targets", ())):
        if col not in table:
            raise LibraryError(f"model card field inference.targets[{i}] names column {col!r}, which the table "
                               "lacks", path=where)
        values = pd.to_numeric(table[col], errors="coerce").to_numpy(float)
        # the default targets are known for every tissue; an optional one may be unmeasured for a
        # few (a shear modulus whose relaxation failed: NaN, and its reason in rigidity_error)
        ok = np.isfinite(values).all() if col in _TARGETS else np.isfinite(values).mean() >= MIN_FINITE
        if not ok:
            raise LibraryError(f"column {col!r} (a target, model card field inference.targets[{i}]) is not a "
                               f"finite number in {int((~np.isfinite(values)).sum())} of {len(values)} rows",
                               path=path)
    views = inf.get("views")
    if views and "view" in table:
        unknown = sorted(set(views) - set(table["view"]))
        if unknown:
            raise LibraryError(f"model card field inference.views names view(s) {', '.join(map(repr, unknown))} "
                               f"that the table lacks (it has {', '.join(sorted(set(table['view'])))})", path=where)
    from cvtinfer.inference.features import DERIVED, table_matrix

    rows = table[table["view"].isin(views)] if views and "view" in table else table
    for i, f in enumerate(inf.get("features", ())):
        if f not in rows and not (f in DERIVED and DERIVED[f][0] in rows):
            raise LibraryError(f"model card field inference.features[{i}] names column {f!r}, "
                               "which the table lacks", path=where)
        v = table_matrix(rows, [f])[:, 0]
        if np.isinf(v).any() or np.isfinite(v).sum() < max(1, len(v) // 2):
            raise LibraryError(f"column {f!r} (model card field inference.features[{i}]) is not a finite "
                               f"number in {int((~np.isfinite(v)).sum())} of {len(v)} rows", path=path)
    for field, k in (("inference.k", inf.get("k")), ("inference.adequacy.k", (inf.get("adequacy") or {}).get("k"))):
        if k is not None and len(rows) < 2 * int(k):
            raise LibraryError(f"model card field {field} = {k} needs at least {2 * int(k)} library rows; "
                               f"the table has {len(rows)}", path=where)
