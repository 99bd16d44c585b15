"""Static isotropic stretch: a linear ramp of coordinates and box to ``1 + e``, then held."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import NamedTuple

from ..jit import njit
from .base import Effect, Measured, check_number

__all__ = ["StaticStretch"]


class RampParams(NamedTuple):
    e: float    # final fractional stretch
    ramp: int   # steps of the ramp


@dataclass(frozen=True)
class StaticStretch(Effect):
    """Isotropic stretch of all coordinates and the box, linear from 1 to ``1 + e`` over
    ``ramp_steps`` steps, then held for the rest of the phase; the image is taken stretched.

    Parameters
    ----------
    e : float
        Fractional stretch (lengths scale by ``1 + e``, areas by ``(1 + e)**2``), > -1. Follows
        the calibration grid's e.
    ramp_steps : int
        Length of the ramp in steps, default 1000 (supplement), >= 1.
    """

    e: float
    ramp_steps: int = 1000
    kind = "static_stretch"
    group = "stretch"
    hooks = {"deform": "ramp_deform"}
    grid_fields = ("e",)

    def __post_init__(self):
        check_number("StaticStretch", "e", self.e, lo=-1.0, lo_open=True)
        check_number("StaticStretch", "ramp_steps", self.ramp_steps, lo=1, integer=True)
        object.__setattr__(self, "ramp_steps", int(self.ramp_steps))

    def retarget(self, p0: float, e: float) -> "StaticStretch":
        return replace(self, e=float(e))

    def factor_after(self, steps: int) -> float:
        """Stretch factor after ``steps`` steps of the phase."""
        if steps >= self.ramp_steps:
            return 1.0 + self.e
        return 1.0 + self.e * steps / self.ramp_steps

    def measurement(self, m: Measured, scene, phase) -> Measured:
        f = self.factor_after(phase.steps)
        return Measured(length=m.length * f, felt=m.felt * f, p0_factor=m.p0_factor)

    def record(self, ctx) -> RampParams:
        return RampParams(e=float(self.e), ramp=int(self.ramp_steps))


@njit(cache=True)
def ramp_deform(t, s, r, rng):
    """Scale coordinates and box to the ramp's factor at step ``t + 1`` (relative to the phase start)."""
    tt = t + 1
    if tt >= r.ramp:
        s_new = 1.0 + r.e
    else:
        s_new = 1.0 + r.e * tt / r.ramp
    scale_isotropic(s, s_new)


@njit(cache=True)
def scale_isotropic(s, s_new):
    """Coordinates and box at ``s_new`` times the box at the start of the phase."""
    box = s.box
    ref = s.box_ref
    f = s_new * ref[0] / box[0]
    if f != 1.0:
        pos = s.pos
        for v in range(pos.shape[0]):
            pos[v, 0] *= f
            pos[v, 1] *= f
        box[0] = ref[0] * s_new
        box[1] = ref[1] * s_new
        box[2] = ref[2] * s_new
