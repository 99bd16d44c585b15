"""Active junction noise: every junction's line tension fluctuates (Ornstein–Uhlenbeck)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..engine.kernels import MAXN, _mi2
from ..jit import njit
from .base import Effect, check_number

__all__ = ["TensionFluctuations"]


class TensionParams(NamedTuple):
    nb: np.ndarray      # (C, M) junction table of each cell: the larger cell across it (-1: free)
    used: np.ndarray    # (C,) slots in use (the table of cell a is nb[a, :used[a]])
    lam: np.ndarray     # (C, M) the junction's line tension fluctuation
    seen: np.ndarray    # (C, M) clock value when the junction was last seen
    edge: np.ndarray    # (C, M, 4) per cell and edge position: cached (u, w, other cell, slot)
    clock: np.ndarray   # (1,) steps run with the effect so far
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
    while T1s elsewhere renumber edges; a junction created by a T1 starts from the stationary
    distribution. The tensions persist from phase to phase. Draws come from the scene's stream.

    Parameters
    ----------
    sigma : float
        Standard deviation of the line tension, in units of ``kp sqrt(a0)`` (>= 0; 0 is off).
    tau : float
        Correlation time (time units, > 0), default 1.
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
        C = ctx.n_cells
        ctx.run["tension"] = (np.full((C, MAXN), -1, np.int64), np.zeros(C, np.int64), np.zeros((C, MAXN)),
                              np.zeros((C, MAXN), np.int64), np.full((C, MAXN, 4), -1, np.int64),
                              np.zeros(1, np.int64))

    def record(self, ctx) -> TensionParams:
        nb, used, lam, seen, edge, clock = ctx.run["tension"]
        decay = math.exp(-ctx.core.dt / self.tau)
        return TensionParams(nb=nb, used=used, lam=lam, seen=seen, edge=edge, clock=clock, decay=decay,
                             kick=self.sigma * math.sqrt(max(0.0, 1.0 - decay * decay)), sigma=float(self.sigma))


@njit(cache=True, inline="always")
def _slot(nb, used, seen, a, b, now):
    """``(slot, fresh)``: the slot of junction (a, b) in a's table, or a free one (a slot is free
    when not seen in the last step: its junction is gone). ``fresh``: the junction is new, or came
    back after it was gone (it starts from the stationary distribution)."""
    free = -1
    for m in range(used[a]):
        if nb[a, m] == b:
            return m, seen[a, m] < now - 1
        if free < 0 and seen[a, m] < now - 1:
            free = m
    if free < 0:
        if used[a] < nb.shape[1]:
            free = used[a]
            used[a] += 1
        else:
            free = nb.shape[1] - 1  # a full table (more junctions than slots) reuses its last slot
    nb[a, free] = b
    return free, True


@njit(cache=True)
def _across(a, u, w, vc):
    """The cell other than ``a`` that shares the edge u-w (-1 if none)."""
    for i in range(3):
        c = vc[u, i]
        if c != a and (vc[w, 0] == c or vc[w, 1] == c or vc[w, 2] == c):
            return c
    return -1


@njit(cache=True)
def tension_forces(t, s, r, rng):
    """Advance every junction's tension one step and add its force to ``s.force``.

    A junction lives in the table of the smaller of its two cells. First every junction seen in
    the last step takes one Ornstein-Uhlenbeck step; then the smaller cell of every junction adds
    its force, finding the junction through a cache keyed by the edge's vertex pair, which T1s
    invalidate only where they happen.
    """
    r.clock[0] += 1
    now = r.clock[0]
    pos, cv, cn, vc, box, force = s.pos, s.cv, s.cn, s.vc, s.box, s.force
    nb, used, lam, seen, edge = r.nb, r.used, r.lam, r.seen, r.edge
    C = cn.shape[0]
    for a in range(C):
        for m in range(used[a]):
            if seen[a, m] == now - 1:
                lam[a, m] = r.decay * lam[a, m] + r.kick * rng.standard_normal()
    Lx = box[0]
    Ly = box[1]
    xy = box[2]
    for a in range(C):
        n = cn[a]
        for k in range(n):
            u = cv[a, k]
            w = cv[a, k + 1] if k + 1 < n else cv[a, 0]
            ok = edge[a, k, 0] == u and edge[a, k, 1] == w
            if ok:
                b = edge[a, k, 2]
                if b < a:
                    continue  # the junction's force is added from its smaller cell
                m = edge[a, k, 3]
                ok = nb[a, m] == b and seen[a, m] >= now - 1
            if not ok:
                b = _across(a, u, w, vc)
                if b < 0:
                    continue
                m = -1
                if b > a:
                    m, fresh = _slot(nb, used, seen, a, b, now)
                    if fresh:
                        lam[a, m] = r.sigma * rng.standard_normal()
                edge[a, k, 0] = u
                edge[a, k, 1] = w
                edge[a, k, 2] = b
                edge[a, k, 3] = m
                if b < a:
                    continue
            o = a
            seen[o, m] = now
            dx, dy = _mi2(pos[w, 0] - pos[u, 0], pos[w, 1] - pos[u, 1], Lx, Ly, xy)
            ln = np.sqrt(dx * dx + dy * dy)
            if ln <= 0.0:
                continue
            f = lam[o, m] / ln
            force[u, 0] += f * dx
            force[u, 1] += f * dy
            force[w, 0] -= f * dx
            force[w, 1] -= f * dy
