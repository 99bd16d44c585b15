"""Calibration jobs: simulate a scene at design points and measure each tissue in every view.

A *tissue job* (:func:`make_jobs`, :func:`run_job`) is one design point. A *preparation job*
(:func:`make_branch_jobs`, :func:`run_branch_job`) is every ``e`` of one ``(p0, replicate)`` of a
grid: the phases the scenes share (the preparation) run once and each stretch continues from that
checkpoint (:func:`sim.prepare`), so the tissues at different ``e`` differ by their stretch alone,
and the preparation is paid once instead of once per ``e``.
"""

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

__all__ = ["load_scene", "scene_at", "protocol_hash", "labels", "make_jobs", "run_job", "make_branch_jobs",
           "run_branch_job", "shared_phases"]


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

    t0 = time.process_time()
    scene = sim.Scene.from_dict(job["scene"])
    try:
        tissue = sim.simulate(scene)
    except sim.SimulationError as exc:
        return {"key": job["key"], "rows": [], "error": f"{type(exc).__name__}: {exc}",
                "cpu_s": time.process_time() - t0}
    out = _measured(job, scene, tissue)
    out["cpu_s"] = time.process_time() - t0
    return out


def _measured(job: Mapping[str, Any], scene, tissue) -> dict:
    """The rows of one simulated tissue (``job``: its key, views, seeds, truth), or its error."""
    import sim

    from cvtinfer import __version__
    from cvtinfer.errors import CvtinferError
    from cvtinfer.geometry.network import Network

    try:
        net = Network.from_tissue(tissue)
        rows = measure_views(net, [View(**{**v, "extra": tuple(map(tuple, v.get("extra", ())))}) for v in job["views"]],
                             job["measure_seed"])
    except (sim.SimulationError, CvtinferError) as exc:
        return {"key": job["key"], "rows": [], "error": f"{type(exc).__name__}: {exc}"}
    if not rows:
        return {"key": job["key"], "rows": [], "error": "no view of the tissue could be segmented"}
    truth = {**job["truth"], **labels(scene)}
    base = {**truth, "start": scene.start, "sim_seed": scene.seed, "n_cells_sim": scene.n_cells}
    if job.get("rigidity"):  # NaN and a reason in rigidity_error where a relaxation fails
        base.update(sim.rigidity.library_columns(tissue, scene))
    tail = {"version": __version__, "sim_version": sim.__version__, "scene_hash": scene.hash(),
            "protocol_hash": job["protocol"]}
    return {"key": job["key"], "rows": [{**base, **r, **tail} for r in rows]}


def shared_phases(scenes: Sequence) -> int:
    """How many leading phases ``scenes`` can share as one preparation: 0 unless they agree in
    everything but ``e`` and their later phases (constants, p0, seed, tissue), else
    :func:`sim.shared_phases`."""
    import sim

    scenes = list(scenes)
    head = [{k: v for k, v in sc.to_dict().items() if k not in ("phases", "e")} for sc in scenes]
    if any(d != head[0] for d in head[1:]):
        return 0
    return sim.shared_phases(scenes)


def make_branch_jobs(template, design: Sequence, *, views: Sequence[View] = DEFAULT_VIEWS,
                     rigidity: bool = False) -> list[dict] | None:
    """One job per preparation: every tissue of a grid at one ``(p0, replicate)``, all ``e``.

    The simulator seed is the preparation's, ``derive_seed(protocol + "/preparation", p0, 0,
    replicate)``, the same for every ``e`` of the group (that is what lets them share it); the
    measurement seed stays per tissue, as in :func:`make_jobs`. The tissues are byte for byte
    those of :func:`run_job` given the same scenes (``sim.prepare`` then ``sim.simulate(start=)``).

    Parameters
    ----------
    template : sim.Scene
    design : sequence of DesignPoint
        A grid design without nuisance (:func:`cvtinfer.calibration.design.grid_design`).
    views, rigidity
        As for :func:`make_jobs`.

    Returns
    -------
    list of dict or None
        The jobs, in the order the groups first appear in ``design``; None when the scene has
        no preparation that does not depend on ``e`` (nothing to share: use :func:`make_jobs`).
    """
    proto = protocol_hash(template)
    groups: dict[tuple, list] = {}
    for pt in design:
        if pt.nuisance:
            raise LibraryError("shared preparations need a grid design without nuisance (every tissue of a "
                               "(p0, replicate) prepared alike); build this design without branching")
        groups.setdefault((pt.p0, pt.replicate), []).append(pt)
    if not groups:
        return None
    # the preparation must not depend on e: probe the template at two stretches
    p0 = next(iter(groups))[0]
    if shared_phases([scene_at(template, p0, e, 0) for e in (0.0, 0.1234)]) == 0:
        return None
    jobs = []
    for (p0, rep), pts in groups.items():
        seed = derive_seed(proto + "/preparation", p0, 0.0, rep)
        tissues = [{"key": list(pt.key), "scene": scene_at(template, pt.p0, pt.e, seed).to_dict(),
                    "protocol": proto, "views": [asdict(v) for v in views],
                    "measure_seed": derive_seed(proto + "/measure", pt.p0, pt.e, pt.replicate),
                    "truth": {"p0": pt.p0, "e": pt.e, "seed": pt.replicate},
                    **({"rigidity": True} if rigidity else {})} for pt in pts]
        jobs.append({"key": [p0, rep], "protocol": proto, "tissues": tissues})
    return jobs


def run_branch_job(job: Mapping[str, Any]) -> dict:
    """Prepare once, then simulate and measure every tissue of a preparation job (a worker's job).

    Returns
    -------
    dict
        ``{"key": [p0, replicate], "rows": [...], "tissues": [{"key", "n_rows", "error"?}], "cpu_s",
        "prep_cpu_s"}``; a tissue whose stretch fails is reported in ``tissues`` and the others go
        on; when the preparation itself fails, every tissue carries its error.
    """
    import sim

    t0 = time.process_time()
    scenes = [sim.Scene.from_dict(t["scene"]) for t in job["tissues"]]
    out = {"key": job["key"], "rows": [], "tissues": []}
    try:
        prep = sim.prepare(scenes[0], shared_phases(scenes))
    except sim.SimulationError as exc:
        err = f"{type(exc).__name__} in the shared preparation: {exc}"
        out["tissues"] = [{"key": t["key"], "n_rows": 0, "error": err} for t in job["tissues"]]
        out["error"] = err
        out["cpu_s"] = out["prep_cpu_s"] = time.process_time() - t0
        return out
    out["prep_cpu_s"] = time.process_time() - t0
    for tjob, scene in zip(job["tissues"], scenes):
        try:
            res = _measured(tjob, scene, sim.simulate(scene, start=prep))
        except (sim.SimulationError, sim.SceneError, ValueError) as exc:  # ValueError: cannot continue from prep
            res = {"key": tjob["key"], "rows": [], "error": f"{type(exc).__name__}: {exc}"}
        out["rows"].extend(res["rows"])
        out["tissues"].append({"key": tjob["key"], "n_rows": len(res["rows"]),
                               **({"error": res["error"]} if res.get("error") else {})})
    if not out["rows"]:
        out["error"] = "; ".join(sorted({t["error"] for t in out["tissues"] if t.get("error")})[:3])
    out["cpu_s"] = time.process_time() - t0
    return out
