"""Thermal (Brownian) noise on the vertices."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from ..jit import njit
from .base import Effect, check_number

__all__ = ["Noise"]


class NoiseParams(NamedTuple):
    amplitude: float  # sqrt(2 T dt / zeta) / dt: the noise as a velocity, integrated with dt


@dataclass(frozen=True)
class Noise(Effect):
    """Thermal noise: ``dr = F dt/ζ + sqrt(2 T dt/ζ) ξ`` per vertex coordinate.

    Parameters
    ----------
    temperature : float
        Noise temperature ``T`` (energy units), >= 0; 0 switches it off.
    """

    temperature: float = 0.0
    kind = "noise"
    hooks = {"velocity": "noise_velocity"}

    def __post_init__(self):
        check_number("Noise", "temperature", self.temperature, lo=0.0)

    @property
    def active(self) -> bool:
        return self.temperature > 0

    def record(self, ctx) -> NoiseParams:
        dt = ctx.core.dt
        return NoiseParams(amplitude=math.sqrt(2.0 * self.temperature * dt * (1.0 / ctx.core.zeta)) / dt)


@njit(cache=True)
def noise_velocity(t, s, r, rng):
    """Add an independent Gaussian velocity to every vertex coordinate."""
    vel = s.force
    a = r.amplitude
    for v in range(vel.shape[0]):
        vel[v, 0] += a * rng.standard_normal()
        vel[v, 1] += a * rng.standard_normal()
