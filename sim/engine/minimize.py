"""Numba kernels for mechanical response: FIRE energy minimisation, affine shear, stress (private).

:mod:`sim.rigidity` wraps them. Same conventions as :mod:`sim.engine.kernels` (arrays ``pos``,
``cv``, ``cn``, ``vc``, box ``[Lx, Ly, xy]``, per-cell targets ``a0``, ``P0``); the energy and the
forces are the simulator's own (:func:`~sim.engine.kernels.geometry_forces`), so a minimum found
here is a minimum of the model that is simulated.

Stress convention: for a homogeneous deformation ``F = I + eps`` of the box and of every vertex,
``dE = V sigma : eps`` with ``V`` the box area, so the simple-shear stress is
``sigma_xy = (1/V) dE/dgamma`` and the linear shear modulus is ``G = d sigma_xy / d gamma``
(relaxed at fixed box). With ``E = sum_c ka (A_c - a0_c)^2 + kp (P_c - P0_c)^2``:

    V sigma_ab = sum_c [ 2 ka (A_c - a0_c) A_c delta_ab + 2 kp (P_c - P0_c) sum_{e in c} l_a l_b / |l| ]

(every edge vector ``l`` of the cell's loop; the virial of the junction tensions plus the cell
pressures). Status codes of :func:`fire` (``out[3]``): 0 converged, 1 not converged within the
iteration limit, 2 a cell inverted (area <= 0), 3 non-finite values.
"""

from __future__ import annotations

import numpy as np

from ..jit import njit
from .kernels import C_T1, _mi2, _wrap2, geometry_forces, t1_flagged

FIRE_OK = 0
FIRE_MAXITER = 1
FIRE_INVERTED = 2
FIRE_NONFINITE = 3

# FIRE 2.0 constants (Guenole et al. 2020, Comput. Mater. Sci. 175, 109584)
_N_DELAY = 20
_F_INC = 1.1
_F_DEC = 0.5
_ALPHA0 = 0.25
_F_ALPHA = 0.99


@njit(cache=True)
def fire(s, ka, kp, ftol, max_iter, dt0, dt_max, max_step, t1_thr, t1_len, e_stop, out):
    """Minimise the energy over the vertex positions at fixed box (FIRE 2.0, unit masses).

    Stops when the largest vertex force is below ``ftol``, or when the energy is below
    ``e_stop`` (a tissue whose cells all reached their targets: a zero-energy state, approached
    only linearly and, in a fluid, with T1s flickering at the threshold). With ``t1_thr > 0`` an edge shorter
    than ``t1_thr`` is flipped as in the simulator (new length ``t1_len``; counted in
    ``counters[C_T1]``) and the velocities are reset; with ``t1_thr <= 0`` the topology is fixed.
    No vertex moves more than ``max_step`` per iteration.

    ``s`` is the kernels' :class:`~sim.engine.kernels.State` (positions, loops, half-edge tables,
    targets ``a0``/``P0``, counters), mutated in place. ``out`` (4,) receives: energy, largest
    force, iterations, status (module docstring).
    """
    pos = s.pos
    cv = s.cv
    cn = s.cn
    box = s.box
    a0 = s.a0
    P0 = s.P0
    counters = s.counters
    V = pos.shape[0]
    C = cn.shape[0]
    Lx = box[0]
    Ly = box[1]
    xy = box[2]
    F = np.zeros((V, 2))
    vel = np.zeros((V, 2))
    area = np.zeros(C)
    perim = np.zeros(C)
    flags = s.flags  # t1_flagged reads the short-edge bits geometry_forces sets here
    thr = t1_thr if t1_thr > 0.0 else 0.0
    dt = dt0
    alpha = _ALPHA0
    npos = 0
    energy = 0.0
    fmax = 0.0
    status = FIRE_MAXITER
    it = 0
    while it < max_iter:
        energy, nshort = geometry_forces(pos, cv, cn, box, ka, kp, a0, P0, F, area, perim, flags, thr)
        if t1_thr > 0.0 and nshort > 0:
            before = counters[C_T1]
            t1_flagged(s, t1_thr, t1_len)
            if counters[C_T1] != before:
                vel[:, :] = 0.0
                npos = 0
                alpha = _ALPHA0
                energy, nshort = geometry_forces(pos, cv, cn, box, ka, kp, a0, P0, F, area, perim,
                                                 flags, thr)
        if not np.isfinite(energy):
            status = FIRE_NONFINITE
            break
        for c in range(C):
            if area[c] <= 0.0:
                status = FIRE_INVERTED
                break
        if status == FIRE_INVERTED:
            break
        f2max = 0.0
        power = 0.0
        fnorm2 = 0.0
        vnorm2 = 0.0
        for v in range(V):
            fx = F[v, 0]
            fy = F[v, 1]
            f2 = fx * fx + fy * fy
            if f2 > f2max:
                f2max = f2
            fnorm2 += f2
            vnorm2 += vel[v, 0] * vel[v, 0] + vel[v, 1] * vel[v, 1]
            power += fx * vel[v, 0] + fy * vel[v, 1]
        fmax = np.sqrt(f2max)
        if fmax < ftol or energy < e_stop:
            status = FIRE_OK
            break
        if power > 0.0:
            npos += 1
            if npos > _N_DELAY:
                dt = min(dt * _F_INC, dt_max)
                alpha *= _F_ALPHA
        else:
            npos = 0
            dt = max(dt * _F_DEC, 1e-3 * dt0)
            alpha = _ALPHA0
            # FIRE 2.0: step half back, stop
            for v in range(V):
                pos[v, 0], pos[v, 1] = _wrap2(pos[v, 0] - 0.5 * dt * vel[v, 0],
                                              pos[v, 1] - 0.5 * dt * vel[v, 1], Lx, Ly, xy)
            vel[:, :] = 0.0
            vnorm2 = 0.0
        # semi-implicit Euler with the FIRE mixing of velocity and force directions
        vn = 0.0
        for v in range(V):
            vel[v, 0] += dt * F[v, 0]
            vel[v, 1] += dt * F[v, 1]
            vn += vel[v, 0] * vel[v, 0] + vel[v, 1] * vel[v, 1]
        if fnorm2 > 0.0:
            mix = alpha * np.sqrt(vn / fnorm2)
            for v in range(V):
                vel[v, 0] = (1.0 - alpha) * vel[v, 0] + mix * F[v, 0]
                vel[v, 1] = (1.0 - alpha) * vel[v, 1] + mix * F[v, 1]
        d2max = 0.0
        for v in range(V):
            d2 = vel[v, 0] * vel[v, 0] + vel[v, 1] * vel[v, 1]
            if d2 > d2max:
                d2max = d2
        if np.sqrt(d2max) * dt > max_step:
            # cap the displacement by capping the velocities (so that the half step back on an
            # uphill move, 0.5 dt v, stays within bounds too)
            f = max_step / (np.sqrt(d2max) * dt)
            for v in range(V):
                vel[v, 0] *= f
                vel[v, 1] *= f
        for v in range(V):
            pos[v, 0], pos[v, 1] = _wrap2(pos[v, 0] + dt * vel[v, 0], pos[v, 1] + dt * vel[v, 1],
                                          Lx, Ly, xy)
        it += 1
    out[0] = energy
    out[1] = fmax
    out[2] = it
    out[3] = status
    return status


@njit(cache=True)
def affine_shear(pos, box, gamma):
    """Simple shear by ``gamma`` of every vertex and of the box: ``x += gamma y``, ``xy += gamma Ly``.

    Positions are wrapped into ``[0, Lx) x [0, Ly)`` of the new box; minimum-image differences
    are those of the sheared network (the lattice vector ``(xy, Ly)`` maps to ``(xy + gamma Ly, Ly)``).
    """
    box[2] += gamma * box[1]
    Lx = box[0]
    Ly = box[1]
    xy = box[2]
    for v in range(pos.shape[0]):
        pos[v, 0], pos[v, 1] = _wrap2(pos[v, 0] + gamma * pos[v, 1], pos[v, 1], Lx, Ly, xy)


@njit(cache=True)
def stress(pos, cv, cn, box, ka, kp, a0, P0, out):
    """Virial stress times the box area: ``out = [V s_xx, V s_yy, V s_xy, V G_affine]``.

    ``V G_affine = d^2 E / d gamma^2`` for an affine simple shear (no relaxation):
    ``sum_c 2 kp [ (sum_e l_x l_y/|l|)^2 + (P_c - P0_c) sum_e (l_y^2/|l| - l_x^2 l_y^2/|l|^3) ]``
    (cell areas do not change under simple shear).
    """
    Lx = box[0]
    Ly = box[1]
    xy = box[2]
    sxx = 0.0
    syy = 0.0
    sxy = 0.0
    gaff = 0.0
    for c in range(cn.shape[0]):
        n = cn[c]
        X = 0.0
        Y = 0.0
        A2 = 0.0
        P = 0.0
        txx = 0.0
        tyy = 0.0
        txy = 0.0
        curv = 0.0
        for k in range(n):
            a = cv[c, k]
            b = cv[c, k + 1] if k + 1 < n else cv[c, 0]
            ex, ey = _mi2(pos[b, 0] - pos[a, 0], pos[b, 1] - pos[a, 1], Lx, Ly, xy)
            A2 += X * ey - Y * ex
            X += ex
            Y += ey
            ln = np.sqrt(ex * ex + ey * ey)
            P += ln
            il = 1.0 / ln
            txx += ex * ex * il
            tyy += ey * ey * il
            txy += ex * ey * il
            curv += ey * ey * il - ex * ex * ey * ey * il * il * il
        A = 0.5 * A2
        pa = 2.0 * ka * (A - a0[c]) * A
        tp = 2.0 * kp * (P - P0[c])
        sxx += pa + tp * txx
        syy += pa + tp * tyy
        sxy += tp * txy
        gaff += 2.0 * kp * (txy * txy + (P - P0[c]) * curv)
    out[0] = sxx
    out[1] = syy
    out[2] = sxy
    out[3] = gaff


@njit(cache=True)
def min_edge_length(pos, cv, cn, box):
    """Length of the shortest edge of the network (minimum image)."""
    Lx = box[0]
    Ly = box[1]
    xy = box[2]
    best = 1e300
    for c in range(cn.shape[0]):
        n = cn[c]
        for k in range(n):
            a = cv[c, k]
            b = cv[c, k + 1] if k + 1 < n else cv[c, 0]
            ex, ey = _mi2(pos[b, 0] - pos[a, 0], pos[b, 1] - pos[a, 1], Lx, Ly, xy)
            l2 = ex * ex + ey * ey
            if l2 < best:
                best = l2
    return np.sqrt(best)
