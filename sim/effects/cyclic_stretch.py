"""Cyclic isotropic stretch: a sinusoid between 1 and ``1 + e``, ending unstretched."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import NamedTuple

import numpy as np

from ..errors import SceneError
from ..jit import njit
from .base import Effect, Measured, check_number
from .static_stretch import scale_isotropic

__all__ = ["CyclicStretch", "felt_stretch"]


def felt_stretch(e: float) -> float:
    """The static stretch factor a fast cycle between 1 and ``1 + e`` is felt as: ``sqrt(1 + e)``
    (``p0`` is felt as its average over the cycle, ``p0 <1/s>``; ``docs/paper.md``, claim 9)."""
    return math.sqrt(1.0 + e)


class CycleParams(NamedTuple):
    e: float      # maximum fractional stretch
    period: int   # steps per cycle


@dataclass(frozen=True)
class CyclicStretch(Effect):
    """Isotropic sinusoidal stretch ``s(t) = 1 + e (1 - cos 2πt/T) / 2`` with period
    ``period_steps`` steps; a phase using it must last a whole number of periods, so it ends
    unstretched (``s = 1``) and the image is of the unstretched tissue.

    Fast cycles are felt as their average: the tissue relaxes like one held at
    ``<1/s>^-1 ≈ sqrt(1 + e)``, i.e. ``p0_eff = p0 / sqrt(1 + e)`` (``docs/paper.md``: not the
    paper's ``e/2``).

    Parameters
    ----------
    e : float
        Maximum fractional stretch, > -1. Follows the calibration grid's e.
    period_steps : int
        Period ``T_H`` in steps, default 50 (supplement: ``T_H = 50 Δt``).
    """

    e: float
    period_steps: int = 50
    kind = "cyclic_stretch"
    group = "stretch"
    hooks = {"deform": "cycle_deform"}
    grid_fields = ("e",)

    def __post_init__(self):
        check_number("CyclicStretch", "e", self.e, lo=-1.0, lo_open=True)
        check_number("CyclicStretch", "period_steps", self.period_steps, lo=2, integer=True)
        object.__setattr__(self, "period_steps", int(self.period_steps))

    def validate(self, phase) -> None:
        if phase.steps % self.period_steps:
            raise SceneError(
                f"phase {phase.name!r}: cyclic stretch must run a whole number of periods so that "
                f"it ends unstretched; steps={phase.steps} is not a multiple of "
                f"period_steps={self.period_steps}")

    def retarget(self, p0: float, e: float) -> "CyclicStretch":
        return replace(self, e=float(e))

    def measurement(self, m: Measured, scene, phase) -> Measured:
        return Measured(length=m.length, felt=m.felt * felt_stretch(self.e), p0_factor=m.p0_factor)

    def record(self, ctx) -> CycleParams:
        return CycleParams(e=float(self.e), period=int(self.period_steps))


@njit(cache=True)
def cycle_deform(t, s, r, rng):
    """Scale coordinates and box to the sinusoid's factor at step ``t + 1``."""
    s_new = 1.0 + 0.5 * r.e * (1.0 - np.cos(2.0 * np.pi * (t + 1) / r.period))
    scale_isotropic(s, s_new)
