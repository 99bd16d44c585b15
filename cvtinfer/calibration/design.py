"""Which tissues a library holds: a grid of (p0, e) x seeds, or a space-filling design.

A *design point* is one tissue to simulate: its grid point ``(p0, e)``, a replicate number and
its nuisance values (:mod:`cvtinfer.calibration.nuisance`). :func:`grid_design` is the classic
grid without nuisance (``cvtinfer calibrate --p0 START:STOP:STEP``); :func:`sobol_design` draws
``n`` points of a scrambled Sobol sequence over ``(p0, e)`` and every nuisance dimension, so that
a few thousand tissues cover a ten-dimensional prior evenly (a grid would need millions).

Examples
--------
>>> pts = grid_design([3.8, 4.0], [0.0, 0.2], 2)
>>> len(pts), pts[0].key, pts[-1].key
(8, (3.8, 0.0, 0), (4.0, 0.2, 1))
>>> from cvtinfer.calibration.nuisance import DEFAULT_PRIOR
>>> pts = sobol_design(64, p0=(3.7, 5.8), e=(0.0, 0.5), prior=DEFAULT_PRIOR, seed=0)
>>> len(pts), pts[0].key, 3.7 <= pts[0].p0 <= 5.8
(64, (0,), True)
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from typing import Any, Iterable, Sequence

import numpy as np

from cvtinfer.errors import LibraryError

__all__ = ["DesignPoint", "grid_design", "sobol_design", "sobol_info", "design_hash"]


@dataclass(frozen=True)
class DesignPoint:
    """One tissue of a library.

    Attributes
    ----------
    key : tuple
        Its identity in the journal: ``(p0, e, seed)`` on a grid, ``(index,)`` in a Sobol design.
    p0, e : float
        The grid point (the scene is retargeted to it).
    replicate : int
        Replicate number at that point (enters the simulator seed).
    nuisance : dict
        Nuisance values (``{}``: the scene as it is, measured in the default views).
    """

    key: tuple
    p0: float
    e: float
    replicate: int
    nuisance: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"key": list(self.key), "p0": self.p0, "e": self.e, "replicate": self.replicate,
                "nuisance": self.nuisance}


def grid_design(p0s: Iterable[float], es: Iterable[float], seeds: int | Sequence[int]) -> list[DesignPoint]:
    """Every ``(p0, e)`` of the grid times ``seeds`` replicates, in canonical order, no nuisance."""
    seed_list = list(range(int(seeds))) if isinstance(seeds, (int, np.integer)) else [int(s) for s in seeds]
    es = list(es)
    return [DesignPoint(key=(round(float(p0), 10), round(float(e), 10), int(s)), p0=round(float(p0), 10),
                        e=round(float(e), 10), replicate=int(s))
            for p0 in p0s for e in es for s in seed_list]


def sobol_design(n: int, *, p0: tuple[float, float], e: tuple[float, float], prior, seed: int = 0) -> list[DesignPoint]:
    """``n`` tissues on a scrambled Sobol sequence over ``p0``, ``e`` and the prior's dimensions.

    Parameters
    ----------
    n : int
        Number of tissues (a power of two keeps the sequence balanced; others are truncated).
    p0, e : (lo, hi)
        Ranges of the target shape index and the stretch (uniform).
    prior : NuisancePrior
        The nuisance of every tissue.
    seed : int
        Scrambling seed of the sequence.
    """
    from scipy.stats import qmc

    if int(n) < 1:
        raise LibraryError(f"a design needs at least one tissue, got {n}")
    for name, (lo, hi) in (("p0", p0), ("e", e)):
        if not (np.isfinite(lo) and np.isfinite(hi) and hi >= lo):
            raise LibraryError(f"--{name}: need a range LO:HI with HI >= LO, got {lo}:{hi}")
    d = 2 + prior.n_dims
    m = int(np.ceil(np.log2(max(int(n), 2))))
    u = qmc.Sobol(d, scramble=True, seed=int(seed)).random_base2(m)[: int(n)]
    pts = []
    for i, row in enumerate(u):
        pts.append(DesignPoint(key=(i,), p0=round(float(p0[0] + (p0[1] - p0[0]) * row[0]), 10),
                               e=round(float(e[0] + (e[1] - e[0]) * row[1]), 10), replicate=i,
                               nuisance=prior.values(row[2:])))
    return pts


def sobol_info(*, p0: tuple[float, float], e: tuple[float, float], prior, seed: int = 0) -> dict:
    """How a :func:`sobol_design` with these arguments was drawn, for the model card's ``grid``."""
    return {"kind": "sobol", "seed": int(seed), "prior": prior.describe(),
            "p0": [float(v) for v in p0], "e": [float(v) for v in e]}


def design_hash(points: Sequence[DesignPoint]) -> str:
    """Identity of a design (hex, 16 characters), for journals and cards."""
    blob = json.dumps([p.to_dict() for p in points], sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]
