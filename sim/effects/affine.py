"""Affine deformations of the periodic box: the kernel the anisotropic stretches and the simple
shear share, and the deformation gradient of a whole scene.

Every deformation here is an upper-triangular deformation gradient relative to the box at the
start of the phase (``State.box_ref``)::

    F = [[fx, g],
         [0, fy]]

stretches ``fx``, ``fy`` along the box axes x and y and a simple shear ``g`` (x moves by
``g * y``). Such an ``F`` keeps the first lattice vector ``(Lx, 0)`` along x, so the box stays a
box of :mod:`sim.box` (lattice ``(Lx, 0)``, ``(xy, Ly)``) whatever the deformation: a stretch at
another angle θ is the same tissue rotated by θ, which is how the library treats θ (the
observables rotate with the tissue; ``docs/simulator.md``, "Anisotropic stretch and shear").

The tilt ``xy`` is reduced into ``[-Lx/2, Lx/2]`` after every step (``b -> b - k a`` spans the
same lattice), so the minimum image of :mod:`sim.box` stays the nearest image under any amount
of shear.

:func:`image_deformation` composes the deformations of a scene's phases into the one gradient
that maps the unstretched tissue to the imaged one; :func:`principal_stretches` reads the
principal stretches ``1 + e1 >= 1 + e2`` and the axis of ``e1`` off it.
"""

from __future__ import annotations

import math

import numpy as np

from ..jit import njit
from .base import Measured

__all__ = ["deform_affine", "upper_triangular", "image_deformation", "principal_stretches", "ramp_fraction",
           "cycle_fraction"]


def upper_triangular(fx: float, fy: float, g: float = 0.0) -> np.ndarray:
    """The (2, 2) deformation gradient ``[[fx, g], [0, fy]]``."""
    return np.array([[float(fx), float(g)], [0.0, float(fy)]])


def ramp_fraction(steps: int, ramp: int) -> float:
    """How far a linear ramp of ``ramp`` steps has come after ``steps`` steps (0 ... 1)."""
    return 1.0 if steps >= ramp else steps / ramp


def cycle_fraction(steps: int, period: int) -> float:
    """``(1 - cos 2π t/T) / 2`` after ``steps`` steps of a cycle of ``period`` steps (0 at whole periods)."""
    return 0.5 * (1.0 - math.cos(2.0 * math.pi * steps / period))


@njit(cache=True)
def deform_affine(s, fx0, fy0, g0, fx1, fy1, g1):
    """Carry coordinates and box from the gradient ``F0 = [[fx0, g0], [0, fy0]]`` to ``F1`` (both
    relative to ``s.box_ref``): vertices move by ``G = F1 F0^-1``, the box becomes ``F1`` applied
    to the reference lattice, with its tilt reduced into ``[-Lx/2, Lx/2]``."""
    if fx0 == fx1 and fy0 == fy1 and g0 == g1:
        return
    # G = F1 F0^-1 with F0^-1 = [[1/fx0, -g0/(fx0 fy0)], [0, 1/fy0]]
    gxx = fx1 / fx0
    gyy = fy1 / fy0
    gxy = g1 / fy0 - fx1 * g0 / (fx0 * fy0)
    pos = s.pos
    for v in range(pos.shape[0]):
        y = pos[v, 1]
        pos[v, 0] = gxx * pos[v, 0] + gxy * y
        pos[v, 1] = gyy * y
    ref = s.box_ref
    box = s.box
    lx = fx1 * ref[0]
    ly = fy1 * ref[1]
    xy = fx1 * ref[2] + g1 * ref[1]
    xy -= lx * np.floor(xy / lx + 0.5)
    box[0] = lx
    box[1] = ly
    box[2] = xy


def _phase_gradient(eff, scene, phase) -> np.ndarray:
    """The deformation gradient of one active effect over its phase (image frame)."""
    if hasattr(eff, "image_gradient"):
        return np.asarray(eff.image_gradient(phase), dtype=np.float64)
    f = eff.measurement(Measured(), scene, phase).length  # an isotropic effect: lengths scale by f
    return np.eye(2) * f


def image_deformation(scene) -> np.ndarray:
    """The (2, 2) deformation gradient from the unstretched tissue to the imaged one.

    Effects with an ``image_gradient(phase)`` method (the anisotropic stretches, the simple
    shear) contribute that gradient; every other effect the isotropic factor its
    :meth:`~sim.effects.base.Effect.measurement` gives the image's lengths. Phases compose in
    order (``F = F_n ... F_1``).

    Examples
    --------
    >>> import sim
    >>> F = image_deformation(sim.scenes.aniso_static(p0=3.8, e=0.1, e_aniso=0.2, n_cells=16))
    >>> F.round(4).tolist()
    [[1.32, 0.0], [0.0, 0.9167]]
    """
    F = np.eye(2)
    for phase in scene.phases:
        for eff in scene.tissue + phase.effects:
            if eff.active:
                F = _phase_gradient(eff, scene, phase) @ F
    return F


def principal_stretches(F: np.ndarray) -> tuple[float, float, float]:
    """``(e1, e2, theta_deg)`` of a deformation gradient: ``1 + e1 >= 1 + e2`` are the eigenvalues
    of the left stretch ``V = sqrt(F F^T)`` and ``theta_deg`` the direction of the ``e1``
    eigenvector, ``atan2(y, x)`` in degrees in ``[0, 180)`` (0 when ``e1 == e2``)."""
    F = np.asarray(F, dtype=np.float64)
    b = F @ F.T
    tr, det = b[0, 0] + b[1, 1], max(b[0, 0] * b[1, 1] - b[0, 1] ** 2, 0.0)
    disc = math.sqrt(max(0.25 * tr * tr - det, 0.0))
    l1, l2 = 0.5 * tr + disc, max(0.5 * tr - disc, 0.0)
    theta = 0.5 * math.degrees(math.atan2(2.0 * b[0, 1], b[0, 0] - b[1, 1])) if disc > 1e-15 else 0.0
    theta %= 180.0
    return math.sqrt(l1) - 1.0, math.sqrt(l2) - 1.0, 0.0 if theta >= 180.0 else theta
