""":func:`simulate`, :func:`prepare`, :func:`simulate_branches` and :func:`trajectory`, the public
entry points (numba is imported on first call)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Callable, Sequence

from ._version import __version__
from .scene import Scene
from .tissue import Tissue

if TYPE_CHECKING:  # pragma: no cover
    from .engine.run import Checkpoint

__all__ = ["simulate", "prepare", "shared_phases", "simulate_branches", "trajectory"]


def _meta(scene: Scene, summary: dict, box) -> dict:
    meta = {
        "scene": scene.name, "p0": scene.p0, "e": scene.e, "seed": scene.seed,
        "n_cells": scene.n_cells, "start": scene.start, "scene_hash": scene.hash(),
        "sim_version": __version__, "steps": scene.total_steps, "steps_planned": scene.total_steps,
        "dt": scene.dt, "t1_threshold": scene.t1_threshold, "t1_length": scene.t1_length,
        "phases": [p.name for p in scene.phases],
        "final_box": [float(x) for x in box],
    }
    summary = dict(summary)
    if "steps_run" in summary:
        meta["steps"] = summary.pop("steps_run")
    meta.update(summary)
    return meta


def _check_scene(scene, what: str) -> None:
    if not isinstance(scene, Scene):
        raise TypeError(f"{what}() needs a sim.Scene, got {type(scene).__name__}; build one "
                        f"with sim.scenes.get(name, p0=..., e=...)")


def _stopper(scene: Scene, stop: Callable[[Tissue], bool], every: int):
    """``on_frame`` for :func:`sim.engine.run.run` that asks ``stop`` every ``every`` steps of the
    final phase, after checking that those frames fall on whole periods of its effects."""
    if isinstance(every, bool) or not isinstance(every, int) or every < 1:
        raise ValueError(f"every must be a positive whole number of steps, got {every!r}")
    if not callable(stop):
        raise TypeError(f"stop must be a callable(tissue) -> bool, got {type(stop).__name__}")
    if not scene.phases:
        raise ValueError("a scene without phases cannot be stopped early")
    before = scene.total_steps - scene.phases[-1].steps
    for eff in scene.phases[-1].effects:
        period = getattr(eff, "period_steps", None)
        if period and every % period:
            raise ValueError(f"every={every} is not a whole number of {eff.kind} periods ({period} steps): a stop "
                             f"must fall where the cycle ends (s = 1)")

    def on_frame(state, step: int, counts: dict) -> bool:
        if step == before:
            return False  # the final phase has not begun
        frame = state.tissue(_meta(scene, {**counts, "steps_run": step, "step": step, "phase_step": step - before},
                                   state.box))
        return bool(stop(frame))

    return on_frame, before


def simulate(scene: Scene, progress: Callable[[int, int, str], None] | None = None, *,
             start: "Checkpoint | None" = None, stop: Callable[[Tissue], bool] | None = None,
             every: int | None = None) -> Tissue:
    """Run ``scene`` and return the final tissue.

    Parameters
    ----------
    scene : Scene
        What to simulate (see :mod:`sim.scenes`).
    progress : callable, optional
        Called as ``progress(steps_done, steps_total, phase_name)`` every few thousand steps.
    start : Checkpoint, optional
        Continue from a :func:`prepare` checkpoint instead of running the phases it ran: the
        result is the very tissue an uninterrupted run of ``scene`` gives (byte for byte), so a
        preparation can be shared by scenes that differ only after it. ValueError if ``scene``
        does not share the checkpoint's start (constants, p0, seed, first phases).
    stop : callable, optional
        ``stop(tissue) -> bool``, asked every ``every`` steps of the final phase with the tissue
        so far (its ``meta`` has ``step``, the steps run, and ``phase_step``, those of the final
        phase); True ends the run there (e.g. when the observables have plateaued). ``every``
        must be a whole number of the periods of the final phase's cyclic effects, so that a
        stop falls where a cycle ends (s = 1).
    every : int, optional
        Steps between two questions to ``stop`` (required with ``stop``).

    Returns
    -------
    Tissue
        The state at the end of the protocol (for cyclic stretch: after a whole number of
        periods, i.e. unstretched, s = 1); ``meta`` records the scene and run statistics:
        ``steps`` (steps run), ``steps_planned`` (the scene's), ``stopped_early``.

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
    >>> c = sim.scenes.cyclic(p0=4.2, e=0.2, seed=1, n_cells=36, prep_motility_steps=200,
    ...                       prep_relax_steps=200, cycles=40)
    >>> t = sim.simulate(c, stop=lambda frame: frame.meta["phase_step"] >= 500, every=100)
    >>> t.meta["steps"], t.meta["steps_planned"], t.meta["stopped_early"]
    (900, 2400, True)
    """
    _check_scene(scene, "simulate")
    from .engine.run import run

    if stop is None and every is not None:
        raise ValueError("every is the interval of the stop criterion; give stop too")
    on_frame, origin = (None, 0) if stop is None else _stopper(scene, stop, every)
    state, summary = run(scene, progress, start=start, every=every or 0, on_frame=on_frame, origin=origin)
    return state.tissue(_meta(scene, summary, state.box))


def prepare(scene: Scene, phases: int | None = None,
            progress: Callable[[int, int, str], None] | None = None) -> "Checkpoint":
    """Run the first ``phases`` phases of ``scene`` (default: all but the last) and keep the state.

    Returns a :class:`~sim.engine.run.Checkpoint` (arrays, per-cell targets, what the effects
    keep, the random generator's state) from which :func:`simulate` (``start=``) continues any
    scene with the same constants, ``p0``, seed and first phases, exactly as an uninterrupted run.

    Examples
    --------
    >>> import sim
    >>> base = sim.scenes.static(p0=3.9, e=0.0, seed=1, n_cells=36, prep_motility_steps=200,
    ...                          prep_relax_steps=200, steps=200, ramp_steps=100)
    >>> prep = sim.prepare(base)
    >>> a = sim.simulate(base.retarget(e=0.2), start=prep)
    >>> b = sim.simulate(base.retarget(e=0.2))
    >>> bool((a.vertices == b.vertices).all())
    True
    """
    _check_scene(scene, "prepare")
    from .engine.run import prepare as _prepare

    return _prepare(scene, phases, progress)


def simulate_branches(scenes: Sequence[Scene], progress: Callable[[int, int, str], None] | None = None, *,
                      make_stop: Callable[[Scene], Callable[[Tissue], bool]] | None = None,
                      every: int | None = None) -> list[Tissue]:
    """Simulate scenes that share a start once up to where they part, then each from there.

    The shared part is the longest run of leading phases that all ``scenes`` have in common (with
    the same constants, ``p0``, seed and tissue): the preparation, typically, when the scenes are
    one scene at several ``e`` (``[scene.retarget(e=e) for e in es]``). Every tissue equals the one
    :func:`simulate` gives for its scene, byte for byte; the shared phases are run once.

    Parameters
    ----------
    scenes : sequence of Scene
    progress : callable, optional
        As for :func:`simulate` (called by every part of the run).
    make_stop : callable, optional
        ``make_stop(scene)`` returns the ``stop`` criterion of that scene's branch (a fresh one per
        branch: a criterion keeps the history it judges), see :func:`simulate`.
    every : int, optional
        Interval of the stop criteria.

    Returns
    -------
    list of Tissue
        In the order of ``scenes``.

    Raises
    ------
    ValueError
        If the scenes share no start (different constants, p0, seed or tissue, or no common
        first phase): run them with :func:`simulate` instead.
    """
    scenes = list(scenes)
    if not scenes:
        return []
    for sc in scenes:
        _check_scene(sc, "simulate_branches")
    shared = shared_phases(scenes)
    if shared == 0:
        raise ValueError("scenes share no first phase: run them with sim.simulate instead")
    prep = prepare(scenes[0], shared, progress)
    for sc in scenes[1:]:
        why = prep.compatible(sc)
        if why is not None:
            raise ValueError(f"scenes share no start: scene {sc.name!r} differs from the first one ({why})")
    out = []
    for sc in scenes:
        stop = None if make_stop is None else make_stop(sc)
        out.append(simulate(sc, progress, start=prep, stop=stop, every=every if stop is not None else None))
    return out


def shared_phases(scenes: Sequence[Scene]) -> int:
    """How many leading phases all ``scenes`` have in common, at most all but the last of each.

    0 when they share no first phase. (Whether they also share constants, ``p0``, seed and
    tissue, :func:`simulate` checks against the checkpoint.)

    Examples
    --------
    >>> import sim
    >>> sim.shared_phases([sim.scenes.static(3.9, e) for e in (0.0, 0.2)])
    2
    """
    dicts = [[p.to_dict() for p in sc.phases] for sc in scenes]
    n = min(len(d) for d in dicts) - 1
    k = 0
    while k < n and all(d[k] == dicts[0][k] for d in dicts):
        k += 1
    return k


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
