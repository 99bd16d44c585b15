"""Polydisperse cells: every cell its own target area (lognormal about the tissue's a0)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .base import Effect, check_number, standard_normal_scores

__all__ = ["AreaPolydispersity"]


@dataclass(frozen=True)
class AreaPolydispersity(Effect):
    """Per-cell target areas ``a0_c = a0 w_c``: ``w`` lognormal with coefficient of variation
    ``cv``, rescaled to mean exactly 1 (so the box, of area ``N a0``, is at the tissue's mean target).

    Cells are assigned their targets at random (no spatial correlation), from a random stream of
    the effect's own (the scene's other draws are unchanged). ``cv = 0`` is the homogeneous tissue.
    A tissue property: list it in the scene's ``tissue``.

    Parameters
    ----------
    cv : float
        Coefficient of variation of the target areas, in [0, 1.5] (MDCK: area CV 0.2–0.45).
    """

    cv: float = 0.0
    kind = "area_polydispersity"
    scope = "tissue"

    def __post_init__(self):
        check_number("AreaPolydispersity", "cv", self.cv, lo=0.0, hi=1.5)

    @property
    def active(self) -> bool:
        return self.cv > 0

    def weights(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """(n,) relative target areas, mean exactly 1."""
        sigma = math.sqrt(math.log1p(self.cv ** 2))
        w = np.exp(sigma * standard_normal_scores(rng, n))
        return w / w.mean()

    def initial_targets(self, ctx) -> None:
        ctx.a0[:] = ctx.a0 * self.weights(ctx.substream(self.kind), ctx.n_cells)
