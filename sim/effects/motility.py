"""Self-propelled cells (active vertex model, after Killeen et al. 2022)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..engine.kernels import rotate_unit
from ..jit import njit
from .base import Effect, check_number

__all__ = ["Motility"]


class MotilityParams(NamedTuple):
    pol: np.ndarray  # (C, 2) unit polarities, shared by every phase of a run
    third: float     # v0 / 3: each of a vertex's three cells pushes it with v0 n_a / 3
    sth: float       # sqrt(2 Dr dt): rotational diffusion step
    dr: float


@dataclass(frozen=True)
class Motility(Effect):
    """Self-propelled cells with rotational diffusion of their polarities.

    Every cell ``a`` carries a polarity ``n_a = (cos θ_a, sin θ_a)``, uniform at random at the start
    of the run, diffusing as ``dθ_a = sqrt(2 Dr dt) ξ``. A vertex moves with ``v0`` times the mean of
    the polarities of its three cells, on top of ``F/ζ``: equivalently, each cell pushes each of its
    vertices with force ``ζ v0 n_a / 3``.

    Parameters
    ----------
    v0 : float
        Self-propulsion speed (length per unit time), default 1.0; 0 switches it off.
    dr : float
        Rotational diffusion constant (per unit time), default 1.0.
    """

    v0: float = 1.0
    dr: float = 1.0
    kind = "motility"
    hooks = {"velocity": "motility_velocity"}

    def __post_init__(self):
        check_number("Motility", "v0", self.v0, lo=0.0)
        check_number("Motility", "dr", self.dr, lo=0.0)

    @property
    def active(self) -> bool:
        return self.v0 > 0

    def setup(self, ctx) -> None:
        theta = ctx.rng.uniform(0.0, 2.0 * np.pi, ctx.n_cells)
        ctx.run["polarity"] = np.ascontiguousarray(np.stack([np.cos(theta), np.sin(theta)], axis=1))

    def record(self, ctx) -> MotilityParams:
        return MotilityParams(pol=ctx.run["polarity"], third=self.v0 / 3.0,
                              sth=float(np.sqrt(2.0 * self.dr * ctx.core.dt)), dr=float(self.dr))


@njit(cache=True)
def motility_velocity(t, s, r, rng):
    """Add each vertex's self-propulsion to its velocity, then rotate the polarities."""
    vel = s.force
    vc = s.vc
    pol = r.pol
    third = r.third
    for v in range(vel.shape[0]):
        a = vc[v, 0]
        b = vc[v, 1]
        d = vc[v, 2]
        vel[v, 0] += third * (pol[a, 0] + pol[b, 0] + pol[d, 0])
        vel[v, 1] += third * (pol[a, 1] + pol[b, 1] + pol[d, 1])
    if r.dr != 0.0:
        sth = r.sth
        for c in range(pol.shape[0]):
            pol[c, 0], pol[c, 1] = rotate_unit(pol[c, 0], pol[c, 1], sth * rng.standard_normal())
