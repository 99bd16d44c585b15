"""Built-in scenes following the paper's supplement.

Every scene starts with the preparation of Killeen et al. (2022) as adapted in the supplement:
``prep_motility`` (3 000 steps with self-propelled cells, random initial polarities) then
``prep_relax`` (3 000 steps without motility), both with ζ = 1. Then:

``none``
    preparation only.
``static``
    ``stretch``: isotropic ramp to ``1 + e`` over 1 000 steps, held to 5 000 steps, ζ = 1.
``cyclic``
    ``cyclic``: sinusoid between 1 and ``1 + e``, period 50 steps, ζ = 100, 3 000 cycles
    (150 000 steps; the supplement gives no duration, a reference run needed 1–2 × 10⁵ steps
    to plateau). It ends on a whole period, so the returned state is unstretched (s = 1).
``quench``
    ``quench``: p0 lowered linearly to ``p0 / (1 + e)`` over 1 000 steps, held to 5 000, ζ = 1.
``static_surrogate``
    the static stretch ``sqrt(1 + e)`` that ``cyclic`` at ``e`` is felt as
    (:class:`~sim.effects.CyclicSurrogate`; fast-cycle average ``p0_eff = p0 / sqrt(1 + e)``): a
    cheap stand-in for ``cyclic``.
``aniso_static``
    ``stretch``: anisotropic ramp along the box axes to ``1 + e_x = (1 + e)(1 + e_aniso)``,
    ``1 + e_y = (1 + e)/(1 + e_aniso)`` over 1 000 steps, held to 5 000 steps, ζ = 1
    (:class:`~sim.effects.AnisoStaticStretch`; ``e_aniso = 0`` is ``static`` at ``e``).
``aniso_cyclic``
    ``cyclic``: the cyclic scene with the anisotropic peak stretches of ``aniso_static``
    (:class:`~sim.effects.AnisoCyclicStretch`), ending unstretched.

Every parameter can be overridden by keyword, see :data:`OVERRIDES`.

Examples
--------
>>> import sim
>>> scene = sim.scenes.static(p0=3.9, e=0.2, seed=1, n_cells=64)
>>> [p.name for p in scene.phases]
['prep_motility', 'prep_relax', 'stretch']
>>> sim.scenes.get("cyclic", p0=4.2, e=0.3, cycles=10).phases[-1].steps
500
"""

from __future__ import annotations

import math

from ..effects import (AnisoCyclicStretch, AnisoStaticStretch, CyclicStretch, CyclicSurrogate, Motility, Noise,
                       Quench, StaticStretch)
from ..errors import SceneError
from ..scene import Phase, Scene

__all__ = ["none", "static", "cyclic", "quench", "static_surrogate", "aniso_static", "aniso_cyclic", "get", "NAMES",
           "OVERRIDES"]

#: keyword overrides every builder accepts, with their defaults
OVERRIDES = {
    "n_cells": 256,
    "start": "honeycomb",
    "dt": 0.01,
    "ka": 1.0,
    "kp": 1.0,
    "a0": 1.0,
    "t1_threshold": 0.01,
    "t1_length": 0.02,
    "prep_zeta": 1.0,
    "prep_motility_steps": 3000,
    "prep_relax_steps": 3000,
    "v0": 0.5,
    "dr": 1.0,
    "noise": 0.0,         # thermal-noise temperature added to every phase (0: off)
    "zeta": None,         # main-phase friction: 1 (static, quench), 100 (cyclic)
    "steps": None,        # main-phase steps: 5000 (static, quench), cycles * period (cyclic)
    "ramp_steps": 1000,   # static stretch / quench ramp
    "period_steps": 50,   # cyclic period T_H in steps
    "cycles": 3000,       # cyclic: number of periods (ignored when steps is given)
}

_SCENE_KEYS = ("n_cells", "start", "dt", "ka", "kp", "a0", "t1_threshold", "t1_length")


def _options(kw: dict) -> dict:
    extra = set(kw) - set(OVERRIDES)
    if extra:
        raise SceneError(f"unknown scene parameter(s) {', '.join(sorted(extra))}; valid: "
                         f"{', '.join(OVERRIDES)}")
    opts = dict(OVERRIDES)
    opts.update(kw)
    return opts


def _noise(o):
    return (Noise(o["noise"]),) if o["noise"] else ()


def _prep(o) -> tuple:
    return (
        Phase("prep_motility", o["prep_motility_steps"], o["prep_zeta"],
              (Motility(v0=o["v0"], dr=o["dr"]),) + _noise(o)),
        Phase("prep_relax", o["prep_relax_steps"], o["prep_zeta"], _noise(o)),
    )


def _scene(name, p0, e, seed, o, main=()):
    return Scene(name=name, p0=p0, e=e, seed=seed, phases=_prep(o) + tuple(main),
                 **{k: o[k] for k in _SCENE_KEYS})


def none(p0: float, e: float = 0.0, seed: int = 0, **overrides) -> Scene:
    """Preparation only (homogeneous state at ``p0``); ``e`` is recorded, not applied."""
    o = _options(overrides)
    return _scene("none", p0, e, seed, o)


def static(p0: float, e: float = 0.0, seed: int = 0, **overrides) -> Scene:
    """Preparation, then static isotropic stretch to ``1 + e`` (ramp 1 000 steps, ζ = 1).

    Parameters
    ----------
    p0 : float
        Target shape index.
    e : float
        Fractional stretch.
    seed : int
        Random seed.
    **overrides
        Any key of :data:`OVERRIDES`.
    """
    o = _options(overrides)
    steps = 5000 if o["steps"] is None else o["steps"]
    zeta = 1.0 if o["zeta"] is None else o["zeta"]
    main = Phase("stretch", steps, zeta, (StaticStretch(e, o["ramp_steps"]),) + _noise(o))
    return _scene("static", p0, e, seed, o, (main,))


def static_surrogate(p0: float, e: float = 0.0, seed: int = 0, **overrides) -> Scene:
    """The static stretch ``sqrt(1 + e)`` that cyclic stretch at ``e`` is felt as (ramped over 1 000
    steps, held to 5 000, ζ = 1): a cheap surrogate of ``cyclic`` at ``e``, with its meaning."""
    o = _options(overrides)
    steps = 5000 if o["steps"] is None else o["steps"]
    zeta = 1.0 if o["zeta"] is None else o["zeta"]
    main = Phase("stretch", steps, zeta, (CyclicSurrogate(e, o["ramp_steps"]),) + _noise(o))
    return _scene("static_surrogate", p0, e, seed, o, (main,))


def cyclic(p0: float, e: float = 0.0, seed: int = 0, **overrides) -> Scene:
    """Preparation, then cyclic isotropic stretch between 1 and ``1 + e`` (ζ = 100).

    The phase lasts ``cycles`` periods of ``period_steps`` (default 3 000 × 50 = 150 000
    steps), or ``steps`` if given (a multiple of ``period_steps``); it ends unstretched.
    """
    o = _options(overrides)
    per = o["period_steps"]
    steps = o["cycles"] * per if o["steps"] is None else o["steps"]
    zeta = 100.0 if o["zeta"] is None else o["zeta"]
    main = Phase("cyclic", steps, zeta, (CyclicStretch(e, per),) + _noise(o))
    return _scene("cyclic", p0, e, seed, o, (main,))


def quench(p0: float, e: float = 0.0, seed: int = 0, **overrides) -> Scene:
    """Preparation at ``p0``, then ``p0`` lowered linearly to ``p0 / (1 + e)`` (ζ = 1)."""
    o = _options(overrides)
    steps = 5000 if o["steps"] is None else o["steps"]
    zeta = 1.0 if o["zeta"] is None else o["zeta"]
    if not e > -1.0:
        raise SceneError(f"quench needs e > -1, got {e!r}")
    main = Phase("quench", steps, zeta, (Quench(p0 / (1.0 + e), o["ramp_steps"]),) + _noise(o))
    return _scene("quench", p0, e, seed, o, (main,))


def aniso_static(p0: float, e: float = 0.0, seed: int = 0, e_aniso: float = 0.0, **overrides) -> Scene:
    """Preparation, then static anisotropic stretch along the box axes (ramp 1 000 steps, ζ = 1).

    Parameters
    ----------
    p0 : float
        Target shape index.
    e : float
        Isotropic (areal) stretch: cell areas scale by ``(1 + e)**2``.
    seed : int
        Random seed.
    e_aniso : float
        Anisotropy: ``1 + e_x = (1 + e)(1 + e_aniso)`` along x, ``1 + e_y = (1 + e)/(1 + e_aniso)``
        along y (:class:`~sim.effects.AnisoStaticStretch`).
    **overrides
        Any key of :data:`OVERRIDES`.
    """
    o = _options(overrides)
    steps = 5000 if o["steps"] is None else o["steps"]
    zeta = 1.0 if o["zeta"] is None else o["zeta"]
    main = Phase("stretch", steps, zeta, (AnisoStaticStretch(e, e_aniso, o["ramp_steps"]),) + _noise(o))
    return _scene("aniso_static", p0, e, seed, o, (main,))


def aniso_cyclic(p0: float, e: float = 0.0, seed: int = 0, e_aniso: float = 0.0, **overrides) -> Scene:
    """Preparation, then cyclic anisotropic stretch along the box axes (ζ = 100), ending unstretched:
    the peaks of :func:`aniso_static` at ``(e, e_aniso)``, the period and duration of :func:`cyclic`."""
    o = _options(overrides)
    per = o["period_steps"]
    steps = o["cycles"] * per if o["steps"] is None else o["steps"]
    zeta = 100.0 if o["zeta"] is None else o["zeta"]
    main = Phase("cyclic", steps, zeta, (AnisoCyclicStretch(e, e_aniso, per),) + _noise(o))
    return _scene("aniso_cyclic", p0, e, seed, o, (main,))


_BUILDERS = {"none": none, "static": static, "cyclic": cyclic, "quench": quench,
             "static_surrogate": static_surrogate, "aniso_static": aniso_static, "aniso_cyclic": aniso_cyclic}
#: names accepted by :func:`get`
NAMES = tuple(_BUILDERS)


def get(name: str, p0: float, e: float = 0.0, seed: int = 0, **overrides) -> Scene:
    """Build the built-in scene ``name``.

    Raises
    ------
    SceneError
        If ``name`` is unknown (the message lists the valid names) or an override is invalid.
    """
    try:
        builder = _BUILDERS[name]
    except (KeyError, TypeError):
        raise SceneError(f"unknown scene {name!r}; valid scenes: {', '.join(NAMES)}") from None
    return builder(p0, e, seed, **overrides)
