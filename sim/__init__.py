"""sim — a fast vertex-model simulator for cvtinfer's calibration libraries.

Light to import: numba kernels are compiled/loaded on the first :func:`simulate` call.

Examples
--------
>>> import sim
>>> scene = sim.scenes.static(p0=3.9, e=0.2, seed=1)
>>> scene.phases[-1].name
'stretch'
"""

from __future__ import annotations

__version__ = "0.1.0"

from . import effects, mechanics, scenes  # noqa: E402
from .effects import CyclicStretch, Motility, Noise, Quench, StaticStretch  # noqa: E402
from .errors import SceneError, SimulationError  # noqa: E402
from .scene import Phase, Scene  # noqa: E402
from .tissue import Tissue  # noqa: E402
from ._simulate import simulate  # noqa: E402

__all__ = ["simulate", "Scene", "Phase", "Tissue", "scenes", "effects", "SceneError",
           "SimulationError", "mechanics", "Motility", "Noise", "StaticStretch", "CyclicStretch", "Quench",
           "__version__"]
