"""Quench: the target shape index lowered linearly, then held."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import NamedTuple

import numpy as np

from ..jit import njit
from .base import Effect, Measured, check_number

__all__ = ["Quench"]


class QuenchParams(NamedTuple):
    p0a: np.ndarray   # (C,) every cell's target shape index at the start of the phase
    p0b: np.ndarray   # (C,) ... at the end of the ramp
    sa0: np.ndarray   # (C,) sqrt of every cell's target area (P0 = p0 sqrt(a0))
    ramp: int


@dataclass(frozen=True)
class Quench(Effect):
    """Target shape index lowered linearly from its current value to ``p0_final`` over
    ``ramp_steps`` steps, then held.

    With a spread of targets between cells (:class:`~sim.effects.ShapeDispersion`) every cell's
    target moves by the same factor ``p0_final / p0`` about the tissue's nominal ``p0``.

    Parameters
    ----------
    p0_final : float
        Final target shape index, > 0. Follows the calibration grid as ``p0 / (1 + e)``.
    ramp_steps : int
        Length of the ramp in steps, default 1000, >= 1.
    """

    p0_final: float
    ramp_steps: int = 1000
    kind = "quench"
    hooks = {"targets": "quench_targets"}
    grid_fields = ("p0_final",)

    def __post_init__(self):
        check_number("Quench", "p0_final", self.p0_final, lo=0.0, lo_open=True)
        check_number("Quench", "ramp_steps", self.ramp_steps, lo=1, integer=True)
        object.__setattr__(self, "ramp_steps", int(self.ramp_steps))

    def retarget(self, p0: float, e: float) -> "Quench":
        return replace(self, p0_final=float(p0) / (1.0 + float(e)))

    def measurement(self, m: Measured, scene, phase) -> Measured:
        p_start = scene.p0 * m.p0_factor
        if phase.steps >= self.ramp_steps:
            p_end = self.p0_final
        else:
            p_end = p_start + (self.p0_final - p_start) * phase.steps / self.ramp_steps
        return Measured(length=m.length, felt=m.felt, p0_factor=p_end / scene.p0)

    def _final(self, ctx) -> np.ndarray:
        # the same factor for every cell about the nominal p0; exactly p0_final where p0 is uniform
        nominal = ctx.p0_nominal
        return self.p0_final + (ctx.p0 - nominal) * (self.p0_final / nominal)

    def record(self, ctx) -> QuenchParams:
        return QuenchParams(p0a=ctx.p0.copy(), p0b=self._final(ctx), sa0=np.sqrt(ctx.a0), ramp=int(self.ramp_steps))

    def end_phase(self, ctx) -> None:
        r = self.record(ctx)
        t = ctx.phase.steps
        if t >= r.ramp:
            ctx.p0[:] = r.p0b
        else:
            ctx.p0[:] = r.p0a + (r.p0b - r.p0a) * t / r.ramp
        nominal = ctx.p0_nominal
        ctx.p0_nominal = self.p0_final if t >= r.ramp else nominal + (self.p0_final - nominal) * t / r.ramp


@njit(cache=True)
def quench_targets(t, s, r, rng):
    """Every cell's target perimeter on the ramp at step ``t + 1``."""
    tt = t + 1
    P0 = s.P0
    for c in range(P0.shape[0]):
        if tt >= r.ramp:
            p = r.p0b[c]
        else:
            p = r.p0a[c] + (r.p0b[c] - r.p0a[c]) * tt / r.ramp
        P0[c] = p * r.sa0[c]
