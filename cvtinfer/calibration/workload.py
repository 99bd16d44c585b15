"""How much simulation a scene or a calibration grid asks for, and the bounds on it.

A scene file, or a command line, can ask for work no machine can do (``--cells 1000000000``,
a phase of 10¹² steps, ``--seeds 10**9``): cvtinfer refuses such a request before it builds
anything, saying what it would cost, and shows progress with an estimate for long runs that it
accepts. The costs come from ``benchmarks/bench_sim.py`` (≈ 60 ns per cell and step without
motility, ≈ 86 with; 2 cores) and a measured ≈ 1.2 KiB per simulated cell; the bounds are
generous multiples of them.

=============================  ==============  ================================================
limit (environment variable)   default         what it bounds
=============================  ==============  ================================================
``CVTINFER_MAX_CELLS``         1 000 000       cells of one simulated tissue (≈ 2 GiB)
``CVTINFER_MAX_CELL_STEPS``    10¹²            cells × steps of one tissue (≈ 1 day)
``CVTINFER_MAX_JOBS``          100 000         tissues of one calibration grid
=============================  ==============  ================================================

A time step is refused when ``dt / ζ`` exceeds 1 in a phase that runs (every tested scene became
unstable above 0.05; ``docs/robustness.md``) or is below 10⁻⁹ (the vertices could not move).
:class:`sim.Scene` enforces the same default bounds itself (it cannot import cvtinfer); the limits
here can be lowered through their environment variables, and they price what they accept.

Examples
--------
>>> import os, sim
>>> scene = sim.scenes.static(p0=3.9, e=0.1, n_cells=256)
>>> round(estimate_seconds(scene), 1)
0.2
>>> os.environ["CVTINFER_MAX_CELLS"] = "10000"
>>> check_scene(scene.replace(n_cells=100_000))
Traceback (most recent call last):
...
cvtinfer.errors.InputError: scene 'static' asks for 100000 cells; at most 10000 are simulated ...
>>> del os.environ["CVTINFER_MAX_CELLS"]
"""

from __future__ import annotations

import os
from typing import Any

from cvtinfer.errors import CvtinferError, InputError
from cvtinfer.io.untrusted import limit

__all__ = ["estimate_seconds", "check_scene", "check_grid_work", "format_duration", "SECONDS_PER_CELL_STEP"]

#: Measured cost of one cell and one step (with motility, the dearer case), in seconds.
SECONDS_PER_CELL_STEP = 86e-9
DT_OVER_ZETA = (1e-9, 1.0)

_LIMITS = {"CVTINFER_MAX_CELLS": 1_000_000, "CVTINFER_MAX_CELL_STEPS": 10**12, "CVTINFER_MAX_JOBS": 100_000}


def _limit(name: str) -> int:
    return limit(name, _LIMITS[name])


def estimate_seconds(scene: Any) -> float:
    """Estimated CPU seconds to simulate ``scene`` (its cells × its steps × the measured cost)."""
    return float(scene.n_cells) * float(scene.total_steps) * SECONDS_PER_CELL_STEP


def format_duration(seconds: float) -> str:
    """``seconds`` in the largest unit that fits (``"3.2 h"``, ``"45 s"``)."""
    for unit, size in (("days", 86400.0), ("h", 3600.0), ("min", 60.0)):
        if seconds >= size:
            return f"{seconds / size:.3g} {unit}"
    return f"{seconds:.2g} s"


def check_scene(scene: Any, *, error: type[CvtinferError] = InputError, path: str | os.PathLike | None = None) -> float:
    """Refuse a scene whose size, length or time step is beyond the bounds; return its estimated seconds.

    Raises
    ------
    error
        Too many cells, too many cell-steps, or a time step outside ``DT_OVER_ZETA``; the
        message gives the request, the bound and the variable that raises it.
    """
    name = getattr(scene, "name", "?")
    cells, steps = int(scene.n_cells), int(scene.total_steps)
    max_cells = _limit("CVTINFER_MAX_CELLS")
    if cells > max_cells:
        raise error(f"scene {name!r} asks for {cells} cells; at most {max_cells} are simulated (about 1.2 KiB "
                    "each; set CVTINFER_MAX_CELLS to raise the limit)", path=path)
    work, max_work = cells * steps, _limit("CVTINFER_MAX_CELL_STEPS")
    if work > max_work:
        raise error(f"scene {name!r} asks for {cells} cells x {steps} steps, about "
                    f"{format_duration(estimate_seconds(scene))} of CPU; at most {max_work:.3g} cell-steps are run "
                    "(set CVTINFER_MAX_CELL_STEPS to raise the limit)", path=path)
    lo, hi = DT_OVER_ZETA
    for phase in scene.phases:
        if phase.steps == 0:
            continue
        ratio = float(scene.dt) / float(phase.zeta)
        if not lo <= ratio <= hi:
            why = ("a step that large moves vertices further than the forces allow (every tested scene "
                   "became unstable above dt/zeta = 0.05)") if ratio > hi else "the vertices could not move"
            raise error(f"scene {name!r}, phase {phase.name!r}: time step dt = {scene.dt:g} with zeta = "
                        f"{phase.zeta:g} gives dt/zeta = {ratio:.3g}, outside [{lo:g}, {hi:g}]: {why}", path=path)
    return estimate_seconds(scene)


def check_grid_work(template: Any, n_jobs: int, *, error: type[CvtinferError] = InputError) -> float:
    """Refuse a calibration grid that is too large, or whose tissues are; return its estimated CPU seconds."""
    per_tissue = check_scene(template, error=error)
    max_jobs = _limit("CVTINFER_MAX_JOBS")
    if n_jobs > max_jobs:
        raise error(f"the grid asks for {n_jobs} tissues, about {format_duration(n_jobs * per_tissue)} of CPU for the "
                    f"simulations alone; at most {max_jobs} are built in one library (set CVTINFER_MAX_JOBS to "
                    "raise the limit)")
    return n_jobs * per_tissue
