"""A cheap stand-in for cyclic stretch: the static stretch the fast cycles are felt as."""

from __future__ import annotations

from dataclasses import dataclass, replace

from .base import Effect, Measured, check_number
from .cyclic_stretch import felt_stretch
from .static_stretch import RampParams

__all__ = ["CyclicSurrogate"]


@dataclass(frozen=True)
class CyclicSurrogate(Effect):
    """Stands for a cyclic stretch of amplitude ``e``: a static stretch to
    ``1 + e_h = sqrt(1 + e)`` (ramped over ``ramp_steps``, then held), the average the fast cycles
    are felt as. Its meaning is the cyclic one: ``p0_eff = p0 / sqrt(1 + e)``, and the image it
    stands for is that of the unstretched tissue (a cyclic run is imaged at ``s = 1``), so a
    reference area does not pin ``e``.

    Parameters
    ----------
    e : float
        Amplitude of the cyclic stretch it stands for, > -1. Follows the calibration grid's e.
    ramp_steps : int
        Length of the ramp in steps, default 1000, >= 1.
    """

    e: float
    ramp_steps: int = 1000
    kind = "cyclic_surrogate"
    group = "stretch"
    hooks = {"deform": "ramp_deform"}   # the static stretch's hook (sim.effects.static_stretch)
    hook_module = "sim.effects.static_stretch"
    grid_fields = ("e",)

    def __post_init__(self):
        check_number("CyclicSurrogate", "e", self.e, lo=-1.0, lo_open=True)
        check_number("CyclicSurrogate", "ramp_steps", self.ramp_steps, lo=1, integer=True)
        object.__setattr__(self, "ramp_steps", int(self.ramp_steps))

    @property
    def static_e(self) -> float:
        """The static stretch applied, ``e_h = sqrt(1 + e) - 1``."""
        return felt_stretch(self.e) - 1.0

    def retarget(self, p0: float, e: float) -> "CyclicSurrogate":
        return replace(self, e=float(e))

    def measurement(self, m: Measured, scene, phase) -> Measured:
        if phase.steps >= self.ramp_steps:
            f = 1.0 + self.static_e
        else:
            f = 1.0 + self.static_e * phase.steps / self.ramp_steps
        return Measured(length=m.length, felt=m.felt * f, p0_factor=m.p0_factor)

    def record(self, ctx) -> RampParams:
        return RampParams(e=float(self.static_e), ramp=int(self.ramp_steps))
