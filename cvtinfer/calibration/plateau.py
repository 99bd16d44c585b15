"""When a simulated tissue has stopped changing: a plateau criterion on its observables.

A cyclic-stretch tissue relaxes slowly (its ⟨p⟩ and Δ_CVT still creep after 10⁵ steps), so a
library that runs every tissue for the scene's full length pays for steps most tissues do not
need, and one that stops at a fixed shorter length stops some too early. :class:`Plateau` is a
stop criterion for :func:`sim.simulate` (``stop=Plateau(), every=...``): at every check it
measures the tissue's ⟨p⟩, var(p), P(6) and Δ_CVT (the exact periodic network, with cvtinfer's
own measurement) and stops the run once none of them drifts any more.

The rule (:func:`plateaued`), at a check after ``s`` steps of the final phase:

1. the *window* is every check in the second half of the run so far (phase steps > s/2), and
   must hold at least ``min_checks`` of them; a window that grows with the run compares like
   with like as the relaxation slows down (for a power-law approach to the plateau the drift
   across such a window is a fixed fraction of what is left);
2. for each observable, the *drift* is the difference between the means of the window's later
   and earlier half (by step), and the *fluctuation* ``σ`` the standard deviation of the window's
   values about their least-squares line;
3. the tissue has plateaued when, for every observable, ``drift <= max(k σ √(4/n), tol)`` (``n``
   checks in the window: ``σ √(4/n)`` is the standard error of that difference of two means) and
   at least ``min_steps`` steps of the phase have run.

``tol`` is the floor where the dynamics is deterministic (no motility or noise in the final
phase: σ is then ~0, and the drift must fall below a drift too small to matter). The defaults
(:data:`DEFAULT_TOL`) are a fifth to a tenth of the scatter between replicate tissues as a
library's image views measure them (``models/cyclic.csv``, view ``img24``: median difference
between the two seeds of a grid point 0.008 in ⟨p⟩, 0.0017 in var(p), 0.035 in P(6), 0.0048 in
Δ_CVT). A steady trend of rate ``r`` moves the window's halves apart by ``r s / 4``, so it is
told from a plateau only once ``s > 4 tol / r``: ``min_steps`` sets the slowest trend caught.
The hard cap is the scene's own length: a tissue that never plateaus runs to the end. The steps
used are the tissue's ``meta["steps"]`` (and :attr:`Plateau.steps`).

Examples
--------
>>> import numpy as np
>>> steps = np.arange(1, 41) * 1000.0
>>> relaxing = {"mean_p": 4.0 + 0.2 * np.exp(-steps / 5000)}
>>> plateaued(steps[:6], {k: v[:6] for k, v in relaxing.items()}, tol={"mean_p": 0.002})
False
>>> plateaued(steps, relaxing, tol={"mean_p": 0.002})
True
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np

__all__ = ["Plateau", "plateaued", "OBSERVABLES", "DEFAULT_TOL"]

#: The observables the criterion watches (keys of :func:`cvtinfer.observables.summary.measure`).
OBSERVABLES = ("mean_p", "var_p", "p6", "delta_cvt")

#: Drift floors of a deterministic relaxation (see the module docstring): ⟨p⟩ to 0.002 (a fifth
#: of a typical library's seed-to-seed spread in ⟨p⟩ and of its image views' segmentation error),
#: var(p) to 2·10⁻⁴, P(6) to 0.01 (2.5 cells of 256), Δ_CVT to 0.001.
DEFAULT_TOL = {"mean_p": 0.002, "var_p": 3e-4, "p6": 0.01, "delta_cvt": 0.001}


def plateaued(steps: Sequence[float], series: Mapping[str, Sequence[float]], *, tol: Mapping[str, float],
              k: float = 3.0, min_checks: int = 4, min_steps: float = 0.0) -> bool:
    """Whether the series have plateaued at their last check (the rule of the module docstring).

    Parameters
    ----------
    steps : (m,) sequence of float
        Phase steps of the checks, increasing.
    series : mapping of str -> (m,) sequence of float
        Every watched observable's value at each check.
    tol : mapping of str -> float
        Drift floor of each observable (every key of ``series`` needs one).
    k : float
        How many standard errors of drift count as no drift.
    min_checks : int
        Checks the window must hold before any verdict.
    min_steps : float
        Phase steps before which the answer is always False.

    Returns
    -------
    bool
    """
    s = np.asarray(steps, dtype=float)
    if len(s) == 0 or s[-1] < min_steps:
        return False
    window = s > 0.5 * s[-1]
    n = int(window.sum())
    if n < max(int(min_checks), 2):
        return False
    sw = s[window]
    later = sw > 0.5 * (sw[0] + sw[-1])
    if later.all() or not later.any():
        return False
    for key, values in series.items():
        x = np.asarray(values, dtype=float)[window]
        if not np.all(np.isfinite(x)):
            return False
        drift = abs(x[later].mean() - x[~later].mean())
        slope, icept = np.polyfit(sw, x, 1) if n > 2 else (0.0, x.mean())
        sigma = float(np.std(x - (slope * sw + icept), ddof=min(2, n - 1)))
        if drift > max(k * sigma * np.sqrt(4.0 / n), float(tol[key])):
            return False
    return True


@dataclass
class Plateau:
    """Stop criterion for :func:`sim.simulate`: True once the tissue's observables have plateaued.

    One instance per tissue (it keeps the history it judges). Give the check interval to
    :func:`sim.simulate` as ``every`` (a whole number of cycles for cyclic stretch).

    Parameters
    ----------
    tol : mapping of str -> float
        Drift floors (default :data:`DEFAULT_TOL`); its keys are the observables watched.
    k : float
        Standard errors of drift that count as none (default 3).
    min_checks : int
        Checks in the window before any verdict (default 4).
    min_steps : int
        Phase steps before the first possible stop (default 0; see the module docstring for
        why a library wants a few hundred cycles).

    Attributes
    ----------
    history : list of dict
        ``{"phase_step": ..., observable: value, ...}`` of every check.
    steps : int or None
        Phase steps when it said stop (None while it has not).

    Examples
    --------
    >>> import sim
    >>> scene = sim.scenes.cyclic(p0=4.6, e=0.1, seed=3, n_cells=36, prep_motility_steps=300,
    ...                           prep_relax_steps=200, cycles=400)
    >>> crit = Plateau(min_steps=2000)
    >>> t = sim.simulate(scene, stop=crit, every=250)
    >>> t.meta["stopped_early"], crit.steps, t.meta["steps"], scene.total_steps
    (True, 10500, 11000, 20500)
    """

    tol: Mapping[str, float] = field(default_factory=lambda: dict(DEFAULT_TOL))
    k: float = 3.0
    min_checks: int = 4
    min_steps: int = 0
    history: list = field(default_factory=list)
    steps: int | None = None

    def __post_init__(self):
        unknown = set(self.tol) - set(OBSERVABLES)
        if unknown:
            raise ValueError(f"Plateau: unknown observable(s) {', '.join(sorted(unknown))}; watched can be "
                             f"{', '.join(OBSERVABLES)}")
        if not self.tol:
            raise ValueError("Plateau: tol must name at least one observable to watch")

    def __call__(self, tissue) -> bool:
        from cvtinfer.geometry.network import Network
        from cvtinfer.observables.summary import measure

        obs = measure(Network.from_tissue(tissue), extended=False)
        step = int(tissue.meta.get("phase_step", tissue.meta.get("step", len(self.history))))
        self.history.append({"phase_step": step, **{key: float(obs[key]) for key in self.tol}})
        done = plateaued([h["phase_step"] for h in self.history],
                         {key: [h[key] for h in self.history] for key in self.tol}, tol=self.tol, k=self.k,
                         min_checks=self.min_checks, min_steps=self.min_steps)
        if done:
            self.steps = step
        return done
