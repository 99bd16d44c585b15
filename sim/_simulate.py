""":func:`simulate` and :func:`trajectory`, the public entry points (numba is imported on first call)."""

from __future__ import annotations

from typing import Callable

from ._version import __version__
from .scene import Scene
from .tissue import Tissue

__all__ = ["simulate", "trajectory"]


def _meta(scene: Scene, summary: dict, box) -> dict:
    meta = {
        "scene": scene.name, "p0": scene.p0, "e": scene.e, "seed": scene.seed,
        "n_cells": scene.n_cells, "start": scene.start, "scene_hash": scene.hash(),
        "sim_version": __version__, "steps": scene.total_steps, "dt": scene.dt,
        "t1_threshold": scene.t1_threshold, "t1_length": scene.t1_length,
        "phases": [p.name for p in scene.phases],
        "final_box": [float(x) for x in box],
    }
    meta.update(summary)
    return meta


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
    from .engine.run import run

    state, summary = run(scene, progress)
    return state.tissue(_meta(scene, summary, state.box))


def trajectory(scene: Scene, every: int, progress: Callable[[int, int, str], None] | None = None) -> list[Tissue]:
    """Run ``scene`` and return a frame every ``every`` steps (a simulated time-lapse).

    The protocol is cut into pieces of ``every`` steps (phases are split where they are longer),
    run one after the other on the same tissue with the same random stream, so the last frame is
    the tissue :func:`simulate` returns. Each frame's ``meta`` has ``step`` (steps done) and the
    cumulative counts ``n_t1`` (T1 transitions so far) and ``n_crossing_repairs``.

    Parameters
    ----------
    scene : Scene
    every : int
        Steps between frames (>= 1).

    Returns
    -------
    list of Tissue
        The frames, first the start (step 0), then every ``every`` steps, the last at the end.
    """
    if not isinstance(scene, Scene):
        raise TypeError(f"trajectory() needs a sim.Scene, got {type(scene).__name__}")
    if isinstance(every, bool) or not isinstance(every, int) or every < 1:
        raise ValueError(f"every must be a positive whole number of steps, got {every!r}")
    from .engine.run import run

    frames: list[Tissue] = []

    def keep(state, step: int, counts: dict) -> None:
        frames.append(state.tissue(_meta(scene, {**counts, "step": step}, state.box)))

    state, summary = run(scene, progress, every=every, on_frame=keep)
    if frames and frames[-1].meta["step"] == scene.total_steps:
        frames.pop()  # the end is the finalised tissue below
    frames.append(state.tissue(_meta(scene, {**summary, "step": scene.total_steps}, state.box)))
    return frames
