"""What a scene means for inference, derived from its effects (never from its name).

A calibration library labels each simulated tissue with the grid point ``(p0, e)`` it was run at,
and with the *effective* stretch ``e_eff`` that sets ``p0_eff = p0 / (1 + e_eff)``, the target
shape index the cells feel when the image is taken. Whether a control's reference area pins
``e`` depends on whether the measured tissue is stretched by a known function of ``e``. Both
follow from the effects: each says, in :meth:`~sim.effects.base.Effect.measurement`, how it
changes the measured lengths, the stretch felt and the target shape index; the phases are
composed in order.

Composition rules (documented in ``docs/scenes.md``): stretches multiply (lengths and felt
stretch), a quench sets the target shape index, and every effect that follows the grid's ``e``
takes the same ``e``. A scene where no effect follows ``e`` (``none``) has ``e_eff = 0`` at every
``e``.

Examples
--------
>>> import sim
>>> m = sim.scenes.cyclic(p0=4.2, e=0.3, cycles=10).meaning()
>>> round(m.e_eff, 6), m.area_pins_e, m.measured_phase
(0.140175, False, 'cyclic')
>>> sim.scenes.static(p0=3.9, e=0.2).meaning().area_pins_e
True
"""

from __future__ import annotations

from dataclasses import dataclass

from .effects.base import Measured

__all__ = ["Meaning", "meaning"]


@dataclass(frozen=True)
class Meaning:
    """The meaning of a scene at its own ``(p0, e)``.

    Attributes
    ----------
    e_eff : float
        Effective isotropic stretch: ``p0_eff = p0 / (1 + e_eff)``.
    p0_eff : float
        Target shape index the cells feel at measurement.
    image_stretch : float
        Lengths in the measured tissue over those of the unstretched tissue.
    area_pins_e : bool
        Whether the measured lengths follow ``e`` (then a control's mean cell area pins ``e``).
    measured_phase : str or None
        The phase the tissue is measured after (the last one).
    drivers : tuple of str
        Kinds of the effects that follow the calibration grid's ``e`` (or ``p0``).
    felt : float
        Isotropic stretch factor the cells feel at measurement (``sqrt(1 + e)`` under fast
        cyclic stretch); ``p0_eff = p0 * p0_factor / felt``.
    p0_factor : float
        Target shape index at measurement over the scene's ``p0`` (below 1 after a quench).
    """

    e_eff: float
    p0_eff: float
    image_stretch: float
    area_pins_e: bool
    measured_phase: str | None
    drivers: tuple[str, ...]
    felt: float = 1.0
    p0_factor: float = 1.0


def _measured(scene) -> Measured:
    m = Measured()
    for phase in scene.phases:
        for eff in scene.tissue + phase.effects:
            if eff.active:
                m = eff.measurement(m, scene, phase)
    return m


def meaning(scene) -> Meaning:
    """The :class:`Meaning` of ``scene`` (see the module docstring)."""
    m = _measured(scene)
    p0_eff = scene.p0 * m.p0_factor / m.felt
    drivers = tuple(dict.fromkeys(eff.kind for ph in scene.phases for eff in scene.tissue + ph.effects
                                  if eff.grid_fields))
    # The image pins e when its lengths move with e: compare two grid points of this protocol.
    lo, hi = (_measured(scene.retarget(e=v)).length for v in (0.1, 0.3))
    return Meaning(e_eff=scene.p0 / p0_eff - 1.0, p0_eff=p0_eff, image_stretch=m.length,
                   area_pins_e=abs(hi - lo) > 1e-9, measured_phase=scene.phases[-1].name if scene.phases else None,
                   drivers=drivers, felt=m.felt, p0_factor=m.p0_factor)
