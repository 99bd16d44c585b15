"""Calibration libraries: the table of simulated tissues, its model card, and inference from it.

A library is a CSV table, one row per measured simulated tissue (``scene, p0, e, seed, view,
n_cells``, every observable, ``version``, ``scene_hash`` ...), plus a model card
``<name>.json`` (grid, seeds, protocol, cost, cross-validated accuracy, the CSV's SHA-256, and
the few numbers that calibrate the intervals). The inference model is refitted from the table
when first used -- nothing is unpickled.

Examples
--------
>>> from cvtinfer.inference.library import Library
>>> Library.available()  # doctest: +SKIP
['cyclic', 'static']
>>> lib = Library.load("static")  # doctest: +SKIP
>>> lib.infer({"mean_p": 3.95, "var_p": 0.01, ...})["phase"]  # doctest: +SKIP
'fluid'
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from cvtinfer.errors import InputError, LibraryError
from cvtinfer.inference.card import card_path, file_sha256, write_card
from cvtinfer.io.atomic import atomic_path

__all__ = ["Library", "cache_dir", "shipped_card", "scene_cache_path", "DEFAULT_GRID", "missing_scene_library"]

#: Grid of a library built on demand for a scene TOML (see ``docs/library.md``).
DEFAULT_GRID = {"p0": "3.7:4.7:0.1", "e": "0:0.5:0.1", "seeds": 2}
#: Interval width, as a fraction of the library's range, below which a quantity counts as identified.
IDENTIFIED_WIDTH = 0.4


def cache_dir() -> Path:
    """Where libraries built for scene files are cached (``$CVTINFER_CACHE`` or ``~/.cache/cvtinfer``)."""
    root = os.environ.get("CVTINFER_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "cvtinfer")
    return Path(root) / "libraries"


def _models_dir():
    from importlib.resources import files

    return files("cvtinfer.models")


def shipped_card(name: str) -> dict:
    """The model card of a shipped library (``{}`` if it cannot be read)."""
    try:
        card = json.loads((_models_dir() / f"{name}.json").read_text())
    except (OSError, ValueError):
        return {}
    return card if isinstance(card, dict) else {}


class Library:
    """A calibration library and the model fitted on it.

    Parameters
    ----------
    table : pandas.DataFrame
        One row per measured tissue.
    card : dict, optional
        Model card.
    name : str, optional
        Name shown in inference results (default: the card's name).
    """

    def __init__(self, table, card: Mapping[str, Any] | None = None, *, name: str | None = None):
        import pandas as pd

        if not isinstance(table, pd.DataFrame):
            raise LibraryError(f"a library table must be a pandas DataFrame, got {type(table).__name__}")
        for col in ("p0", "e", "p0_eff", "seed"):
            if col not in table:
                raise LibraryError(f"library table lacks column {col!r}")
        self.table = table
        self.card = dict(card or {})
        self.name = name or self.card.get("name") or "library"
        self._models: dict[bool, Any] = {}
        self.path: Path | None = None  # the CSV it was read from (tree files live beside it)

    # -- loading ----------------------------------------------------------------------------
    @staticmethod
    def available() -> list[str]:
        """Names of the shipped libraries."""
        return sorted(p.name[:-4] for p in _models_dir().iterdir() if p.name.endswith(".csv"))

    @classmethod
    def load(cls, source: str | os.PathLike = "static") -> "Library":
        """Load a shipped library by name, a library CSV, or the library of a scene TOML.

        Parameters
        ----------
        source : str or os.PathLike
            A shipped name (see :meth:`available`), a path to a library ``.csv`` (its card
            ``.json`` beside it is read if present), or a scene ``.toml``: its library is looked
            up by the scene's protocol hash among the shipped libraries, then in :func:`cache_dir`
            (:func:`cvtinfer.calibration.on_demand.library_for_scene` builds one that is missing).

        Raises
        ------
        LibraryError
            Unknown name (listing the valid ones), a CSV whose checksum disagrees with its card,
            or a scene without a built library (giving the command that builds it).

        Examples
        --------
        >>> Library.load("no-such-library")
        Traceback (most recent call last):
        ...
        cvtinfer.errors.LibraryError: no shipped library 'no-such-library'; valid names: cyclic, quench, static; or pass a library .csv or a scene .toml
        """
        text = os.fspath(source)
        if text.endswith(".toml"):
            found = cls.find_for_scene(text)
            if found is None:
                raise LibraryError(missing_scene_library(text), path=text)
            return found
        names = cls.available()
        # A shipped name wins over a file or folder that happens to carry it in the working dir.
        if text not in names and (text.endswith(".csv") or os.sep in text or os.path.exists(text)):
            if os.path.isdir(text):
                raise LibraryError("is a folder; expected a library .csv, a scene .toml or a shipped name", path=text)
            return cls.read(text)
        if text not in names:
            raise LibraryError(
                f"no shipped library {text!r}; valid names: {', '.join(names) or '(none shipped)'}; "
                f"or pass a library .csv or a scene .toml"
            )
        res = _models_dir() / f"{text}.csv"
        from importlib.resources import as_file

        with as_file(res) as path:
            return cls.read(path)

    @classmethod
    def find_for_scene(cls, scene_path: str | os.PathLike) -> "Library | None":
        """The library built from a scene file's protocol: a shipped one, else one in :func:`cache_dir`.

        Returns ``None`` when there is none (build it with ``cvtinfer calibrate``).
        """
        scene = _read_scene(scene_path)
        key = scene.protocol_hash()
        for name in cls.available():
            if shipped_card(name).get("protocol_hash") == key:
                return cls.load(name)
        target = scene_cache_path(scene)
        return cls.read(target) if target.exists() else None

    @classmethod
    def read(cls, path: str | os.PathLike, *, verify: bool = True) -> "Library":
        """Read a library CSV and the card next to it; check the card's checksum.

        Raises
        ------
        LibraryError
            If the file is missing, not a library table, or its SHA-256 disagrees with the card.
        """
        import pandas as pd

        path = Path(path)
        if not path.exists():
            raise LibraryError("library file not found", path=path)
        try:
            table = pd.read_csv(path)
        except (pd.errors.ParserError, UnicodeDecodeError, pd.errors.EmptyDataError) as exc:
            raise LibraryError(f"not a library table (CSV): {exc}", path=path) from None
        card: dict[str, Any] = {"name": path.stem}
        cpath = card_path(path)
        if cpath.exists():
            try:
                card = json.loads(cpath.read_text())
            except (json.JSONDecodeError, UnicodeDecodeError) as exc:  # a flipped bit: not UTF-8 (fuzz)
                raise LibraryError(f"model card is not valid JSON: {exc}", path=cpath) from None
            if not isinstance(card, dict):
                raise LibraryError(f"model card must be a JSON object, got {type(card).__name__}", path=cpath)
            want = card.get("csv_sha256")
            if verify and want and file_sha256(path) != want:
                raise LibraryError(
                    f"checksum {file_sha256(path)[:12]}... disagrees with the model card's {want[:12]}...; "
                    f"the table was edited or the card belongs to another build",
                    path=path,
                )
        missing = [c for c in ("p0", "e", "p0_eff", "seed") if c not in table]
        if missing:
            raise LibraryError(f"not a library table: lacks column(s) {', '.join(missing)}", path=path)
        lib = cls(table, card, name=card.get("name", path.stem))
        lib.path = path
        return lib

    def save(self, path: str | os.PathLike) -> Path:
        """Write the table (CSV), the card (JSON, with the new checksum) and the fitted trees
        (``<stem>.plain.trees.npz``, ``<stem>.e_known.trees.npz``), each atomically."""
        path = Path(path)
        with atomic_path(path) as tmp:
            self.table.to_csv(tmp, index=False)
        self.card["csv_sha256"] = file_sha256(path)
        self.card.setdefault("name", path.stem)
        write_card(card_path(path), self.card)
        self.path = path
        self.save_trees()
        return path

    def save_trees(self) -> list[Path]:
        """Write the fitted trees of both models (plain and conditioned on e) beside the library's
        CSV, so that no later process fits them (nothing to write for ``method="knn"``)."""
        from cvtinfer.inference.store import write_trees

        if self.path is None:
            raise LibraryError("this library was not read from or saved to a file; save() it first")
        written = []
        if self.card.get("inference", {}).get("method", "knn") != "knn":
            for condition_on_e in (False, True):
                trees = self.model(condition_on_e=condition_on_e).trees()
                key, places = self._tree_files(self.training_table, self._fit_settings(condition_on_e))
                written.append(write_trees(places[0], trees, key))
        return written

    # -- the model --------------------------------------------------------------------------
    @property
    def training_table(self):
        """The rows the model is fitted on (the card's ``inference.views``; by default every image view)."""
        views = self.card.get("inference", {}).get("views")
        t = self.table
        if "view" in t:
            t = t[t["view"].isin(views)] if views else t[t["view"] != "exact"]
            if len(t) == 0:
                t = self.table
        return t.reset_index(drop=True)

    def model(self, *, condition_on_e: bool = False):
        """The :class:`~cvtinfer.inference.model.FittedModel` (built once per library object).

        Its trees are read from the library's tree file (beside the CSV, else in the user cache)
        when one matches this table and these settings; only otherwise are they fitted, and then
        written to the user cache, so no later process fits them again.
        """
        from cvtinfer.inference.model import fit_model

        if condition_on_e not in self._models:
            inf = self.card.get("inference", {})
            suffix = "_e_known" if condition_on_e else ""
            settings = self._fit_settings(condition_on_e)
            table = self.training_table
            trees = self._stored_trees(table, settings) if settings["method"] != "knn" else None
            model = fit_model(table, **settings, calibration=inf.get("calibration" + suffix),
                              weights=inf.get("weights" + suffix), trees=trees)
            if trees is None and model.trees():
                self._store_trees(table, settings, model.trees())
            self._models[condition_on_e] = model
        return self._models[condition_on_e]

    def _fit_settings(self, condition_on_e: bool) -> dict:
        inf = self.card.get("inference", {})
        return dict(method=inf.get("method", "knn"), k=int(inf.get("k", 10)),
                    features=_features(inf, condition_on_e), condition_on_e=condition_on_e)

    def _tree_files(self, table, settings) -> tuple[str, list[Path]]:
        from cvtinfer.inference.store import fingerprint, tree_cache_dir

        key = fingerprint(table, settings)
        tag = "e_known" if settings["condition_on_e"] else "plain"
        places = [self.path.with_name(f"{self.path.stem}.{tag}.trees.npz")] if self.path is not None else []
        return key, places + [tree_cache_dir() / f"{key}.trees.npz"]

    def _stored_trees(self, table, settings):
        from cvtinfer.inference.store import read_trees

        key, places = self._tree_files(table, settings)
        for place in places:
            trees = read_trees(place, key)
            if trees is not None:
                return trees
        return None

    def _store_trees(self, table, settings, trees) -> None:
        from cvtinfer.inference.store import write_trees

        key, places = self._tree_files(table, settings)
        try:
            write_trees(places[-1], trees, key)
        except OSError:  # an unwritable cache only costs the next process a refit
            pass

    def finalize_card(self, *, method: str | None = None, k: int | None = None) -> dict:
        """Fit, calibrate the intervals and cross-validate; store all of it in the card.

        Returns
        -------
        dict
            The card's ``inference`` block (method, k, features, calibrations, CV accuracy).
        """
        from cvtinfer.inference.model import calibrate_intervals, cross_validate, select_features, summarize_errors

        inf = dict(self.card.get("inference", {}))
        inf["method"] = method or inf.get("method", "knn")
        inf["k"] = int(k or inf.get("k", 10))
        table = self.training_table
        feats = select_features(table.columns, table=table)
        inf["features"] = feats
        inf["calibration"] = calibrate_intervals(table, method=inf["method"], features=feats, k=inf["k"])
        inf["calibration_e_known"] = calibrate_intervals(table, method=inf["method"], features=[*feats, "e_known"],
                                                         k=inf["k"], condition_on_e=True)
        inf.pop("weights", None)
        inf.pop("weights_e_known", None)
        self.card["inference"] = inf
        self._models.clear()
        inf["weights"] = {t: list(map(float, w)) for t, w in self.model().weights.items()}
        inf["weights_e_known"] = {t: list(map(float, w)) for t, w in self.model(condition_on_e=True).weights.items()}
        cv = cross_validate(table, method=inf["method"], features=feats, k=inf["k"], calibration=inf["calibration"])
        summary = summarize_errors(cv)
        inf["cv"] = {idx: {c: _finite(v) for c, v in row.items()} for idx, row in summary.to_dict("index").items()}
        inf["cv_protocol"] = "GroupKFold by seed (all views of a tissue in one fold), image views only"
        self.card["inference"] = inf
        self._models.clear()
        return inf

    # -- inference --------------------------------------------------------------------------
    def infer(self, observables: Mapping[str, Any], *, reference_area: float | None = None,
              pixel_size: float | None = None) -> dict:
        """Infer e, p0, p0_eff and the phase from one image's observables.

        Parameters
        ----------
        observables : mapping
            ``cvtinfer.observables.summary.measure`` output for the image.
        reference_area : float, optional
            Mean unstretched cell area (µm²) from a control. With ``pixel_size`` it pins the
            stretch, ``e = sqrt(A_mean / A_ref) - 1``, for scenes whose images are taken stretched
            (static); p0 and p0_eff are then inferred given that e.
        pixel_size : float, optional
            Pixel size in µm (needed with ``reference_area`` when the observables are in pixels).

        Returns
        -------
        dict
            ``scene, library, e, p0, p0_eff`` (each ``{"value", "low", "high"}``, 90 % interval),
            ``phase`` ("solid" | "fluid"), ``p_solid``, ``in_distribution``,
            ``why_out_of_distribution``, ``identifiable`` (per quantity, with a note) and
            ``e_source`` ("geometry" | "reference_area").

        Raises
        ------
        InputError
            If ``reference_area`` is not positive or the observables lack the mean cell area it needs.
        """
        obs = dict(observables)
        e_pinned = None
        if reference_area is not None:
            e_pinned = self._stretch_from_area(obs, reference_area, pixel_size)
            model = self.model(condition_on_e=True)
            obs["e_known"] = e_pinned[0]
        else:
            model = self.model()
        pred = model.predict(obs).iloc[0]
        in_dist, why = model.domain(obs, nn_distance=float(pred["nn_distance"]))
        n = obs.get("n_cells")
        if n is not None and np.isfinite(float(n)) and float(n) < 30:
            in_dist = False
            why = "; ".join(filter(None, [f"only {int(n)} interior cells (need >= 30)", why]))
        res: dict[str, Any] = {"scene": self.card.get("scene"), "library": self.name}
        for t in ("e", "p0", "p0_eff"):
            res[t] = {"value": float(pred[t]), "low": float(pred[f"{t}_low"]), "high": float(pred[f"{t}_high"])}
        if e_pinned is not None:
            res["e"] = {"value": e_pinned[0], "low": e_pinned[1], "high": e_pinned[2]}
        res["phase"] = str(pred["phase"])
        res["p_solid"] = float(pred["p_solid"])
        res["in_distribution"] = bool(in_dist)
        res["why_out_of_distribution"] = why
        res["identifiable"] = self._identifiable(res, model, pinned=e_pinned is not None)
        res["e_source"] = "reference_area" if e_pinned is not None else "geometry"
        return res

    @property
    def area_pins_e(self) -> bool:
        """Whether a control's mean cell area pins e in this library's scene: the card's
        ``area_pins_e``, else the meaning of the card's scene template (:meth:`sim.Scene.meaning`),
        else False (never guessed from the scene's name)."""
        if isinstance(self.card.get("area_pins_e"), bool):
            return self.card["area_pins_e"]
        template = self.card.get("scene_template")
        if isinstance(template, dict):
            import sim

            try:
                return sim.Scene.from_dict(template).meaning().area_pins_e
            except (sim.SceneError, TypeError, ValueError):
                return False
        return False

    def _stretch_from_area(self, obs: dict, reference_area: float, pixel_size: float | None):
        ref = float(reference_area)
        if not (math.isfinite(ref) and ref > 0):
            raise InputError(f"reference_area must be a positive area in µm², got {reference_area!r}")
        if not self.area_pins_e:
            raise InputError(
                f"in scene {self.card.get('scene')!r} the imaged tissue is not stretched by the applied e "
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
        rel = 1.645 * cv / math.sqrt(n)  # 90 % of the sampling error of the mean area
        value = math.sqrt(a / ref) - 1.0
        return value, math.sqrt(a * max(1.0 - rel, 1e-6) / ref) - 1.0, math.sqrt(a * (1.0 + rel) / ref) - 1.0

    def _identifiable(self, res: dict, model, *, pinned: bool) -> dict:
        out: dict[str, Any] = {}
        notes = []
        for t in ("e", "p0", "p0_eff"):
            lo, hi = model.ranges[t]
            span = (hi - lo) or 1.0
            width = res[t]["high"] - res[t]["low"]
            out[t] = bool(width <= IDENTIFIED_WIDTH * span)
            if not out[t]:
                notes.append(f"{t}: the 90 % interval spans {100 * width / span:.0f} % of the library's range")
        if pinned:
            out["e"] = True
            notes.append("e: pinned by the reference area")
        out["phase"] = bool(res["p_solid"] <= 0.1 or res["p_solid"] >= 0.9)
        if not out["phase"]:
            notes.append(f"phase: p_solid = {res['p_solid']:.2f}, near the transition")
        # The classifier and the p0_eff regression are fitted separately; where they disagree
        # about which side of 3.81 the tissue lies, or p0_eff's interval straddles it, the phase
        # is not settled by the image, whatever p_solid says.
        from cvtinfer.inference.model import P_RIGIDITY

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


def scene_cache_path(scene) -> Path:
    """Where the library of a :class:`sim.Scene`'s protocol is cached."""
    return cache_dir() / f"{scene.name}-{scene.protocol_hash()}.csv"


def _read_scene(path: str | os.PathLike):
    import sim

    try:
        return sim.Scene.from_toml(path)
    except sim.SceneError as exc:
        raise LibraryError(str(exc)) from None


def missing_scene_library(scene_path: str) -> str:
    """The error message for a scene file whose library has not been built (with the command to build it)."""
    g = DEFAULT_GRID
    scene = _read_scene(scene_path)
    return (f"no library built yet for scene {scene.name!r} (protocol {scene.protocol_hash()}); build it with "
            f"`cvtinfer calibrate --scene {scene_path} --p0 {g['p0']} --e {g['e']} --seeds {g['seeds']} "
            f"--out {scene_cache_path(scene)}`")


def _features(inf: Mapping[str, Any], condition_on_e: bool):
    feats = inf.get("features")
    if feats is None:
        return None
    return [*feats, "e_known"] if condition_on_e else list(feats)


def _finite(v):
    v = float(v)
    return v if math.isfinite(v) else None
