"""One job per grid point: simulate the scene there and measure the tissue in every view."""

from __future__ import annotations

import math
import os
import time
from dataclasses import asdict
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from cvtinfer.calibration.grid import derive_seed
from cvtinfer.calibration.views import DEFAULT_VIEWS, View, measure_views
from cvtinfer.errors import LibraryError

__all__ = ["load_scene", "scene_at", "protocol_hash", "labels", "make_jobs", "run_job"]


def load_scene(scene: Any, **overrides):
    """A template :class:`sim.Scene` from a built-in name, a TOML path or a Scene.

    Parameters
    ----------
    scene : str, os.PathLike or sim.Scene
        ``"static"`` (any name of ``sim.scenes.NAMES``), a path to a scene TOML, or a Scene.
    **overrides
        Built-in scenes only: keyword overrides of ``sim.scenes.get`` (``n_cells``, steps ...).

    Raises
    ------
    LibraryError
        Unknown scene name (listing the valid ones), or overrides given with a TOML scene.
    """
    import sim

    if isinstance(scene, sim.Scene):
        if overrides:
            raise LibraryError("overrides apply to built-in scene names only, not to a Scene object")
        return scene
    text = os.fspath(scene)
    if text in sim.scenes.NAMES:
        try:
            return sim.scenes.get(text, p0=4.0, e=0.0, seed=0, **overrides)
        except sim.SceneError as exc:
            raise LibraryError(str(exc)) from None
    if text.endswith(".toml") or os.path.exists(text):
        if overrides:
            raise LibraryError(f"{text}: overrides apply to built-in scene names only; edit the TOML instead")
        try:
            from cvtinfer.io.untrusted import read_scene

            return read_scene(text, error=LibraryError)
        except sim.SceneError as exc:
            raise LibraryError(str(exc)) from None
    raise LibraryError(f"unknown scene {text!r}; valid scenes: {', '.join(sim.scenes.NAMES)}, or a scene TOML file")


def scene_at(template, p0: float, e: float, seed: int):
    """The template scene at grid point ``(p0, e)`` with simulator seed ``seed``
    (:meth:`sim.Scene.retarget`: every effect that follows the grid takes the point)."""
    return template.retarget(p0=float(p0), e=float(e), seed=int(seed))


def protocol_hash(template) -> str:
    """Hash of a scene's protocol, independent of its p0, e and seed (the library's cache key)."""
    return template.protocol_hash()


def labels(scene) -> dict:
    """The truth columns of a library row for a scene at its grid point, from its meaning.

    ``e_eff`` and ``p0_eff = p0 / (1 + e_eff)`` come from :meth:`sim.Scene.meaning` (the effects),
    never from the scene's name.
    """
    m = scene.meaning()
    return {"p0": float(scene.p0), "e": float(scene.e), "e_eff": float(m.e_eff), "p0_eff": float(m.p0_eff)}


def make_jobs(template, design: Sequence, *, views: Sequence[View] = DEFAULT_VIEWS, rigidity: bool = False) -> list[dict]:
    """The job specs (plain dicts, picklable) of a design, in its order.

    Parameters
    ----------
    template : sim.Scene
        The protocol.
    design : sequence of DesignPoint
        The tissues (:mod:`cvtinfer.calibration.design`).
    views : sequence of View
        How tissues without drawn microscope settings are measured.
    rigidity : bool
        Also measure every tissue's shear modulus and T1 rate (:func:`sim.rigidity.library_columns`;
        about twice the simulation's CPU time).
    """
    from cvtinfer.calibration.nuisance import apply, views_for

    proto = protocol_hash(template)
    jobs = []
    for pt in design:
        sim_seed = derive_seed(proto, pt.p0, pt.e, pt.replicate)
        scene = apply(scene_at(template, pt.p0, pt.e, sim_seed), pt.nuisance)
        nuisance = {k: v for k, v in pt.nuisance.items() if k != "views"}
        jobs.append({
            "key": list(pt.key),
            "scene": scene.to_dict(),
            "protocol": proto,
            "views": [asdict(v) for v in views_for(pt.nuisance, views)],
            "measure_seed": derive_seed(proto + "/measure", pt.p0, pt.e, pt.replicate),
            "truth": {"p0": pt.p0, "e": pt.e, "seed": pt.replicate, **nuisance},
            **({"rigidity": True} if rigidity else {}),
        })
    return jobs


def run_job(job: Mapping[str, Any]) -> dict:
    """Simulate and measure one tissue of a design (runs in a worker process).

    Returns
    -------
    dict
        ``{"key": [...], "rows": [...], "cpu_s": float}`` or, when the simulation or every
        measurement fails, ``{"key": ..., "rows": [], "error": "..."}``.
    """
    import sim

    from cvtinfer import __version__
    from cvtinfer.errors import CvtinferError
    from cvtinfer.geometry.network import Network

    t0 = time.process_time()
    scene = sim.Scene.from_dict(job["scene"])
    try:
        tissue = sim.simulate(scene)
        net = Network.from_tissue(tissue)
        rows = measure_views(net, [View(**{**v, "extra": tuple(map(tuple, v.get("extra", ())))}) for v in job["views"]],
                             job["measure_seed"])
    except (sim.SimulationError, CvtinferError) as exc:
        return {"key": job["key"], "rows": [], "error": f"{type(exc).__name__}: {exc}",
                "cpu_s": time.process_time() - t0}
    if not rows:
        return {"key": job["key"], "rows": [], "error": "no view of the tissue could be segmented",
                "cpu_s": time.process_time() - t0}
    truth = {**job["truth"], **labels(scene)}
    base = {**truth, "start": scene.start, "sim_seed": scene.seed, "n_cells_sim": scene.n_cells}
    if job.get("rigidity"):  # NaN and a reason in rigidity_error where a relaxation fails
        base.update(sim.rigidity.library_columns(tissue, scene))
    tail = {"version": __version__, "sim_version": sim.__version__, "scene_hash": scene.hash(),
            "protocol_hash": job["protocol"]}
    out = [{**base, **r, **tail} for r in rows]
    return {"key": job["key"], "rows": out, "cpu_s": time.process_time() - t0}
