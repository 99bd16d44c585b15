"""Simple shear of box and coordinates: ``x -> x + γ y``, ramped then held (tests, rigidity)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..jit import njit
from .affine import deform_affine, ramp_fraction, upper_triangular
from .base import Effect, Measured, check_number

__all__ = ["SimpleShear"]


class ShearParams(NamedTuple):
    gamma: float   # final shear
    ramp: int      # steps of the ramp


@dataclass(frozen=True)
class SimpleShear(Effect):
    """Affine simple shear ``x -> x + γ(t) y`` of coordinates and box (the box's tilt grows by
    ``γ Ly``), ``γ`` linear from 0 over ``ramp_steps`` steps, then held; areas are unchanged.

    The tilted box stays valid for any ``γ``: its tilt is reduced into ``[-Lx/2, Lx/2]``
    (:mod:`sim.effects.affine`). It does not follow the calibration grid, and it changes neither
    the image's mean lengths nor the stretch felt (``e_eff`` is untouched); its principal
    stretches are in :func:`sim.effects.affine.image_deformation`.

    Parameters
    ----------
    gamma : float
        Final shear (finite).
    ramp_steps : int
        Length of the ramp in steps, default 1000, >= 1.
    """

    gamma: float
    ramp_steps: int = 1000
    kind = "simple_shear"
    group = "stretch"   # one deformation of the box per phase
    hooks = {"deform": "shear_ramp_deform"}

    def __post_init__(self):
        check_number("SimpleShear", "gamma", self.gamma, lo=-1e3, hi=1e3)
        check_number("SimpleShear", "ramp_steps", self.ramp_steps, lo=1, integer=True)
        object.__setattr__(self, "gamma", float(self.gamma))
        object.__setattr__(self, "ramp_steps", int(self.ramp_steps))

    @property
    def active(self) -> bool:
        return self.gamma != 0.0

    def image_gradient(self, phase) -> np.ndarray:
        """Deformation gradient after the phase."""
        return upper_triangular(1.0, 1.0, self.gamma * ramp_fraction(phase.steps, self.ramp_steps))

    def measurement(self, m: Measured, scene, phase) -> Measured:
        return m  # area-preserving: mean lengths and the felt stretch are unchanged

    def record(self, ctx) -> ShearParams:
        return ShearParams(gamma=float(self.gamma), ramp=int(self.ramp_steps))


@njit(cache=True)
def _g(gamma, t, ramp):
    if t >= ramp:
        return gamma
    return gamma * t / ramp


@njit(cache=True)
def shear_ramp_deform(t, s, r, rng):
    """Coordinates and box from the shear at step ``t`` to that at ``t + 1``."""
    deform_affine(s, 1.0, 1.0, _g(r.gamma, t, r.ramp), 1.0, 1.0, _g(r.gamma, t + 1, r.ramp))
