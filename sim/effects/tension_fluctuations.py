"""Active junction noise: every junction's line tension fluctuates (Ornstein–Uhlenbeck)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..jit import njit
from .base import Effect, check_number

__all__ = ["TensionFluctuations"]


class TensionParams(NamedTuple):
    cells: np.ndarray   # (E, 2) int64: per edge, the cells (left, right) its tension belongs to (-1: none yet)
    lam: np.ndarray     # (E,) the tension fluctuation of every edge's junction
    z: np.ndarray       # (E,) work array: this step's standard normal draws
    decay: float        # exp(-dt / tau)
    kick: float         # sigma sqrt(1 - exp(-2 dt / tau))
    sigma: float        # stationary standard deviation


@dataclass(frozen=True)
class TensionFluctuations(Effect):
    """Each junction (the edge between cells ``a`` and ``b``) carries an extra line tension
    ``λ_ab(t)``, an Ornstein–Uhlenbeck process of standard deviation ``sigma`` and correlation
    time ``tau``: energy ``Σ_ab λ_ab ℓ_ab``, force on a vertex ``λ_ab`` along each of its junctions
    (as in active vertex models with fluctuating junctional myosin, e.g. Curran et al. 2017,
    Krajnc et al. 2021).

    A junction is identified by its two cells, so it keeps its tension while its vertices move and
    while T1s elsewhere change the network; a junction created by a T1 starts from the stationary
    distribution. The tensions persist from phase to phase. Draws come from the scene's stream.

    Parameters
    ----------
    sigma : float
        Standard deviation of the line tension, in units of ``kp sqrt(a0)`` (>= 0; 0 is off).
    tau : float
        Correlation time (time units, > 0), default 1.

    Notes
    -----
    The tension lives on the edge of the step's half-edge tables (:mod:`sim.engine.halfedges`):
    edge ids survive T1 transitions, and a T1 changes the two cells of the flipped edge only
    (its new junction separates the two cells that were across it), so "edge ``e`` with cells
    ``(hc[e], hc[e + E])``" is the junction of those two cells. Each edge keeps the cell pair its
    tension belongs to; when the pair changes, the tension is drawn anew from the stationary law.
    (Two cells that share two edges, possible only in tiny periodic tissues, carry two independent
    tensions.)
    """

    sigma: float = 0.0
    tau: float = 1.0
    kind = "tension_fluctuations"
    hooks = {"forces": "tension_forces"}

    def __post_init__(self):
        check_number("TensionFluctuations", "sigma", self.sigma, lo=0.0)
        check_number("TensionFluctuations", "tau", self.tau, lo=0.0, lo_open=True)

    @property
    def active(self) -> bool:
        return self.sigma > 0

    def setup(self, ctx) -> None:
        E = 3 * ctx.n_cells  # edges of a 3-fold network on the torus (V = 2C, E = 3V/2)
        ctx.run["tension"] = (np.full((E, 2), -1, np.int64), np.zeros(E))

    def record(self, ctx) -> TensionParams:
        cells, lam = ctx.run["tension"]
        if ctx.state is not None and len(lam) != ctx.state.ea.shape[0]:
            raise ValueError(f"TensionFluctuations: the tissue has {ctx.state.ea.shape[0]} edges, the effect's "
                             f"tables {len(lam)} (not a closed 3-fold network on the torus?)")
        decay = math.exp(-ctx.core.dt / self.tau)
        return TensionParams(cells=cells, lam=lam, z=np.empty(len(lam)), decay=decay,
                             kick=self.sigma * math.sqrt(max(0.0, 1.0 - decay * decay)), sigma=float(self.sigma))


@njit(cache=True)
def _draw(rng, z):
    for e in range(z.shape[0]):
        z[e] = rng.standard_normal()


@njit(cache=True, fastmath={"contract"})
def _advance(hc, cells, lam, z, decay, kick, sigma):
    """One Ornstein–Uhlenbeck step of every edge's tension; an edge whose two cells changed (a T1
    flipped it) starts afresh from the stationary law. Branch-free, so it vectorises."""
    E = lam.shape[0]
    for e in range(E):
        L = hc[e]
        R = hc[e + E]
        same = (cells[e, 0] == L) & (cells[e, 1] == R)
        lam[e] = decay * lam[e] + kick * z[e] if same else sigma * z[e]
        cells[e, 0] = L
        cells[e, 1] = R


@njit(cache=True, fastmath={"contract"})
def _add_forces(ea, eb, hx, hy, hl, lam, force):
    """``force -= grad Σ_e λ_e ℓ_e``: each edge pulls its two vertices towards each other."""
    for e in range(ea.shape[0]):
        ln = hl[e]
        if ln > 0.0:
            f = lam[e] / ln
            fx = f * hx[e]
            fy = f * hy[e]
            a = np.uint64(ea[e])
            b = np.uint64(eb[e])
            force[a, 0] += fx
            force[a, 1] += fy
            force[b, 0] -= fx
            force[b, 1] -= fy


@njit(cache=True)
def tension_forces(t, s, r, rng):
    """Advance every junction's tension one step and add its force to ``s.force``.

    Uses the half-edge vectors and lengths of the current positions (``s.hx``, ``s.hy``, ``s.hl``),
    which the elastic step (:func:`sim.engine.kernels.core_step`) has just computed after its T1s
    and repairs.
    """
    _draw(rng, r.z)
    _advance(s.hc, r.cells, r.lam, r.z, r.decay, r.kick, r.sigma)
    _add_forces(s.ea, s.eb, s.hx, s.hy, s.hl, r.lam, s.force)
