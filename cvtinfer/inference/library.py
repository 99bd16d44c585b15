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
from typing import Any, Mapping, Sequence

import numpy as np

from cvtinfer.errors import InputError, LibraryError
from cvtinfer.inference.card import card_path, file_sha256, read_card, validate_table, write_card
from cvtinfer.io.atomic import atomic_path
from cvtinfer.io.untrusted import check_file_size, inside, path_component

__all__ = ["Library", "cache_dir", "shipped_card", "scene_cache_path", "DEFAULT_GRID", "missing_scene_library"]

#: Grid of a library built on demand for a scene TOML (see ``docs/library.md``).
DEFAULT_GRID = {"p0": "3.7:4.7:0.1", "e": "0:0.5:0.1", "seeds": 2}


def cache_dir() -> Path:
    """Where libraries built for scene files are cached (``$CVTINFER_CACHE`` or ``~/.cache/cvtinfer``)."""
    root = os.environ.get("CVTINFER_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "cvtinfer")
    return Path(root) / "libraries"


def _models_dir():
    from importlib.resources import files

    return files("cvtinfer.models")


def shipped_card(name: str) -> dict:
    """The model card of a shipped library (``{}`` if it cannot be read)."""
    from importlib.resources import as_file

    from cvtinfer.errors import CvtinferError
    from cvtinfer.inference.card import read_card

    try:
        with as_file(_models_dir() / f"{name}.json") as path:
            return read_card(path)
    except (OSError, CvtinferError):
        return {}


#: Input classes a library fits a model for, and the class that serves each kind of input.
INPUT_CLASSES = ("raw", "labels")
INPUT_OF_KIND = {"raw": "raw", "labels": "labels", "skeleton": "labels", "network": "labels"}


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
    input_kind : {"raw", "labels"}, default "raw"
        Which rows the model is fitted on, in a table with an ``input`` column: the segmented
        raw micrographs, or the label images (which also serve skeletons and networks). See
        :meth:`for_input`.
    """

    def __init__(self, table, card: Mapping[str, Any] | None = None, *, name: str | None = None,
                 input_kind: str = "raw"):
        import pandas as pd

        if not isinstance(table, pd.DataFrame):
            raise LibraryError(f"a library table must be a pandas DataFrame, got {type(table).__name__}")
        for col in ("p0", "e", "p0_eff", "seed"):
            if col not in table:
                raise LibraryError(f"library table lacks column {col!r}")
        self.table = table
        self.card = dict(card or {})
        self.name = name or self.card.get("name") or "library"
        if input_kind not in INPUT_CLASSES:
            raise LibraryError(f"input_kind must be one of {', '.join(INPUT_CLASSES)}, got {input_kind!r}")
        self.input_kind = input_kind
        self._root = self  # the library of raw inputs, which holds the others (for_input)
        self._models: dict[Any, Any] = {}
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
        cvtinfer.errors.LibraryError: no shipped library 'no-such-library'; valid names: aniso_static, cyclic, quench, static; or pass a library .csv or a scene .toml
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
        """Read a library CSV and the card next to it; check both against the schema and the checksum.

        The card and the table are validated here, once per library (not once per image), by
        :func:`~cvtinfer.inference.card.validate_card` and :func:`~cvtinfer.inference.card.validate_table`.

        Raises
        ------
        LibraryError
            If the file is missing or too large, not a library table, its card does not fit the
            schema (naming the field), or its SHA-256 disagrees with the card.
        """
        import pandas as pd

        path = Path(path)
        if not path.exists():
            raise LibraryError("library file not found", path=path)
        if path.is_dir():
            raise LibraryError("is a folder; expected a library .csv", path=path)
        check_file_size(path, "CVTINFER_MAX_TABLE", what="library table", error=LibraryError)
        card: dict[str, Any] = {"name": path.stem}
        cpath = card_path(path)
        if cpath.exists():
            card = read_card(cpath)  # bounded JSON, schema checked: before the table is even parsed
            want = card.get("csv_sha256")
            if verify and want and file_sha256(path) != want:
                raise LibraryError(
                    f"checksum {file_sha256(path)[:12]}... disagrees with the model card's {want[:12]}...; "
                    f"the table was edited or the card belongs to another build",
                    path=path,
                )
        try:
            table = pd.read_csv(path)
        except (pd.errors.ParserError, UnicodeDecodeError, pd.errors.EmptyDataError, ValueError) as exc:
            raise LibraryError(f"not a library table (CSV): {exc}", path=path) from None
        validate_table(table, card, path=path, card_file=cpath)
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
        for kind in self.inputs if self._root is self else ():
            if kind != self.input_kind:
                child = self.for_input(kind)
                child.path = self.path
                written += child.save_trees()
        if self.card.get("inference", {}).get("method", "knn") != "knn":
            for condition_on_e in (False, True):
                trees = self.model(condition_on_e=condition_on_e).trees()
                key, places = self._tree_files(self.training_table, self._fit_settings(condition_on_e))
                written.append(write_trees(places[0], trees, key))
        return written

    # -- the model --------------------------------------------------------------------------
    @property
    def inputs(self) -> tuple:
        """The input classes this library has a model for: ``"raw"``, and ``"labels"`` when its
        table has label-image rows."""
        if "input" not in self.table:
            return ("raw",)
        present = set(self.table["input"].astype(str))
        return tuple(k for k in INPUT_CLASSES if k in present) or ("raw",)

    def for_input(self, kind: str | None) -> "Library":
        """The library whose model serves an input of ``kind`` (``"raw"``, ``"labels"``,
        ``"skeleton"``, ``"network"``; ``None``: this one).

        Label images, skeletons and networks are read by the front end almost exactly, raw
        micrographs with the segmentation's own errors (higher var(p), area CV and Δ_CVT at small
        cells); a library whose table has both kinds of rows fits one model on each, and an
        input is answered by the model fitted on rows made like it. A library without label
        rows (0.1's) answers every input with its one model.
        """
        if self._root is not self:
            return self._root.for_input(kind or self.input_kind)
        cls = INPUT_OF_KIND.get(kind or self.input_kind, "raw")
        if cls == self.input_kind or cls not in self.inputs:
            return self
        key = ("input", cls)
        if key not in self._models:
            block = (self.card.get("inference_by_input") or {}).get(cls)
            if block is None:  # never finalised for this input: start from this model's settings
                mine = self.card.get("inference", {})
                block = {k: mine[k] for k in ("method", "k", "targets") if k in mine}
            child = Library(self.table, {**self.card, "inference": dict(block)}, name=self.name, input_kind=cls)
            child.path, child._root = self.path, self
            self._models[key] = child
        return self._models[key]

    @property
    def training_table(self):
        """The rows the model is fitted on: those of this library's input kind (when the table has
        an ``input`` column) and of the card's ``inference.views`` (by default every image view)."""
        views = self.card.get("inference", {}).get("views")
        t = self.table
        if "input" in t:
            t = t[t["input"].astype(str) == self.input_kind]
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
            calibration = inf.get("calibration" + suffix)
            if calibration is None:  # a card that was never finalised: calibrate now (slow, once)
                from cvtinfer.inference.validation import calibrate_intervals

                calibration = calibrate_intervals(table, **settings)
            trees = self._stored_trees(table, settings) if settings["method"] != "knn" else None
            try:
                model = fit_model(table, **settings, calibration=calibration, weights=inf.get("weights" + suffix),
                                  trees=trees)
            except LibraryError as exc:
                if exc.path is not None or self.path is None:
                    raise
                raise LibraryError(exc.message, path=self.path) from None
            if trees is None and model.trees():
                self._store_trees(table, settings, model.trees())
            self._models[condition_on_e] = model
        return self._models[condition_on_e]

    @property
    def targets(self) -> tuple:
        """The quantities this library infers (the card's, default e, p0, p0_eff)."""
        from cvtinfer.inference.model import TARGETS

        return tuple(self.card.get("inference", {}).get("targets") or TARGETS)

    def _fit_settings(self, condition_on_e: bool) -> dict:
        inf = self.card.get("inference", {})
        settings = dict(method=inf.get("method", "knn"), k=int(inf.get("k", 10)), targets=self.targets,
                        features=_features(inf, condition_on_e), condition_on_e=condition_on_e)
        # only a non-default phase definition enters the settings (and so the trees' fingerprint):
        # tree files of libraries that define the phase by p0_eff stay valid
        if inf.get("phase_by", "p0_eff") != "p0_eff":
            settings["phase_by"] = inf["phase_by"]
        return settings

    def adequacy(self):
        """The :class:`~cvtinfer.inference.adequacy.Adequacy` test of this library (built once)."""
        from cvtinfer.inference.adequacy import Adequacy

        if "adequacy" not in self._models:
            model = self.model()
            inf = self.card.get("inference", {})
            self._models["adequacy"] = Adequacy.fit(self.training_table, model.features, targets=model.targets,
                                                    k=int(inf.get("adequacy", {}).get("k", 10)),
                                                    calibration=inf.get("adequacy"))
        return self._models["adequacy"]

    def _tree_files(self, table, settings) -> tuple[str, list[Path]]:
        from cvtinfer.inference.store import fingerprint, tree_cache_dir

        key = fingerprint(table, settings)
        tag = "e_known" if settings["condition_on_e"] else "plain"
        if self.input_kind != "raw":
            tag = f"{self.input_kind}.{tag}"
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

    def finalize_card(self, *, method: str | None = None, k: int | None = None,
                      targets: Sequence[str] | None = None) -> dict:
        """Fit, calibrate the intervals and the adequacy test, cross-validate; store it in the card.

        Parameters
        ----------
        method, k : optional
            Regression method and neighbours (default: the card's, else ``"knn"``, 10).
        targets : sequence of str, optional
            Quantities to infer; default e, p0, p0_eff, plus ``sigma_area`` / ``sigma_p0`` where
            the library varies them.

        Returns
        -------
        dict
            The card's ``inference`` block (method, k, targets, features, calibrations, weights,
            adequacy thresholds, CV accuracy).
        """
        from cvtinfer.inference.finalize import finalize

        self.card["inference"] = finalize(self, method=method, k=k, targets=targets)
        by_input = {}
        for kind in self.inputs if self._root is self else ():
            if kind != self.input_kind:
                self._models.pop(("input", kind), None)
                child = self.for_input(kind)
                by_input[kind] = finalize(child, method=method, k=k, targets=targets)
        self._models.clear()
        if by_input:
            self.card["inference_by_input"] = by_input
        else:
            self.card.pop("inference_by_input", None)
        return self.card["inference"]

    # -- inference --------------------------------------------------------------------------
    def infer(self, observables: Mapping[str, Any], *, reference_area: float | None = None,
              pixel_size: float | None = None, input_kind: str | None = None) -> dict:
        """Infer e, p0, p0_eff (and the library's other targets) and the phase from one image's
        observables, with 90 % intervals and whether the model can back the answer.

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
        input_kind : {"raw", "labels", "skeleton", "network"}, optional
            What the observables were measured on; the answer comes from the model fitted on
            library rows made the same way (:meth:`for_input`). Default: this library's own
            (raw micrographs). :func:`cvtinfer.analyze` passes the detected kind.

        Returns
        -------
        dict
            See :func:`cvtinfer.inference.answer.infer`.

        Raises
        ------
        InputError
            If ``reference_area`` is not positive or the observables lack the mean cell area it needs.
        """
        from cvtinfer.inference.answer import infer

        lib = self.for_input(input_kind)
        out = infer(lib, observables, reference_area=reference_area, pixel_size=pixel_size)
        out["model_input"] = lib.input_kind
        return out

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


def scene_cache_path(scene) -> Path:
    """Where the library of a :class:`sim.Scene`'s protocol is cached.

    The file is named by the protocol hash; the scene's name, which comes from a file, only
    labels it, made a safe path component first (a name ``"../../x"`` or ``"/abs"`` once
    escaped the cache folder).
    """
    return inside(cache_dir(), f"{path_component(scene.name)}-{scene.protocol_hash()}.csv", error=LibraryError)


def _read_scene(path: str | os.PathLike):
    import sim

    from cvtinfer.io.untrusted import read_scene

    try:
        return read_scene(path, error=LibraryError)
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
