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

from .effects import EFFECT_KINDS, Effect, effect_from_dict
from .effects.base import check_number as _check_number
from .errors import SceneError

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10 needs the tomli backport
    import tomli as tomllib

__all__ = ["Phase", "Scene", "STARTS"]

STARTS = ("honeycomb", "voronoi")
SCENE_FORMAT = 2
#: Bounds on what a scene may ask for (a scene file may come from anyone).
MAX_CELLS = 1_000_000
MAX_CELL_STEPS = 10 ** 12          # n_cells x total steps: about a day of one core
MAX_SCENE_FILE_BYTES = 1 << 20
STEP_OVER_FRICTION = (1e-9, 1.0)   # dt / zeta of every phase with steps (above 0.05 every test became unstable)
#: scene file formats that can be read (1: before tissue effects)
READABLE_FORMATS = (1, 2)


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
        for e in effects:
            if not isinstance(e, Effect) or type(e) not in EFFECT_KINDS.values():
                raise SceneError(f"phase {self.name!r}: {e!r} is not an effect of sim.effects")
            if e.scope != "phase":
                raise SceneError(f"phase {self.name!r}: {e.kind!r} is a property of the tissue; list it in "
                                 f"the scene's tissue effects, not in a phase")
        kinds = [e.kind for e in effects]
        if len(set(kinds)) != len(kinds):
            raise SceneError(f"phase {self.name!r}: an effect kind is listed twice: {kinds}")
        groups = [e.group for e in effects if e.group is not None]
        for g in set(groups):
            if groups.count(g) > 1:
                same = [e.kind for e in effects if e.group == g]
                raise SceneError(f"phase {self.name!r}: {' and '.join(same)} cannot be combined (one {g} per phase)")
        for e in effects:
            e.validate(self)
        object.__setattr__(self, "effects", effects)

    def replace(self, **changes) -> "Phase":
        """A copy with some fields changed (errors as :class:`SceneError`)."""
        try:
            return dataclasses.replace(self, **changes)
        except TypeError as exc:
            raise SceneError(str(exc)) from None

    def effect(self, kind: str, _effects=None):
        """The effect of this ``kind`` in the phase, or None."""
        for e in (self.effects if _effects is None else _effects):
            if e.kind == kind:
                return e
        return None

    def to_dict(self) -> dict:
        """Plain, JSON-able dict of the phase (effects as ``{"kind": ..., ...}`` dicts)."""
        return {"name": self.name, "steps": self.steps, "zeta": self.zeta,
                "effects": [e.to_dict() for e in self.effects]}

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
    tissue : tuple of Effect
        Properties of the cells that hold in every phase (per-cell target areas or shapes ...:
        effects whose ``scope`` is ``"tissue"``).

    The ``name`` and the phase names are labels: they enter neither :meth:`hash` nor
    :meth:`protocol_hash`, and no meaning is read from them (see :meth:`meaning`).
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
    tissue: tuple = field(default=())

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise SceneError(f"scene name must be a non-empty string, got {self.name!r}")
        _check_number("scene", "p0", self.p0, lo=0.0, lo_open=True)
        _check_number("scene", "e", self.e, lo=-1.0, lo_open=True)
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise SceneError(f"scene.seed must be a non-negative integer, got {self.seed!r}")
        _check_number("scene", "n_cells", self.n_cells, lo=4, hi=MAX_CELLS, integer=True)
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
        work = self.n_cells * sum(p.steps for p in phases)
        if work > MAX_CELL_STEPS:
            raise SceneError(f"the scene asks for {self.n_cells} cells x {sum(p.steps for p in phases)} steps "
                             f"= {work:.3g} cell-steps; at most {MAX_CELL_STEPS:.0e} (days of computing)")
        lo, hi = STEP_OVER_FRICTION
        for p in phases:
            r = self.dt / p.zeta
            if p.steps and not (lo < r <= hi):
                why = "too large: the dynamics would be unstable" if r > hi else "too small: the vertices could not move"
                raise SceneError(f"phase {p.name!r}: dt / zeta = {r:.3g} is outside ({lo:g}, {hi:g}], {why}")
        tissue = tuple(self.tissue)
        for e in tissue:
            if not isinstance(e, Effect) or type(e) not in EFFECT_KINDS.values():
                raise SceneError(f"scene.tissue must hold effects of sim.effects, got {e!r}")
            if e.scope != "tissue":
                raise SceneError(f"{e.kind!r} acts in a phase; list it in a phase's effects, not in the tissue")
        kinds = [e.kind for e in tissue]
        if len(set(kinds)) != len(kinds):
            raise SceneError(f"scene.tissue lists an effect kind twice: {kinds}")
        object.__setattr__(self, "tissue", tissue)

    # ------------------------------------------------------------------ derived
    @property
    def total_steps(self) -> int:
        """Total number of steps over all phases."""
        return sum(p.steps for p in self.phases)

    def replace(self, **changes) -> "Scene":
        """A copy with some fields changed (``dataclasses.replace``; errors as SceneError).

        The phases are kept as they are: changing ``p0`` or ``e`` here does not change a
        stretch or quench effect. Use :meth:`retarget` for another ``(p0, e)``.
        """
        try:
            return dataclasses.replace(self, **changes)
        except TypeError as exc:
            raise SceneError(str(exc)) from None

    # ------------------------------------------------------------------ (de)serialisation
    def retarget(self, *, p0: float | None = None, e: float | None = None, seed: int | None = None) -> "Scene":
        """The same protocol at another grid point ``(p0, e)`` (and/or seed).

        Unlike :meth:`replace`, which only changes the recorded values, every effect that follows
        the grid takes the new point (:meth:`sim.effects.base.Effect.retarget`): a stretch takes
        ``e``, a quench ``p0_final = p0 / (1 + e)``.

        Examples
        --------
        >>> import sim
        >>> s = sim.scenes.quench(p0=4.0, e=0.25).retarget(p0=4.4, e=0.1)
        >>> round(s.phases[-1].effect("quench").p0_final, 6), s.p0, s.e
        (4.0, 4.4, 0.1)
        """
        p0 = self.p0 if p0 is None else p0
        e = self.e if e is None else e
        seed = self.seed if seed is None else seed
        if isinstance(e, bool) or not isinstance(e, (int, float)) or not e > -1.0:
            raise SceneError(f"e must be a number > -1, got {e!r}")
        phases = tuple(dataclasses.replace(ph, effects=tuple(eff.retarget(p0, e) for eff in ph.effects))
                       for ph in self.phases)
        tissue = tuple(eff.retarget(p0, e) for eff in self.tissue)
        return self.replace(p0=p0, e=e, seed=seed, phases=phases, tissue=tissue)

    def meaning(self):
        """What the scene means for inference: effective stretch, measurement, area pinning.

        Returns
        -------
        sim.meaning.Meaning
        """
        from .meaning import meaning

        return meaning(self)

    # ------------------------------------------------------------------ (de)serialisation
    def to_dict(self) -> dict:
        """Plain, JSON-able dict of the scene (the canonical content)."""
        d = {f.name: getattr(self, f.name) for f in fields(self) if f.name not in ("phases", "tissue")}
        d["phases"] = [p.to_dict() for p in self.phases]
        if self.tissue:
            d["tissue"] = [e.to_dict() for e in self.tissue]
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "Scene":
        """Inverse of :meth:`to_dict`; unknown keys raise :class:`SceneError`."""
        if not isinstance(d, dict):
            raise SceneError(f"a scene must be a table of keys, got {type(d).__name__}")
        d = dict(d)
        fmt = d.pop("format", SCENE_FORMAT)
        if fmt not in READABLE_FORMATS:
            raise SceneError(f"scene format {fmt!r} is not one this version reads ({', '.join(map(str, READABLE_FORMATS))})")
        known = {f.name for f in fields(cls)}
        extra = set(d) - known
        if extra:
            raise SceneError(f"scene: unknown key(s) {', '.join(sorted(extra))}; "
                             f"valid: {', '.join(sorted(known))}")
        if "name" not in d or "p0" not in d:
            raise SceneError("scene: 'name' and 'p0' are required")
        phases = tuple(Phase.from_dict(p) for p in _table_list(d.pop("phases", ()), "phases"))
        tissue = tuple(effect_from_dict(e) for e in _table_list(d.pop("tissue", ()), "tissue"))
        try:
            return cls(phases=phases, tissue=tissue, **d)
        except TypeError as exc:
            raise SceneError(f"scene: {exc}") from None

    def physics(self) -> dict:
        """The canonical content without its labels (scene and phase names)."""
        d = self.to_dict()
        d.pop("name", None)
        for ph in d["phases"]:
            ph.pop("name", None)
        return d

    def hash(self) -> str:
        """Stable hex digest (SHA-256) of what is simulated (labels left out), for caching."""
        return _digest(self.physics())

    def protocol_hash(self) -> str:
        """Hash of the protocol alone: :meth:`hash` without ``p0``, ``e``, the seed and the effect
        fields that follow the grid point (a library's key: one library serves every grid point)."""
        d = self.physics()
        for k in ("p0", "e", "seed"):
            d.pop(k, None)
        for eff_list in [ph["effects"] for ph in d["phases"]] + [d.get("tissue", [])]:
            for eff in eff_list:
                for name in EFFECT_KINDS[eff["kind"]].grid_fields:
                    eff.pop(name, None)
        return _digest(d)[:16]

    def to_toml(self, path: str | os.PathLike | None = None) -> str:
        """Write the scene as TOML to ``path`` (if given) and return the text."""
        d = self.to_dict()
        lines = [f"# cvtinfer vertex-model scene (sim), format {SCENE_FORMAT}",
                 f"format = {SCENE_FORMAT}"]
        for k, v in d.items():
            if k not in ("phases", "tissue"):
                lines.append(f"{k} = {_toml_value(v)}")
        for eff in d.get("tissue", ()):
            lines += ["", "[[tissue]]"]
            for k, v in eff.items():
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
            raw = fh.read(MAX_SCENE_FILE_BYTES + 1)
        if len(raw) > MAX_SCENE_FILE_BYTES:
            raise SceneError(f"{os.fspath(path)}: larger than {MAX_SCENE_FILE_BYTES} bytes; not a scene file")
        try:
            d = tomllib.loads(raw.decode("utf-8"))
        except (tomllib.TOMLDecodeError, UnicodeDecodeError, RecursionError) as exc:
            why = "nested too deeply" if isinstance(exc, RecursionError) else str(exc)
            raise SceneError(f"{os.fspath(path)}: not a valid TOML scene file: {why}") from None
        try:
            return cls.from_dict(d)
        except SceneError as exc:
            raise SceneError(f"{os.fspath(path)}: {exc}") from None
        except (TypeError, ValueError, OverflowError, RecursionError) as exc:  # odd values in odd places
            raise SceneError(f"{os.fspath(path)}: not a valid scene: {type(exc).__name__}: {exc}"[:400]) from None


def _digest(d: dict) -> str:
    blob = json.dumps(d, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(blob.encode()).hexdigest()


def _table_list(value, what: str) -> list:
    if not isinstance(value, (list, tuple)) or not all(isinstance(v, dict) for v in value):
        raise SceneError(f"scene: {what!r} must be a list of tables")
    return list(value)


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
