"""Effects a phase can switch on, one frozen dataclass each.

Elasticity (the energy of the vertex model) is always on; a phase adds any of these:

* :class:`Motility` – self-propelled cell polarities with rotational diffusion;
* :class:`Noise` – thermal (Brownian) noise on the vertices;
* :class:`StaticStretch` – isotropic ramp of coordinates and box to ``1 + e``, then held;
* :class:`CyclicStretch` – isotropic sinusoidal stretch between ``1`` and ``1 + e``;
* :class:`Quench` – the target shape index lowered linearly to ``p0_final``, then held.

A phase with neither motility nor noise runs the purely elastic kernel, which draws no random
numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from .errors import SceneError

__all__ = ["Motility", "Noise", "StaticStretch", "CyclicStretch", "Quench", "EFFECT_KINDS",
           "effect_from_dict", "effect_to_dict"]


def _check_number(owner: str, name: str, value, *, lo=None, lo_open=False, integer=False):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SceneError(f"{owner}.{name} must be a number, got {value!r}")
    if integer and int(value) != value:
        raise SceneError(f"{owner}.{name} must be a whole number of steps, got {value!r}")
    if not math.isfinite(value):
        raise SceneError(f"{owner}.{name} must be finite, got {value!r}")
    if lo is not None and (value <= lo if lo_open else value < lo):
        rel = ">" if lo_open else ">="
        raise SceneError(f"{owner}.{name} must be {rel} {lo}, got {value!r}")


@dataclass(frozen=True)
class Motility:
    """Self-propelled cells (active vertex model, after Killeen et al. 2022).

    Every cell ``a`` carries a polarity ``n_a = (cos θ_a, sin θ_a)``, initially uniform at random,
    diffusing as ``dθ_a = sqrt(2 Dr dt) ξ``. A vertex moves with ``v0`` times the mean of the
    polarities of its three cells, on top of ``F/ζ``: equivalently, each cell pushes each of its
    vertices with force ``ζ v0 n_a / 3``.

    Parameters
    ----------
    v0 : float
        Self-propulsion speed (length per unit time), default 1.0.
    dr : float
        Rotational diffusion constant (per unit time), default 1.0.
    """

    v0: float = 1.0
    dr: float = 1.0
    kind = "motility"

    def __post_init__(self):
        _check_number("Motility", "v0", self.v0, lo=0.0)
        _check_number("Motility", "dr", self.dr, lo=0.0)


@dataclass(frozen=True)
class Noise:
    """Thermal noise: ``dr = F dt/ζ + sqrt(2 T dt/ζ) ξ`` per vertex coordinate.

    Parameters
    ----------
    temperature : float
        Noise temperature ``T`` (energy units), >= 0.
    """

    temperature: float = 0.0
    kind = "noise"

    def __post_init__(self):
        _check_number("Noise", "temperature", self.temperature, lo=0.0)


@dataclass(frozen=True)
class StaticStretch:
    """Isotropic stretch of all coordinates and the box, linear from 1 to ``1 + e`` over
    ``ramp_steps`` steps, then held for the rest of the phase.

    Parameters
    ----------
    e : float
        Fractional stretch (lengths scale by ``1 + e``, areas by ``(1 + e)**2``), > -1.
    ramp_steps : int
        Length of the ramp in steps, default 1000 (supplement), >= 1.
    """

    e: float
    ramp_steps: int = 1000
    kind = "static_stretch"

    def __post_init__(self):
        _check_number("StaticStretch", "e", self.e, lo=-1.0, lo_open=True)
        _check_number("StaticStretch", "ramp_steps", self.ramp_steps, lo=1, integer=True)
        object.__setattr__(self, "ramp_steps", int(self.ramp_steps))


@dataclass(frozen=True)
class CyclicStretch:
    """Isotropic sinusoidal stretch ``s(t) = 1 + e (1 - cos 2πt/T) / 2`` with period
    ``period_steps`` steps; a phase using it must last a whole number of periods, so it ends
    unstretched (``s = 1``).

    Parameters
    ----------
    e : float
        Maximum fractional stretch, > -1.
    period_steps : int
        Period ``T_H`` in steps, default 50 (supplement: ``T_H = 50 Δt``).
    """

    e: float
    period_steps: int = 50
    kind = "cyclic_stretch"

    def __post_init__(self):
        _check_number("CyclicStretch", "e", self.e, lo=-1.0, lo_open=True)
        _check_number("CyclicStretch", "period_steps", self.period_steps, lo=2, integer=True)
        object.__setattr__(self, "period_steps", int(self.period_steps))


@dataclass(frozen=True)
class Quench:
    """Target shape index lowered linearly from its current value to ``p0_final`` over
    ``ramp_steps`` steps, then held.

    Parameters
    ----------
    p0_final : float
        Final target shape index, > 0.
    ramp_steps : int
        Length of the ramp in steps, default 1000, >= 1.
    """

    p0_final: float
    ramp_steps: int = 1000
    kind = "quench"

    def __post_init__(self):
        _check_number("Quench", "p0_final", self.p0_final, lo=0.0, lo_open=True)
        _check_number("Quench", "ramp_steps", self.ramp_steps, lo=1, integer=True)
        object.__setattr__(self, "ramp_steps", int(self.ramp_steps))


EFFECT_KINDS = {cls.kind: cls for cls in (Motility, Noise, StaticStretch, CyclicStretch, Quench)}


def effect_to_dict(effect) -> dict:
    """``{"kind": ..., field: value, ...}`` of an effect."""
    d = {"kind": effect.kind}
    for f in fields(effect):
        d[f.name] = getattr(effect, f.name)
    return d


def effect_from_dict(d: dict):
    """Inverse of :func:`effect_to_dict`; raises :class:`SceneError` on unknown kinds/keys."""
    d = dict(d)
    kind = d.pop("kind", None)
    if kind not in EFFECT_KINDS:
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
