"""Scenes: a declarative description of one simulated experiment.

A :class:`Scene` holds the model constants (cell count, start, time step, moduli, T1 rule) and
a sequence of :class:`Phase` objects; each phase runs a whole number of steps with a friction
``zeta`` and the effects (:mod:`sim.effects`) it lists. Scenes are frozen, compare by value,
round-trip through TOML and have a stable content hash.

TOML layout::

    name = "static"
    p0 = 3.9
    e = 0.2
    seed = 1
    n_cells = 256
    start = "honeycomb"
    dt = 0.01
    ka = 1.0
    kp = 1.0
    a0 = 1.0
    t1_threshold = 0.01
    t1_length = 0.02

    [[phases]]
    name = "prep_motility"
    steps = 3000
    zeta = 1.0

    [[phases.effects]]
    kind = "motility"
    v0 = 1.0
    dr = 1.0
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
from dataclasses import dataclass, field, fields

from .effects import (CyclicStretch, Motility, Noise, Quench, StaticStretch, effect_from_dict,
                      effect_to_dict, _check_number)
from .errors import SceneError

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10 needs the tomli backport
    import tomli as tomllib

__all__ = ["Phase", "Scene", "STARTS"]

STARTS = ("honeycomb", "voronoi")
SCENE_FORMAT = 1


@dataclass(frozen=True)
class Phase:
    """One stretch of the protocol.

    Parameters
    ----------
    name : str
        Label used in progress output and error messages.
    steps : int
        Number of time steps, >= 0.
    zeta : float
        Friction coefficient ζ (``dr/dt = F/ζ``), > 0.
    effects : tuple
        Effects active in this phase (at most one of each kind; at most one stretch).
    """

    name: str
    steps: int
    zeta: float = 1.0
    effects: tuple = ()

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise SceneError(f"phase name must be a non-empty string, got {self.name!r}")
        _check_number(f"phase {self.name!r}", "steps", self.steps, lo=0, integer=True)
        object.__setattr__(self, "steps", int(self.steps))
        _check_number(f"phase {self.name!r}", "zeta", self.zeta, lo=0.0, lo_open=True)
        object.__setattr__(self, "zeta", float(self.zeta))
        effects = tuple(self.effects)
        kinds = [getattr(e, "kind", None) for e in effects]
        for e, k in zip(effects, kinds):
            if not isinstance(e, (Motility, Noise, StaticStretch, CyclicStretch, Quench)):
                raise SceneError(f"phase {self.name!r}: {e!r} is not an effect from sim.effects")
        if len(set(kinds)) != len(kinds):
            raise SceneError(f"phase {self.name!r}: an effect kind is listed twice: {kinds}")
        if "static_stretch" in kinds and "cyclic_stretch" in kinds:
            raise SceneError(f"phase {self.name!r}: static and cyclic stretch cannot be combined")
        cyc = self.effect("cyclic_stretch", effects)
        if cyc is not None and self.steps % cyc.period_steps:
            raise SceneError(
                f"phase {self.name!r}: cyclic stretch must run a whole number of periods so that "
                f"it ends unstretched; steps={self.steps} is not a multiple of "
                f"period_steps={cyc.period_steps}")
        object.__setattr__(self, "effects", effects)

    def effect(self, kind: str, _effects=None):
        """The effect of this ``kind`` in the phase, or None."""
        for e in (self.effects if _effects is None else _effects):
            if e.kind == kind:
                return e
        return None

    @property
    def is_active(self) -> bool:
        """True when the phase needs random numbers (motility or noise)."""
        mot = self.effect("motility")
        noi = self.effect("noise")
        return (mot is not None and mot.v0 > 0) or (noi is not None and noi.temperature > 0)

    def to_dict(self) -> dict:
        """Plain, JSON-able dict of the phase (effects as ``{"kind": ..., ...}`` dicts)."""
        return {"name": self.name, "steps": self.steps, "zeta": self.zeta,
                "effects": [effect_to_dict(e) for e in self.effects]}

    @classmethod
    def from_dict(cls, d: dict) -> "Phase":
        """Inverse of :meth:`to_dict`; unknown keys raise :class:`SceneError`."""
        d = dict(d)
        known = {"name", "steps", "zeta", "effects"}
        extra = set(d) - known
        if extra:
            raise SceneError(f"phase: unknown key(s) {', '.join(sorted(extra))}; "
                             f"valid: {', '.join(sorted(known))}")
        effects = tuple(effect_from_dict(e) for e in d.pop("effects", ()))
        try:
            return cls(effects=effects, **d)
        except TypeError as exc:
            raise SceneError(f"phase: {exc}") from None


@dataclass(frozen=True)
class Scene:
    """A simulated experiment: model constants plus a sequence of phases.

    Build one with :mod:`sim.scenes` (``sim.scenes.static(p0=3.9, e=0.2, seed=1)``) or
    :meth:`from_toml`; derive variants with :meth:`replace`.

    Parameters
    ----------
    name : str
        Scene name (``"static"``, ``"cyclic"``, ... or your own).
    p0 : float
        Target shape index at the start, ``P0 = p0 sqrt(a0)``.
    e : float
        Nominal stretch / quench magnitude (recorded in the output; the phases carry the
        effects that use it).
    seed : int
        Seed of the ``numpy.random.Generator`` that draws the start and all noise.
    n_cells : int
        Number of cells (box area ``n_cells * a0``).
    start : {"honeycomb", "voronoi"}
        Initial network: regular honeycomb or Voronoi tessellation of uniform random points.
    dt : float
        Time step Δt.
    ka, kp, a0 : float
        Area and perimeter moduli and preferred area.
    t1_threshold : float
        Edges shorter than this undergo a T1 transition.
    t1_length : float
        Length of the new edge created by a T1 (must exceed ``t1_threshold``).
    phases : tuple of Phase
        The protocol, run in order.
    """

    name: str
    p0: float
    e: float = 0.0
    seed: int = 0
    n_cells: int = 256
    start: str = "honeycomb"
    dt: float = 0.01
    ka: float = 1.0
    kp: float = 1.0
    a0: float = 1.0
    t1_threshold: float = 0.01
    t1_length: float = 0.02
    phases: tuple = field(default=())

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise SceneError(f"scene name must be a non-empty string, got {self.name!r}")
        _check_number("scene", "p0", self.p0, lo=0.0, lo_open=True)
        _check_number("scene", "e", self.e, lo=-1.0, lo_open=True)
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise SceneError(f"scene.seed must be a non-negative integer, got {self.seed!r}")
        _check_number("scene", "n_cells", self.n_cells, lo=4, integer=True)
        object.__setattr__(self, "n_cells", int(self.n_cells))
        if self.start not in STARTS:
            raise SceneError(f"scene.start must be one of {', '.join(STARTS)}, got {self.start!r}")
        for name in ("dt", "ka", "kp", "a0", "t1_threshold", "t1_length"):
            _check_number("scene", name, getattr(self, name), lo=0.0, lo_open=name != "ka"
                          and name != "kp")
        for name in ("p0", "e", "dt", "ka", "kp", "a0", "t1_threshold", "t1_length"):
            object.__setattr__(self, name, float(getattr(self, name)))
        if self.t1_length <= self.t1_threshold:
            raise SceneError(f"scene.t1_length ({self.t1_length}) must exceed t1_threshold "
                             f"({self.t1_threshold}), or new edges would flip straight back")
        phases = tuple(self.phases)
        for p in phases:
            if not isinstance(p, Phase):
                raise SceneError(f"scene.phases must hold sim.Phase objects, got {p!r}")
        names = [p.name for p in phases]
        if len(set(names)) != len(names):
            raise SceneError(f"phase names must be unique, got {names}")
        object.__setattr__(self, "phases", phases)

    # ------------------------------------------------------------------ derived
    @property
    def total_steps(self) -> int:
        """Total number of steps over all phases."""
        return sum(p.steps for p in self.phases)

    @property
    def has_motility(self) -> bool:  # noqa: D401
        """True when some phase with steps draws random numbers (motility or noise)."""
        return any(p.is_active and p.steps > 0 for p in self.phases)

    def replace(self, **changes) -> "Scene":
        """A copy with some fields changed (``dataclasses.replace``; errors as SceneError).

        The phases are kept as they are: changing ``p0`` or ``e`` here does not change a
        stretch or quench effect. Use :func:`sim.scenes.retarget` for another ``(p0, e)``.
        """
        try:
            return dataclasses.replace(self, **changes)
        except TypeError as exc:
            raise SceneError(str(exc)) from None

    # ------------------------------------------------------------------ (de)serialisation
    def to_dict(self) -> dict:
        """Plain, JSON-able dict of the scene (the canonical content)."""
        d = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "phases"}
        d["phases"] = [p.to_dict() for p in self.phases]
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "Scene":
        """Inverse of :meth:`to_dict`; unknown keys raise :class:`SceneError`."""
        d = dict(d)
        d.pop("format", None)
        known = {f.name for f in fields(cls)}
        extra = set(d) - known
        if extra:
            raise SceneError(f"scene: unknown key(s) {', '.join(sorted(extra))}; "
                             f"valid: {', '.join(sorted(known))}")
        if "name" not in d or "p0" not in d:
            raise SceneError("scene: 'name' and 'p0' are required")
        phases = tuple(Phase.from_dict(p) for p in d.pop("phases", ()))
        return cls(phases=phases, **d)

    def protocol_hash(self) -> str:
        """Hash of the protocol alone: the scene without its ``p0``, ``e``, seed and the effect
        parameters that follow them (a library's cache key: one library serves every grid point)."""
        d = self.to_dict()
        for k in ("p0", "e", "seed"):
            d.pop(k, None)
        for ph in d.get("phases", ()):
            for eff in ph.get("effects", ()):
                eff.pop("e", None)
                eff.pop("p0_final", None)
        blob = json.dumps(d, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(blob.encode()).hexdigest()[:16]

    def hash(self) -> str:
        """Stable hex digest (SHA-256) of the canonical scene content, for caching."""
        blob = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"),
                          allow_nan=False)
        return hashlib.sha256(blob.encode()).hexdigest()

    def to_toml(self, path: str | os.PathLike | None = None) -> str:
        """Write the scene as TOML to ``path`` (if given) and return the text."""
        d = self.to_dict()
        lines = [f"# cvtinfer vertex-model scene (sim), format {SCENE_FORMAT}",
                 f"format = {SCENE_FORMAT}"]
        for k, v in d.items():
            if k != "phases":
                lines.append(f"{k} = {_toml_value(v)}")
        for p in d["phases"]:
            lines += ["", "[[phases]]"]
            for k in ("name", "steps", "zeta"):
                lines.append(f"{k} = {_toml_value(p[k])}")
            for eff in p["effects"]:
                lines += ["", "[[phases.effects]]"]
                for k, v in eff.items():
                    lines.append(f"{k} = {_toml_value(v)}")
        text = "\n".join(lines) + "\n"
        if path is not None:
            tmp = f"{os.fspath(path)}.tmp{os.getpid()}"
            try:
                with open(tmp, "w", encoding="utf-8") as fh:
                    fh.write(text)
                os.replace(tmp, path)
            except BaseException:  # a failed write leaves neither a partial file nor the temporary
                if os.path.exists(tmp):
                    os.unlink(tmp)
                raise
        return text

    @classmethod
    def from_toml(cls, path: str | os.PathLike) -> "Scene":
        """Read a scene written by :meth:`to_toml` (or by hand).

        Raises
        ------
        SceneError
            If the file is not valid TOML or does not describe a valid scene (the message
            names the file).
        FileNotFoundError
            If the file does not exist.
        """
        with open(path, "rb") as fh:
            raw = fh.read()
        try:
            d = tomllib.loads(raw.decode("utf-8"))
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            raise SceneError(f"{os.fspath(path)}: not a valid TOML scene file: {exc}") from None
        try:
            return cls.from_dict(d)
        except SceneError as exc:
            raise SceneError(f"{os.fspath(path)}: {exc}") from None


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise SceneError(f"cannot write non-finite value {v!r} to TOML")
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    raise SceneError(f"cannot write {v!r} to TOML")
