""":func:`simulate`, the public entry point (numba is imported on first call)."""

from __future__ import annotations

from typing import Callable

from . import __version__
from .scene import Scene
from .tissue import Tissue

__all__ = ["simulate"]


def simulate(scene: Scene, progress: Callable[[int, int, str], None] | None = None) -> Tissue:
    """Run ``scene`` and return the final tissue.

    Parameters
    ----------
    scene : Scene
        What to simulate (see :mod:`sim.scenes`).
    progress : callable, optional
        Called as ``progress(steps_done, steps_total, phase_name)`` every few thousand steps.

    Returns
    -------
    Tissue
        The state at the end of the protocol (for cyclic stretch: after a whole number of
        periods, i.e. unstretched, s = 1); ``meta`` records the scene and run statistics.

    Raises
    ------
    SimulationError
        If the dynamics becomes unstable (the message names scene, phase and step); no tissue
        is returned.
    SceneError
        If the scene cannot be set up (e.g. an odd cell count with a honeycomb start).

    Examples
    --------
    >>> import sim
    >>> t = sim.simulate(sim.scenes.static(p0=3.9, e=0.1, seed=1, n_cells=36,
    ...                                    prep_motility_steps=200, prep_relax_steps=200,
    ...                                    steps=200, ramp_steps=100))
    >>> t.n_cells, t.meta["scene"]
    (36, 'static')
    """
    if not isinstance(scene, Scene):
        raise TypeError(f"simulate() needs a sim.Scene, got {type(scene).__name__}; build one "
                        f"with sim.scenes.get(name, p0=..., e=...)")
    from ._engine import run

    state, summary = run(scene, progress)
    meta = {
        "scene": scene.name, "p0": scene.p0, "e": scene.e, "seed": scene.seed,
        "n_cells": scene.n_cells, "start": scene.start, "scene_hash": scene.hash(),
        "sim_version": __version__, "steps": scene.total_steps, "dt": scene.dt,
        "t1_threshold": scene.t1_threshold, "t1_length": scene.t1_length,
        "phases": [p.name for p in scene.phases],
        "final_box": [float(x) for x in state.box],
    }
    meta.update(summary)
    return state.tissue(meta)
