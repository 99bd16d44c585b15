"""Cells of different contractility: every cell its own target shape index."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .base import Effect, check_number, standard_normal_scores

__all__ = ["ShapeDispersion"]


@dataclass(frozen=True)
class ShapeDispersion(Effect):
    """Per-cell target shape indices ``p0_c = p0 (1 + spread z_c)``: ``z`` standard normal scores
    (mean 0 and standard deviation 1 exactly over the tissue, clipped at ±3), so the tissue's
    mean target is ``p0`` and its relative spread is ``spread``.

    A spread of ``p0`` between cells models cells of unequal cortical tension; with it,
    ``p0_eff < 3.81`` no longer decides rigidity (a rigid cluster of low-p0 cells can span a
    tissue whose mean is fluid): measure rigidity instead (``docs/interpretation.md``). Drawn from a
    random stream of the effect's own. A tissue property: list it in the scene's ``tissue``.

    Parameters
    ----------
    spread : float
        Relative standard deviation of the target shape index, in [0, 0.25] (0 is homogeneous).
    """

    spread: float = 0.0
    kind = "shape_dispersion"
    scope = "tissue"

    def __post_init__(self):
        check_number("ShapeDispersion", "spread", self.spread, lo=0.0, hi=0.25)

    @property
    def active(self) -> bool:
        return self.spread > 0

    def factors(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """(n,) relative target shape indices, mean exactly 1."""
        z = np.clip(standard_normal_scores(rng, n), -3.0, 3.0)
        f = 1.0 + self.spread * z
        return f / f.mean()

    def initial_targets(self, ctx) -> None:
        ctx.p0[:] = ctx.p0 * self.factors(ctx.substream(self.kind), ctx.n_cells)
