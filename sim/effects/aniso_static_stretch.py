"""Static anisotropic stretch along the box axes: ramped to ``(1 + e1, 1 + e2)``, then held."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import NamedTuple

import numpy as np

from ..jit import njit
from .affine import deform_affine, ramp_fraction, upper_triangular
from .base import Effect, Measured, check_number

__all__ = ["AnisoStaticStretch", "axis_stretches", "split_stretches"]


def axis_stretches(e: float, e_aniso: float) -> tuple[float, float]:
    """Stretch factors ``(1 + e_x, 1 + e_y) = ((1 + e)(1 + e_aniso), (1 + e) / (1 + e_aniso))``."""
    return (1.0 + e) * (1.0 + e_aniso), (1.0 + e) / (1.0 + e_aniso)


def split_stretches(ex: float, ey: float) -> tuple[float, float]:
    """Inverse of :func:`axis_stretches`: ``(e, e_aniso)`` of the stretches ``e_x``, ``e_y``
    (``1 + e`` their geometric mean, ``(1 + e_aniso)**2`` their ratio)."""
    if not (ex > -1.0 and ey > -1.0):
        raise ValueError(f"stretches must be > -1, got e_x={ex!r}, e_y={ey!r}")
    return math.sqrt((1.0 + ex) * (1.0 + ey)) - 1.0, math.sqrt((1.0 + ex) / (1.0 + ey)) - 1.0


class AxisRampParams(NamedTuple):
    fx: float   # final stretch factor along x
    fy: float   # final stretch factor along y
    ramp: int   # steps of the ramp


@dataclass(frozen=True)
class AnisoStaticStretch(Effect):
    """Stretch of coordinates and box by ``1 + e_x`` along x and ``1 + e_y`` along y, each
    linear in time from 1 over ``ramp_steps`` steps, then held; the image is taken stretched.

    The stretches are parametrised by their isotropic (areal) part ``e`` and their anisotropy
    ``e_aniso``::

        1 + e_x = (1 + e) (1 + e_aniso),     1 + e_y = (1 + e) / (1 + e_aniso)

    so that cell areas scale by ``(1 + e)**2`` exactly as under :class:`StaticStretch` at ``e``
    (the two are the same effect at ``e_aniso = 0``), and ``e_aniso`` is a pure shear of ratio
    ``(1 + e_x) / (1 + e_y) = (1 + e_aniso)**2``. ``e_aniso < 0`` stretches y more than x.
    The deformation is along the box axes; a stretch at an angle θ is this tissue rotated by θ.

    Meaning: ``e`` follows the calibration grid's ``e`` and ``e_aniso`` is a second grid axis
    (both left out of the protocol hash); the effective stretch is the areal one, ``e_eff = e``,
    ``p0_eff = p0 / (1 + e)``, and a control's reference area pins ``e`` (not ``e_aniso``).

    Parameters
    ----------
    e : float
        Isotropic (areal) stretch, > -1.
    e_aniso : float
        Anisotropy, > -1 (0: isotropic).
    ramp_steps : int
        Length of the ramp in steps, default 1000, >= 1.

    Examples
    --------
    >>> s = AnisoStaticStretch.from_axes(0.3, 0.0)
    >>> round(s.e, 4), round(s.e_aniso, 4), [round(f, 4) for f in s.factors]
    (0.1402, 0.1402, [1.3, 1.0])
    """

    e: float
    e_aniso: float = 0.0
    ramp_steps: int = 1000
    kind = "aniso_static_stretch"
    group = "stretch"
    hooks = {"deform": "axis_ramp_deform"}
    grid_fields = ("e", "e_aniso")

    def __post_init__(self):
        check_number("AnisoStaticStretch", "e", self.e, lo=-1.0, lo_open=True)
        check_number("AnisoStaticStretch", "e_aniso", self.e_aniso, lo=-1.0, lo_open=True)
        check_number("AnisoStaticStretch", "ramp_steps", self.ramp_steps, lo=1, integer=True)
        object.__setattr__(self, "e", float(self.e))
        object.__setattr__(self, "e_aniso", float(self.e_aniso))
        object.__setattr__(self, "ramp_steps", int(self.ramp_steps))

    @classmethod
    def from_axes(cls, ex: float, ey: float, ramp_steps: int = 1000) -> "AnisoStaticStretch":
        """The stretch by ``1 + ex`` along x and ``1 + ey`` along y."""
        e, a = split_stretches(ex, ey)
        return cls(e, a, ramp_steps)

    @property
    def factors(self) -> tuple[float, float]:
        """Final stretch factors ``(1 + e_x, 1 + e_y)``."""
        return axis_stretches(self.e, self.e_aniso)

    @property
    def active(self) -> bool:
        return self.e != 0.0 or self.e_aniso != 0.0

    def retarget(self, p0: float, e: float) -> "AnisoStaticStretch":
        return replace(self, e=float(e))

    def with_anisotropy(self, e_aniso: float) -> "AnisoStaticStretch":
        """The same stretch with another anisotropy (the library's second grid axis)."""
        return replace(self, e_aniso=float(e_aniso))

    def image_gradient(self, phase) -> np.ndarray:
        """Deformation gradient after the phase (the image is taken stretched)."""
        fx, fy = self.factors
        u = ramp_fraction(phase.steps, self.ramp_steps)
        return upper_triangular(1.0 + (fx - 1.0) * u, 1.0 + (fy - 1.0) * u)

    def measurement(self, m: Measured, scene, phase) -> Measured:
        F = self.image_gradient(phase)
        f = math.sqrt(F[0, 0] * F[1, 1])  # areal stretch: e at the end of the ramp
        return Measured(length=m.length * f, felt=m.felt * f, p0_factor=m.p0_factor)

    def record(self, ctx) -> AxisRampParams:
        fx, fy = self.factors
        return AxisRampParams(fx=float(fx), fy=float(fy), ramp=int(self.ramp_steps))


@njit(cache=True)
def _ramp(f, t, ramp):
    if t >= ramp:
        return f
    return 1.0 + (f - 1.0) * t / ramp


@njit(cache=True)
def axis_ramp_deform(t, s, r, rng):
    """Coordinates and box from the ramp's stretches at step ``t`` to those at ``t + 1``."""
    deform_affine(s, _ramp(r.fx, t, r.ramp), _ramp(r.fy, t, r.ramp), 0.0,
                  _ramp(r.fx, t + 1, r.ramp), _ramp(r.fy, t + 1, r.ramp), 0.0)
