"""sim — a fast vertex-model simulator for cvtinfer's calibration libraries.

Light to import: numba kernels are compiled/loaded on the first :func:`simulate` call.

Layout: :mod:`sim.scene` (scenes and phases), :mod:`sim.effects` (one module per effect),
:mod:`sim.meaning` (what a scene means for inference), :mod:`sim.scenes` (the built-in scenes),
:mod:`sim.box` (the periodic box), :mod:`sim.engine` (kernels, generated phase loops, driver),
:mod:`sim.mechanics` (energy, forces, T1s on a tissue, for checks), :mod:`sim.rigidity` (shear
modulus and T1 rate of a tissue), :mod:`sim.tissue` (the output).

Examples
--------
>>> import sim
>>> scene = sim.scenes.static(p0=3.9, e=0.2, seed=1)
>>> scene.phases[-1].name
'stretch'
"""

from __future__ import annotations

from ._version import __version__
from . import effects, mechanics, rigidity, scenes  # noqa: E402
from .box import Box  # noqa: E402
from .effects import (AnisoCyclicStretch, AnisoStaticStretch, AreaPolydispersity, CyclicStretch,  # noqa: E402
                      CyclicSurrogate, Motility, Noise, Quench, ShapeDispersion, SimpleShear, StaticStretch,
                      TensionFluctuations)
from .errors import SceneError, SimulationError  # noqa: E402
from .scene import Phase, Scene  # noqa: E402
from .tissue import Tissue  # noqa: E402
from ._simulate import prepare, shared_phases, simulate, simulate_branches, trajectory  # noqa: E402
from .engine.run import Checkpoint  # noqa: E402

__all__ = ["simulate", "prepare", "shared_phases", "simulate_branches", "trajectory", "Checkpoint", "Scene", "Phase", "Tissue", "Box",
           "scenes", "effects", "SceneError", "SimulationError", "mechanics", "rigidity", "Motility", "Noise", "StaticStretch",
           "CyclicStretch", "CyclicSurrogate", "Quench", "AreaPolydispersity", "ShapeDispersion", "TensionFluctuations",
           "AnisoStaticStretch", "AnisoCyclicStretch", "SimpleShear", "__version__"]
