"""Cyclic anisotropic stretch along the box axes: a sinusoid between 1 and ``(1 + e1, 1 + e2)``."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import NamedTuple

import numpy as np

from ..errors import SceneError
from ..jit import njit
from .affine import cycle_fraction, deform_affine, upper_triangular
from .aniso_static_stretch import axis_stretches
from .base import Effect, Measured, check_number
from .cyclic_stretch import felt_stretch

__all__ = ["AnisoCyclicStretch"]


class AxisCycleParams(NamedTuple):
    fx: float     # peak stretch factor along x
    fy: float     # peak stretch factor along y
    period: int   # steps per cycle


@dataclass(frozen=True)
class AnisoCyclicStretch(Effect):
    """Sinusoidal stretch along the box axes: ``s_x(t) = 1 + e_x (1 - cos 2πt/T) / 2`` and
    ``s_y(t)`` likewise, in phase, with the peaks ``(1 + e_x, 1 + e_y)`` of
    :class:`AnisoStaticStretch` (``1 + e_x = (1 + e)(1 + e_aniso)``,
    ``1 + e_y = (1 + e)/(1 + e_aniso)``). A phase using it must last a whole number of periods,
    so it ends unstretched and the image is of the unstretched tissue.

    Meaning: fast cycles are felt as their per-axis harmonic means ``sqrt(1 + e_x)``,
    ``sqrt(1 + e_y)``, whose areal part is ``sqrt(1 + e)`` -- the isotropic cyclic stretch's at
    ``e``: ``p0_eff = p0 / sqrt(1 + e)``. The felt anisotropy ``sqrt(1 + e_aniso)`` is *not*
    in the image as a stretch (the image is taken at ``s = 1``): a solid that relaxed about the
    felt shape is seen compressed along x, its cells elongated along y (see
    ``docs/anisotropy.md``). ``e`` follows the grid's ``e``, ``e_aniso`` is a second grid axis.

    Parameters
    ----------
    e : float
        Isotropic (areal) part of the peak stretch, > -1.
    e_aniso : float
        Anisotropy of the peak stretch, > -1.
    period_steps : int
        Period in steps, default 50 (the cyclic scene's ``T_H``).
    """

    e: float
    e_aniso: float = 0.0
    period_steps: int = 50
    kind = "aniso_cyclic_stretch"
    group = "stretch"
    hooks = {"deform": "axis_cycle_deform"}
    grid_fields = ("e", "e_aniso")

    def __post_init__(self):
        check_number("AnisoCyclicStretch", "e", self.e, lo=-1.0, lo_open=True)
        check_number("AnisoCyclicStretch", "e_aniso", self.e_aniso, lo=-1.0, lo_open=True)
        check_number("AnisoCyclicStretch", "period_steps", self.period_steps, lo=2, integer=True)
        object.__setattr__(self, "e", float(self.e))
        object.__setattr__(self, "e_aniso", float(self.e_aniso))
        object.__setattr__(self, "period_steps", int(self.period_steps))

    def validate(self, phase) -> None:
        if phase.steps % self.period_steps:
            raise SceneError(
                f"phase {phase.name!r}: cyclic stretch must run a whole number of periods so that it ends "
                f"unstretched; steps={phase.steps} is not a multiple of period_steps={self.period_steps}")

    @property
    def factors(self) -> tuple[float, float]:
        """Peak stretch factors ``(1 + e_x, 1 + e_y)``."""
        return axis_stretches(self.e, self.e_aniso)

    @property
    def active(self) -> bool:
        return self.e != 0.0 or self.e_aniso != 0.0

    def retarget(self, p0: float, e: float) -> "AnisoCyclicStretch":
        return replace(self, e=float(e))

    def with_anisotropy(self, e_aniso: float) -> "AnisoCyclicStretch":
        """The same cycle with another anisotropy (the library's second grid axis)."""
        return replace(self, e_aniso=float(e_aniso))

    def image_gradient(self, phase) -> np.ndarray:
        """Deformation gradient after the phase: the identity (whole periods)."""
        fx, fy = self.factors
        u = cycle_fraction(phase.steps, self.period_steps)
        return upper_triangular(1.0 + (fx - 1.0) * u, 1.0 + (fy - 1.0) * u)

    def felt_factors(self) -> tuple[float, float]:
        """Stretch factors the fast cycles are felt as along x and y (harmonic means over a cycle)."""
        fx, fy = self.factors
        return math.sqrt(fx), math.sqrt(fy)

    def measurement(self, m: Measured, scene, phase) -> Measured:
        F = self.image_gradient(phase)
        return Measured(length=m.length * math.sqrt(F[0, 0] * F[1, 1]), felt=m.felt * felt_stretch(self.e),
                        p0_factor=m.p0_factor)

    def record(self, ctx) -> AxisCycleParams:
        fx, fy = self.factors
        return AxisCycleParams(fx=float(fx), fy=float(fy), period=int(self.period_steps))


@njit(cache=True)
def _at(f, t, period):
    return 1.0 + 0.5 * (f - 1.0) * (1.0 - np.cos(2.0 * np.pi * t / period))


@njit(cache=True)
def axis_cycle_deform(t, s, r, rng):
    """Coordinates and box from the cycle's stretches at step ``t`` to those at ``t + 1``."""
    deform_affine(s, _at(r.fx, t, r.period), _at(r.fy, t, r.period), 0.0,
                  _at(r.fx, t + 1, r.period), _at(r.fy, t + 1, r.period), 0.0)
