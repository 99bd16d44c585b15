"""Effects a scene can switch on, one module each (see :mod:`sim.effects.base` for the protocol).

Elasticity (the energy of the vertex model) is always on. Phase effects:

* :class:`Motility` – self-propelled cell polarities with rotational diffusion;
* :class:`Noise` – thermal (Brownian) noise on the vertices;
* :class:`StaticStretch` – isotropic ramp of coordinates and box to ``1 + e``, then held;
* :class:`CyclicStretch` – isotropic sinusoidal stretch between ``1`` and ``1 + e``;
* :class:`CyclicSurrogate` – the static stretch ``sqrt(1 + e)`` a fast cyclic stretch is felt as;
* :class:`AnisoStaticStretch` – anisotropic ramp to ``(1 + e_x, 1 + e_y)`` along the box axes, then held;
* :class:`AnisoCyclicStretch` – anisotropic sinusoidal stretch between ``1`` and ``(1 + e_x, 1 + e_y)``;
* :class:`SimpleShear` – simple shear ``x -> x + γ y`` of coordinates and box (tilt), ramped then held;
* :class:`Quench` – the target shape index lowered linearly to ``p0_final``, then held;
* :class:`TensionFluctuations` – active noise on every junction's line tension.

Tissue effects (listed in a scene's ``tissue``, acting in every phase):

* :class:`AreaPolydispersity` – per-cell target areas (lognormal, CV ``cv``);
* :class:`ShapeDispersion` – per-cell target shape indices (relative spread ``spread``).

A new effect is its own module plus one line in :data:`EFFECTS`.
"""

from __future__ import annotations

from dataclasses import fields

from ..errors import SceneError
from .aniso_cyclic_stretch import AnisoCyclicStretch
from .aniso_static_stretch import AnisoStaticStretch
from .area_polydispersity import AreaPolydispersity
from .base import Effect, Measured
from .cyclic_stretch import CyclicStretch
from .cyclic_surrogate import CyclicSurrogate
from .motility import Motility
from .noise import Noise
from .quench import Quench
from .shape_dispersion import ShapeDispersion
from .simple_shear import SimpleShear
from .static_stretch import StaticStretch
from .tension_fluctuations import TensionFluctuations

#: Every effect, in the order their hooks run within a step (and draw random numbers).
EFFECTS = (
    AreaPolydispersity,
    ShapeDispersion,
    StaticStretch,
    CyclicStretch,
    CyclicSurrogate,
    AnisoStaticStretch,
    AnisoCyclicStretch,
    SimpleShear,
    Quench,
    TensionFluctuations,
    Motility,
    Noise,
)

#: kind name -> effect class
EFFECT_KINDS = {cls.kind: cls for cls in EFFECTS}
#: position of each effect class in a step
ORDER = {cls: i for i, cls in enumerate(EFFECTS)}


def register(cls: type) -> type:
    """Register an effect defined outside this package (e.g. in a user's module or a benchmark),
    after the built-in ones; usable as a class decorator. Its module must be importable by name
    (the generated step loops import its hooks)."""
    global EFFECTS
    if not (isinstance(cls, type) and issubclass(cls, Effect) and cls.kind):
        raise SceneError(f"{cls!r} is not an effect class with a kind (see sim.effects.base)")
    if EFFECT_KINDS.get(cls.kind, cls) is not cls:
        raise SceneError(f"an effect of kind {cls.kind!r} is registered already")
    if cls not in ORDER:
        EFFECTS = EFFECTS + (cls,)
        EFFECT_KINDS[cls.kind] = cls
        ORDER[cls] = len(ORDER)
    return cls

__all__ = ["Effect", "Measured", "EFFECTS", "EFFECT_KINDS", "effect_from_dict", "effect_to_dict", "register",
           *(cls.__name__ for cls in EFFECTS)]


def effect_to_dict(effect: Effect) -> dict:
    """``{"kind": ..., field: value, ...}`` of an effect."""
    return effect.to_dict()


def effect_from_dict(d: dict) -> Effect:
    """Inverse of :func:`effect_to_dict`; raises :class:`SceneError` on unknown kinds/keys."""
    if not isinstance(d, dict):
        raise SceneError(f"an effect must be a table with a 'kind', got {d!r}")
    d = dict(d)
    kind = d.pop("kind", None)
    if not isinstance(kind, str) or kind not in EFFECT_KINDS:
        raise SceneError(f"unknown effect kind {kind!r}; valid kinds: {', '.join(EFFECT_KINDS)}")
    cls = EFFECT_KINDS[kind]
    names = {f.name for f in fields(cls)}
    extra = set(d) - names
    if extra:
        raise SceneError(f"effect {kind!r}: unknown parameter(s) {', '.join(sorted(extra))}; "
                         f"valid: {', '.join(sorted(names))}")
    try:
        return cls(**d)
    except TypeError as exc:
        raise SceneError(f"effect {kind!r}: {exc}") from None
