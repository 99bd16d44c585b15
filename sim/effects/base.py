"""What an effect is: parameters, validation, meaning, and kernel hooks, in one class.

An effect is a frozen dataclass deriving from :class:`Effect`. Everything the simulator and the
calibration need to know about it lives in its own module:

* **parameters and validation** — dataclass fields, checked in ``__post_init__`` (use
  :func:`check_number`) and, for rules that involve the phase, in :meth:`Effect.validate`;
* **zero-cost absence** — :attr:`Effect.active` false (e.g. zero amplitude) leaves the effect out
  of the phase's compiled step loop, so it runs no code and draws no random numbers;
* **meaning** — :meth:`Effect.retarget` says how the effect follows a calibration grid point
  ``(p0, e)``, :attr:`Effect.grid_fields` which of its fields do (they are left out of the protocol
  hash), and :meth:`Effect.measurement` how it changes what an image of the final tissue shows
  (see :mod:`sim.meaning`);
* **kernel hooks** — :attr:`Effect.hooks` maps hook points to ``@njit`` functions of the effect's
  module, ``hook(t, s, r, rng)``, called at step ``t`` of the phase with the kernel state ``s``
  (:class:`sim.engine.kernels.State`), the effect's parameter record ``r`` (a NamedTuple built by
  :meth:`Effect.record`) and the scene's random generator. The hook points, in the order they run
  within a step: ``"deform"`` (box and coordinates), ``"targets"`` (target areas/perimeters),
  then the elastic forces, ``"forces"`` (add to ``s.force``), friction, ``"velocity"`` (add to
  the velocities in ``s.force``), then the Euler step. :mod:`sim.engine.compose` generates each
  phase's step loop from the hooks of its active effects;
* **run-level state** — :meth:`Effect.setup` (once per run, e.g. initial polarities),
  :meth:`Effect.initial_targets` (tissue effects: per-cell target areas and shapes) and
  :meth:`Effect.end_phase`.

Registering it is one line in :data:`sim.effects.EFFECTS`, whose order is the order of the hooks
(and of the random draws) within a step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any, ClassVar, NamedTuple

import numpy as np

from ..errors import SceneError

__all__ = ["Effect", "Measured", "check_number", "HOOK_POINTS", "NoParams"]

#: Hook points of a step, in the order they run.
HOOK_POINTS = ("deform", "targets", "forces", "velocity")


class NoParams(NamedTuple):
    """Parameter record of a hook that needs none."""

    unused: float = 0.0


def check_number(owner: str, name: str, value, *, lo=None, lo_open=False, hi=None, integer=False):
    """Raise :class:`SceneError` unless ``value`` is a finite number (in range, whole if asked)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SceneError(f"{owner}.{name} must be a number, got {value!r}")
    if not math.isfinite(value):
        raise SceneError(f"{owner}.{name} must be finite, got {value!r}")
    if integer and int(value) != value:
        raise SceneError(f"{owner}.{name} must be a whole number of steps, got {value!r}")
    if lo is not None and (value <= lo if lo_open else value < lo):
        rel = ">" if lo_open else ">="
        raise SceneError(f"{owner}.{name} must be {rel} {lo}, got {value!r}")
    if hi is not None and value > hi:
        raise SceneError(f"{owner}.{name} must be <= {hi}, got {value!r}")


@dataclass(frozen=True)
class Measured:
    """What an image of the final tissue shows, relative to the unstretched tissue at ``p0``.

    Attributes
    ----------
    length : float
        Lengths in the measured tissue over those of the unstretched tissue (1 + e for a held
        static stretch; 1 after whole cycles of a cyclic stretch).
    felt : float
        Isotropic stretch factor the cells feel at measurement, time-averaged over fast cycles
        (``sqrt(1 + e)`` for cyclic stretch): the target shape index is felt as ``p0 / felt``.
    p0_factor : float
        Target shape index at measurement over the scene's ``p0`` (a quench lowers it).
    """

    length: float = 1.0
    felt: float = 1.0
    p0_factor: float = 1.0


class Effect:
    """Base class of the effects (see the module docstring for the protocol)."""

    #: name in scene files (``kind = "..."``)
    kind: ClassVar[str] = ""
    #: ``"phase"``: listed in a phase; ``"tissue"``: a property of the cells, listed in the
    #: scene's ``tissue`` and active in every phase
    scope: ClassVar[str] = "phase"
    #: at most one effect of a group per phase (e.g. one stretch protocol)
    group: ClassVar[str | None] = None
    #: hook point -> name of an ``@njit`` function ``(t, s, r, rng)`` in the effect's module
    hooks: ClassVar[dict[str, str]] = {}
    #: fields set by the calibration grid point (left out of the protocol hash)
    grid_fields: ClassVar[tuple[str, ...]] = ()

    @property
    def active(self) -> bool:
        """False when the effect does nothing with these parameters (it is then left out)."""
        return True

    def validate(self, phase) -> None:
        """Check rules that involve the phase (raise :class:`SceneError`)."""

    def retarget(self, p0: float, e: float) -> "Effect":
        """The effect at calibration grid point ``(p0, e)`` (default: unchanged)."""
        return self

    def measurement(self, m: Measured, scene, phase) -> Measured:
        """How the effect changes what the final image shows (default: not at all)."""
        return m

    def setup(self, ctx) -> None:
        """Once per run, before the first phase, if the effect is active in some phase."""

    def initial_targets(self, ctx) -> None:
        """Tissue effects: set ``ctx.a0`` / ``ctx.p0`` (per-cell targets) before the run."""

    def record(self, ctx) -> NamedTuple:
        """The parameter record its hooks get in this phase (``ctx``: :class:`sim.engine.run.PhaseContext`)."""
        return NoParams()

    def end_phase(self, ctx) -> None:
        """After the phase's last step (e.g. a quench leaves the lowered targets in place)."""

    # -- (de)serialisation ------------------------------------------------------------------
    def to_dict(self) -> dict:
        """``{"kind": ..., field: value, ...}`` (JSON- and TOML-able)."""
        d: dict[str, Any] = {"kind": self.kind}
        for f in fields(self):
            d[f.name] = getattr(self, f.name)
        return d


def standard_normal_scores(rng: np.random.Generator, n: int) -> np.ndarray:
    """``n`` standard normal draws shifted and scaled to mean 0 and standard deviation 1 exactly
    (so a spread parameter sets the tissue's spread, not one sample's)."""
    z = rng.standard_normal(n)
    if n > 1:
        z = (z - z.mean()) / (z.std() if z.std() > 0 else 1.0)
    return z
