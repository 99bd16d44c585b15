"""Numba kernels of the vertex model: geometry, forces, T1s, crossing repair, integration (private).

Everything here trusts its inputs; :mod:`sim.engine.run` validates and wraps. Conventions:

* ``pos`` (V, 2) float64, vertex positions wrapped into ``[0, Lx) x [0, Ly)``;
* ``cv`` (C, MAXN) int64, cell vertex loops in counter-clockwise order, ``cn`` (C,) their lengths;
* ``vc`` (V, 3) int64, the three cells meeting at every vertex (vertices are always 3-fold);
* ``box`` (3,) float64, the periodic box ``[Lx, Ly, xy]`` of :mod:`sim.box` (lattice vectors
  ``(Lx, 0)`` and ``(xy, Ly)``); differences use the minimum image;
* ``a0``, ``P0`` (C,) float64, every cell's target area and target perimeter.

A running simulation is one :class:`State` record of arrays and one :class:`Core` record of
constants; the step loop of each phase is generated from its effects by :mod:`sim.engine.compose`
and calls :func:`core_step` (forces, T1s, repair, checks) and :func:`integrate` from here.

Status codes returned by the step loops (``info = [status, step, cell]``):

0 ok, 1 non-finite value, 2 inverted cell (simple polygon with area <= 0), 3 a vertex moved
farther than ``max_disp`` in one step (time step too large), 4 a self-intersecting cell that
could not be repaired, 5 too many crossing repairs in one step, 6 energy above ``e_limit``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..jit import njit

OK = 0
NONFINITE = 1
INVERTED = 2
STEP_TOO_LARGE = 3
UNREPAIRABLE = 4
TOO_MANY_REPAIRS = 5
ENERGY_BLOWUP = 6

#: capacity of a cell's vertex row (cells with more sides are refused)
MAXN = 32

# counters layout
C_T1 = 0
C_T1_REFUSED = 1
C_REPAIR = 2
C_REPAIR_STEPS = 3
N_COUNTERS = 4


class State(NamedTuple):
    """The arrays of a running simulation (mutated in place by the kernels)."""

    pos: np.ndarray       # (V, 2) vertex positions
    cv: np.ndarray        # (C, MAXN) cell vertex loops
    cn: np.ndarray        # (C,) loop lengths
    vc: np.ndarray        # (V, 3) cells of every vertex
    box: np.ndarray       # (3,) current box [Lx, Ly, xy]
    box_ref: np.ndarray   # (3,) box at the start of the phase (deformations are relative to it)
    a0: np.ndarray        # (C,) target areas
    P0: np.ndarray        # (C,) target perimeters (current)
    force: np.ndarray     # (V, 2) forces, then velocities, of the current step
    area: np.ndarray      # (C,) areas of the current step
    perim: np.ndarray     # (C,) perimeters of the current step
    flags: np.ndarray     # (C,) uint8 check flags (see geometry_forces)
    counters: np.ndarray  # (N_COUNTERS,) int64 event counts
    info: np.ndarray      # (3,) int64 status, step, cell


class Core(NamedTuple):
    """Constants of a phase: time step, friction, moduli, T1 rule and the safety limits."""

    dt: float
    zeta: float
    ka: float
    kp: float
    t1_threshold: float
    t1_length: float
    max_disp: float
    e_limit: float
    max_repairs: int


@njit(cache=True, inline="always")
def _mi(d, L):
    """Minimum image of a coordinate difference (branches: most edges need no shift)."""
    h = 0.5 * L
    if d > h:
        d -= L
        if d > h:
            d -= L * np.floor(d / L + 0.5)
    elif d < -h:
        d += L
        if d < -h:
            d -= L * np.floor(d / L + 0.5)
    return d


@njit(cache=True, inline="always")
def _wrap(x, L):
    """Coordinate wrapped into [0, L)."""
    if x >= L:
        x -= L
        if x >= L:
            x -= L * np.floor(x / L)
    elif x < 0.0:
        x += L
        if x < 0.0:
            x -= L * np.floor(x / L)
        if x >= L:  # x was a tiny negative number
            x -= L
    return x


@njit(cache=True, inline="always")
def _mi2(dx, dy, Lx, Ly, xy):
    """Minimum image of a difference vector in the box ``[Lx, Ly, xy]``: whole lattice vectors
    ``(xy, Ly)`` first (they also shift x by the tilt), then whole ``(Lx, 0)``. The box comes as
    scalars that callers read once (an array element would be reloaded after every store)."""
    h = 0.5 * Ly
    if dy > h:
        dy -= Ly
        dx -= xy
        if dy > h:
            n = np.floor(dy / Ly + 0.5)
            dy -= Ly * n
            dx -= xy * n
    elif dy < -h:
        dy += Ly
        dx += xy
        if dy < -h:
            n = np.floor(dy / Ly + 0.5)
            dy -= Ly * n
            dx -= xy * n
    return _mi(dx, Lx), dy


@njit(cache=True, inline="always")
def _wrap2(x, y, Lx, Ly, xy):
    """Point moved into ``[0, Lx) x [0, Ly)`` by lattice vectors of the box ``[Lx, Ly, xy]``."""
    if y >= Ly:
        y -= Ly
        x -= xy
        if y >= Ly:
            n = np.floor(y / Ly)
            y -= Ly * n
            x -= xy * n
    elif y < 0.0:
        y += Ly
        x += xy
        if y < 0.0:
            n = np.floor(y / Ly)
            y -= Ly * n
            x -= xy * n
        if y >= Ly:  # y was a tiny negative number
            y -= Ly
            x -= xy
    return _wrap(x, Lx), y


@njit(cache=True)
def geometry_forces(pos, cv, cn, box, ka, kp, a0, P0, force, area, perim, flags, thr):
    """Areas, perimeters, forces F = -grad E and the energy; flag cells for the checks.

    ``a0`` and ``P0`` are (C,) arrays of every cell's target area and perimeter.

    ``flags[c]`` bit 0 is set when cell c is not strictly convex with winding one (it then
    needs the full self-intersection test), bit 1 when it has an edge shorter than ``thr``
    (a T1 candidate). Returns ``(energy, number of cells with a short edge)``.
    """
    Lx = box[0]
    Ly = box[1]
    xy = box[2]
    C = cn.shape[0]
    thr2 = thr * thr
    force[:, :] = 0.0
    energy = 0.0
    nshort = 0
    maxn = cv.shape[1]
    dx = np.empty(maxn)
    dy = np.empty(maxn)
    ux = np.empty(maxn)
    uy = np.empty(maxn)
    for c in range(C):
        n = cn[c]
        short = False
        # one pass: edge vectors d_k = r_{k+1} - r_k (minimum image), unit vectors, perimeter,
        # shoelace on the unwrapped loop, convexity (left turns) and winding (sign changes of dy)
        P = 0.0
        X = 0.0
        Y = 0.0
        A2 = 0.0
        convex = True
        signchanges = 0
        a = cv[c, n - 1]
        b = cv[c, 0]
        lx, ly = _mi2(pos[b, 0] - pos[a, 0], pos[b, 1] - pos[a, 1], Lx, Ly, xy)  # edge n-1, before edge 0
        pdx = lx
        pdy = ly
        prev_up = ly >= 0.0
        for k in range(n):
            if k + 1 < n:
                a = b
                b = cv[c, k + 1]
                ex, ey = _mi2(pos[b, 0] - pos[a, 0], pos[b, 1] - pos[a, 1], Lx, Ly, xy)
            else:
                ex = lx
                ey = ly
            l2 = ex * ex + ey * ey
            if l2 < thr2:
                short = True
            ln = np.sqrt(l2)
            P += ln
            dx[k] = ex
            dy[k] = ey
            il = 1.0 / ln
            ux[k] = ex * il
            uy[k] = ey * il
            A2 += X * ey - Y * ex
            X += ex
            Y += ey
            if pdx * ey - pdy * ex <= 0.0:
                convex = False
            up = ey >= 0.0
            if up != prev_up:
                signchanges += 1
            prev_up = up
            pdx = ex
            pdy = ey
        A = 0.5 * A2
        area[c] = A
        perim[c] = P
        f = 0 if (convex and signchanges == 2 and A > 0.0) else 1
        if short:
            f |= 2
            nshort += 1
        flags[c] = f
        dA = A - a0[c]
        dP = P - P0[c]
        energy += ka * dA * dA + kp * dP * dP
        ca = ka * dA    # dA/dr carries a factor 1/2: 2 ka (A - a0) * 1/2
        cp = 2.0 * kp * dP
        km = n - 1
        for k in range(n):
            v = cv[c, k]
            # dA/dx_k = (y_{k+1} - y_{k-1}) / 2, dA/dy_k = (x_{k-1} - x_{k+1}) / 2
            # dP/dr_k = u_{k-1} - u_k, u = unit edge vector
            force[v, 0] -= ca * (dy[k] + dy[km]) + cp * (ux[km] - ux[k])
            force[v, 1] -= -ca * (dx[k] + dx[km]) + cp * (uy[km] - uy[k])
            km = k
    return energy, nshort


@njit(cache=True)
def t1_flagged(pos, cv, cn, vc, box, thr, new_len, counters, flags):
    """T1 on every edge shorter than ``thr`` in the cells whose flag bit 1 (short edge) is set;
    each edge is visited once (in the cell where the smaller vertex index comes first)."""
    Lx = box[0]
    Ly = box[1]
    xy = box[2]
    C = cn.shape[0]
    thr2 = thr * thr
    for c in range(C):
        if (flags[c] & 2) == 0:
            continue
        k = 0
        while k < cn[c]:
            n = cn[c]
            a = cv[c, k]
            b = cv[c, k + 1] if k + 1 < n else cv[c, 0]
            if a < b:
                ex, ey = _mi2(pos[b, 0] - pos[a, 0], pos[b, 1] - pos[a, 1], Lx, Ly, xy)
                if ex * ex + ey * ey < thr2:
                    if t1(a, b, c, pos, cv, cn, vc, box, new_len):
                        counters[C_T1] += 1
                        continue  # the edge leaving a has changed: look at it again
                    counters[C_T1_REFUSED] += 1
            k += 1


@njit(cache=True)
def energy_only(pos, cv, cn, box, ka, kp, a0, P0):
    """Total energy with (C,) targets ``a0``, ``P0`` (used by tests for finite differences)."""
    Lx = box[0]
    Ly = box[1]
    xy = box[2]
    C = cn.shape[0]
    e = 0.0
    for c in range(C):
        n = cn[c]
        X = 0.0
        Y = 0.0
        A2 = 0.0
        P = 0.0
        for k in range(n):
            a = cv[c, k]
            b = cv[c, k + 1] if k + 1 < n else cv[c, 0]
            ex, ey = _mi2(pos[b, 0] - pos[a, 0], pos[b, 1] - pos[a, 1], Lx, Ly, xy)
            A2 += X * ey - Y * ex
            X += ex
            Y += ey
            P += np.sqrt(ex * ex + ey * ey)
        dA = 0.5 * A2 - a0[c]
        dP = P - P0[c]
        e += ka * dA * dA + kp * dP * dP
    return e


@njit(cache=True)
def _find(row, n, v):
    for k in range(n):
        if row[k] == v:
            return k
    return -1


@njit(cache=True)
def _remove_at(cv, cn, c, k):
    n = cn[c]
    for m in range(k, n - 1):
        cv[c, m] = cv[c, m + 1]
    cv[c, n - 1] = -1
    cn[c] = n - 1


@njit(cache=True)
def _insert_at(cv, cn, c, k, v):
    n = cn[c]
    for m in range(n, k, -1):
        cv[c, m] = cv[c, m - 1]
    cv[c, k] = v
    cn[c] = n + 1


@njit(cache=True)
def t1(i, j, A, pos, cv, cn, vc, box, new_len):
    """T1 transition on the edge i -> j of cell A (i followed by j in A's loop).

    Before: cells A (… p, i, j, q …), B (… r, j, i, s …), C at i only, D at j only.
    After: A (… p, i, q …), B (… r, j, s …), C (… s, j, i, p …), D (… q, i, j, r …); the new
    edge i–j, of length ``new_len``, is centred on the old midpoint and points from B's side
    (j) to A's side (i). Refused (returns False, nothing changed) when A or B has only three
    sides, C or D would overflow the row capacity, or the neighbourhood is degenerate.
    """
    Lx = box[0]
    Ly = box[1]
    xy = box[2]
    maxn = cv.shape[1]
    B = -1
    C = -1
    D = -1
    for m in range(3):
        c = vc[i, m]
        if c != A and _find(cv[c], cn[c], j) >= 0:
            B = c
    if B < 0 or B == A:
        return False
    for m in range(3):
        c = vc[i, m]
        if c != A and c != B:
            C = c
        c = vc[j, m]
        if c != A and c != B:
            D = c
    if C < 0 or D < 0 or C == D:
        return False
    if cn[A] <= 3 or cn[B] <= 3 or cn[C] >= maxn or cn[D] >= maxn:
        return False
    nA = cn[A]
    ia = _find(cv[A], nA, i)
    ja = ia + 1 if ia + 1 < nA else 0
    if ia < 0 or cv[A, ja] != j:
        return False
    p = cv[A, ia - 1 if ia > 0 else nA - 1]
    q = cv[A, ja + 1 if ja + 1 < nA else 0]
    nB = cn[B]
    jb = _find(cv[B], nB, j)
    ib = jb + 1 if jb + 1 < nB else 0
    if jb < 0 or cv[B, ib] != i:
        return False
    r = cv[B, jb - 1 if jb > 0 else nB - 1]
    s = cv[B, ib + 1 if ib + 1 < nB else 0]
    ic = _find(cv[C], cn[C], i)
    jd = _find(cv[D], cn[D], j)
    if ic < 0 or jd < 0:
        return False
    # geometry, relative to vertex i
    ex, ey = _mi2(pos[j, 0] - pos[i, 0], pos[j, 1] - pos[i, 1], Lx, Ly, xy)
    mx = pos[i, 0] + 0.5 * ex
    my = pos[i, 1] + 0.5 * ey
    dpx, dpy = _mi2(pos[p, 0] - mx, pos[p, 1] - my, Lx, Ly, xy)
    dqx, dqy = _mi2(pos[q, 0] - mx, pos[q, 1] - my, Lx, Ly, xy)
    drx, dry = _mi2(pos[r, 0] - mx, pos[r, 1] - my, Lx, Ly, xy)
    dsx, dsy = _mi2(pos[s, 0] - mx, pos[s, 1] - my, Lx, Ly, xy)
    ax = 0.5 * (dpx + dqx)
    ay = 0.5 * (dpy + dqy)
    bx = 0.5 * (drx + dsx)
    by = 0.5 * (dry + dsy)
    nx = ax - bx
    ny = ay - by
    nn = np.sqrt(nx * nx + ny * ny)
    if nn < 1e-12:
        # fall back on the left normal of the old edge (A lies to its left)
        nx = -ey
        ny = ex
        nn = np.sqrt(nx * nx + ny * ny)
        if nn < 1e-300:
            nx = 1.0
            ny = 0.0
            nn = 1.0
    nx /= nn
    ny /= nn
    h = 0.5 * new_len
    pos[i, 0], pos[i, 1] = _wrap2(mx + h * nx, my + h * ny, Lx, Ly, xy)
    pos[j, 0], pos[j, 1] = _wrap2(mx - h * nx, my - h * ny, Lx, Ly, xy)
    # topology
    _remove_at(cv, cn, A, ja)
    _remove_at(cv, cn, B, ib)
    _insert_at(cv, cn, C, ic, j)  # j before i in C
    jd = _find(cv[D], cn[D], j)
    _insert_at(cv, cn, D, jd, i)  # i before j in D
    for m in range(3):
        if vc[i, m] == B:
            vc[i, m] = D
        if vc[j, m] == A:
            vc[j, m] = C
    return True


@njit(cache=True)
def t1_pass(pos, cv, cn, vc, box, thr, new_len, counters):
    """T1 on every edge shorter than ``thr``; each edge is visited once (in the cell where the
    smaller vertex index comes first). :func:`t1_flagged` with every cell flagged."""
    t1_flagged(pos, cv, cn, vc, box, thr, new_len, counters, np.full(cn.shape[0], 2, dtype=np.uint8))


@njit(cache=True)
def find_crossing(c, pos, cv, cn, box, X, Y):
    """First pair (k1, k2), k1 < k2, of non-adjacent edges of cell c that cross, else (-1, -1)."""
    Lx = box[0]
    Ly = box[1]
    xy = box[2]
    n = cn[c]
    X[0] = 0.0
    Y[0] = 0.0
    for k in range(n - 1):
        a = cv[c, k]
        b = cv[c, k + 1]
        dx, dy = _mi2(pos[b, 0] - pos[a, 0], pos[b, 1] - pos[a, 1], Lx, Ly, xy)
        X[k + 1] = X[k] + dx
        Y[k + 1] = Y[k] + dy
    for k1 in range(n):
        a1x = X[k1]
        a1y = Y[k1]
        b1x = X[k1 + 1] if k1 + 1 < n else X[0]
        b1y = Y[k1 + 1] if k1 + 1 < n else Y[0]
        for k2 in range(k1 + 2, n):
            if k1 == 0 and k2 == n - 1:
                continue
            a2x = X[k2]
            a2y = Y[k2]
            b2x = X[k2 + 1] if k2 + 1 < n else X[0]
            b2y = Y[k2 + 1] if k2 + 1 < n else Y[0]
            o1 = (b1x - a1x) * (a2y - a1y) - (b1y - a1y) * (a2x - a1x)
            o2 = (b1x - a1x) * (b2y - a1y) - (b1y - a1y) * (b2x - a1x)
            if o1 * o2 >= 0.0:
                continue
            o3 = (b2x - a2x) * (a1y - a2y) - (b2y - a2y) * (a1x - a2x)
            o4 = (b2x - a2x) * (b1y - a2y) - (b2y - a2y) * (b1x - a2x)
            if o3 * o4 < 0.0:
                return k1, k2
    return -1, -1


@njit(cache=True)
def _cell_bad(c, pos, cv, cn, box, X, Y):
    if cell_area(c, pos, cv, cn, box) <= 0.0:
        return 1
    if cn[c] > 3:
        k1, k2 = find_crossing(c, pos, cv, cn, box, X, Y)
        if k1 >= 0:
            return 1
    return 0


@njit(cache=True)
def _local_bad(i, j, pos, cv, cn, vc, box, X, Y):
    """Number of bad (inverted or self-intersecting) cells around vertices i and j."""
    bad = 0
    for m in range(3):
        bad += _cell_bad(vc[i, m], pos, cv, cn, box, X, Y)
    for m in range(3):
        c = vc[j, m]
        if c != vc[i, 0] and c != vc[i, 1] and c != vc[i, 2]:
            bad += _cell_bad(c, pos, cv, cn, box, X, Y)
    return bad


@njit(cache=True)
def _swap(a, b, pos):
    for d in range(2):
        tmp = pos[a, d]
        pos[a, d] = pos[b, d]
        pos[b, d] = tmp


@njit(cache=True)
def _best_orientation(i, j, pos, cv, cn, vc, box, X, Y):
    """After a forced T1 or swap on edge i-j: keep whichever orientation of the edge leaves
    fewer bad cells around it."""
    bad1 = _local_bad(i, j, pos, cv, cn, vc, box, X, Y)
    if bad1 == 0:
        return
    _swap(i, j, pos)
    bad2 = _local_bad(i, j, pos, cv, cn, vc, box, X, Y)
    if bad2 >= bad1:
        _swap(i, j, pos)


@njit(cache=True)
def repair_cell(c, pos, cv, cn, vc, box, new_len, X, Y, counters, max_attempts):
    """Untangle a self-intersecting cell by forced T1s. Returns True when c is simple after."""
    Lx = box[0]
    Ly = box[1]
    xy = box[2]
    X2 = np.empty(X.shape[0])
    Y2 = np.empty(X.shape[0])
    for _ in range(max_attempts):
        k1, k2 = find_crossing(c, pos, cv, cn, box, X, Y)
        if k1 < 0:
            return True
        n = cn[c]
        # the edge chain strictly between the two crossing edges, on the shorter side
        if k2 - k1 <= n - (k2 - k1):
            first = k1 + 1
            count = k2 - k1 - 1
        else:
            first = k2 + 1
            count = n - (k2 - k1) - 1
        # the shortest edge of that chain (for an inverted edge, the chain is that one edge)
        best = -1
        bestl = 1e300
        for m in range(count):
            e = (first + m) % n
            a = cv[c, e]
            b = cv[c, (e + 1) % n]
            ex, ey = _mi2(pos[b, 0] - pos[a, 0], pos[b, 1] - pos[a, 1], Lx, Ly, xy)
            l2 = ex * ex + ey * ey
            if l2 < bestl:
                bestl = l2
                best = e
        done = False
        if best >= 0:
            a = cv[c, best]
            b = cv[c, (best + 1) % n]
            done = t1(a, b, c, pos, cv, cn, vc, box, new_len)
        if not done:
            # try every edge of the chain, shortest first failed: any that is allowed
            for m in range(count):
                e = (first + m) % n
                a = cv[c, e]
                b = cv[c, (e + 1) % n]
                if t1(a, b, c, pos, cv, cn, vc, box, new_len):
                    done = True
                    break
        if not done and best >= 0:
            # no T1 allowed (a triangle next door): un-invert the shortest chain edge by
            # swapping its end points, keeping the topology
            a = cv[c, best]
            b = cv[c, (best + 1) % n]
            _swap(a, b, pos)
            done = True

        if not done:
            return False
        counters[C_REPAIR] += 1
    k1, k2 = find_crossing(c, pos, cv, cn, box, X, Y)
    return k1 < 0


@njit(cache=True)
def cell_area(c, pos, cv, cn, box):
    """Signed shoelace area of cell c (minimum-image loop)."""
    Lx = box[0]
    Ly = box[1]
    xy = box[2]
    n = cn[c]
    X = 0.0
    Y = 0.0
    A2 = 0.0
    for k in range(n):
        a = cv[c, k]
        b = cv[c, k + 1] if k + 1 < n else cv[c, 0]
        ex, ey = _mi2(pos[b, 0] - pos[a, 0], pos[b, 1] - pos[a, 1], Lx, Ly, xy)
        A2 += X * ey - Y * ex
        X += ex
        Y += ey
    return 0.5 * A2


@njit(cache=True)
def repair_inverted(c, pos, cv, cn, vc, box, new_len, X, Y, counters):
    """Un-invert a simple cell of non-positive area.

    A cell with more than three sides gets a forced T1 on its shortest allowed edge; a
    triangle (or a cell none of whose edges may flip) is redrawn as a small regular
    counter-clockwise polygon of circumradius ``new_len`` about its vertex centroid, keeping
    its vertex order."""
    Lx = box[0]
    Ly = box[1]
    xy = box[2]
    n = cn[c]
    if n > 3:
        tried = np.zeros(n, dtype=np.uint8)
        for _ in range(n):
            best = -1
            bestl = 1e300
            for e in range(n):
                if tried[e]:
                    continue
                a = cv[c, e]
                b = cv[c, (e + 1) % n]
                ex, ey = _mi2(pos[b, 0] - pos[a, 0], pos[b, 1] - pos[a, 1], Lx, Ly, xy)
                l2 = ex * ex + ey * ey
                if l2 < bestl:
                    bestl = l2
                    best = e
            tried[best] = 1
            a = cv[c, best]
            b = cv[c, (best + 1) % n]
            if t1(a, b, c, pos, cv, cn, vc, box, new_len):
                _best_orientation(a, b, pos, cv, cn, vc, box, X, Y)
                counters[C_REPAIR] += 1
                return True
    X[0] = 0.0
    Y[0] = 0.0
    for k in range(n - 1):
        a = cv[c, k]
        b = cv[c, k + 1]
        dx, dy = _mi2(pos[b, 0] - pos[a, 0], pos[b, 1] - pos[a, 1], Lx, Ly, xy)
        X[k + 1] = X[k] + dx
        Y[k + 1] = Y[k] + dy
    gx = 0.0
    gy = 0.0
    for k in range(n):
        gx += X[k]
        gy += Y[k]
    gx /= n
    gy /= n
    phi = np.arctan2(Y[0] - gy, X[0] - gx)
    v0 = cv[c, 0]
    ox = pos[v0, 0]
    oy = pos[v0, 1]
    for k in range(n):
        ang = phi + 2.0 * np.pi * k / n
        v = cv[c, k]
        pos[v, 0], pos[v, 1] = _wrap2(ox + gx + new_len * np.cos(ang), oy + gy + new_len * np.sin(ang), Lx, Ly, xy)
    counters[C_REPAIR] += 1
    return True


@njit(cache=True)
def check_and_repair(pos, cv, cn, vc, box, area, flags, new_len, counters, info, max_repairs):
    """Find self-intersecting or inverted cells among the flagged ones and repair them.

    Returns the number of repairs made (>= 0) or -1 on failure (``info`` set). With
    ``max_repairs < 0`` nothing is checked or repaired (diagnostic runs only)."""
    if max_repairs < 0:
        return 0
    C = cn.shape[0]
    maxn = cv.shape[1]
    X = np.empty(maxn + 1)
    Y = np.empty(maxn + 1)
    before = counters[C_REPAIR]
    for c in range(C):
        if (flags[c] & 1) == 0:
            continue
        k1 = -1
        if cn[c] > 3:
            k1, k2 = find_crossing(c, pos, cv, cn, box, X, Y)
            if k1 >= 0:
                if not repair_cell(c, pos, cv, cn, vc, box, new_len, X, Y, counters, 8):
                    info[0] = UNREPAIRABLE
                    info[2] = c
                    return -1
        if k1 < 0 and cell_area(c, pos, cv, cn, box) <= 0.0:
            repair_inverted(c, pos, cv, cn, vc, box, new_len, X, Y, counters)
        if counters[C_REPAIR] - before > max_repairs:
            info[0] = TOO_MANY_REPAIRS
            info[2] = c
            return -1
    return counters[C_REPAIR] - before


@njit(cache=True)
def _third_neighbour(v, prev, nxt, cv, cn, vc):
    """The neighbour of 3-fold vertex v other than prev and nxt (-1 if not found)."""
    for m in range(3):
        c = vc[v, m]
        n = cn[c]
        k = _find(cv[c], n, v)
        if k < 0:
            continue
        w = cv[c, k - 1 if k > 0 else n - 1]
        if w != prev and w != nxt:
            return w
        w = cv[c, (k + 1) % n]
        if w != prev and w != nxt:
            return w
    return -1


@njit(cache=True)
def repair_loop(pos, cv, cn, vc, box, force, area, perim, flags, ka, kp, a0, P0,
                t1_thr, t1_len, counters, info, max_repairs, energy):
    """Repair until no cell is bad: local T1s / swaps first; if that does not settle within
    a few rounds (or a cell cannot be untangled that way), Tutte untangling of the bad
    patches, with growing patches. Returns the energy of the final geometry."""
    counted = False
    it = 0
    tutte_round = 0
    while True:
        if it < 8:
            nrep = check_and_repair(pos, cv, cn, vc, box, area, flags, t1_len, counters, info,
                                    max_repairs)
            if nrep < 0:
                if info[0] != UNREPAIRABLE:
                    return energy
                info[0] = 0
                info[2] = 0
                it = 8
                continue
            if nrep == 0:
                return energy
            it += 1
        else:
            if tutte_round >= 6:
                # give up: report the first bad cell
                maxn = cv.shape[1]
                X = np.empty(maxn + 1)
                Y = np.empty(maxn + 1)
                for c in range(cn.shape[0]):
                    if _cell_bad(c, pos, cv, cn, box, X, Y):
                        info[0] = (UNREPAIRABLE if cell_area(c, pos, cv, cn, box) > 0.0
                                   else INVERTED)
                        info[2] = c
                        return energy
                return energy
            nbad = untangle(pos, cv, cn, vc, box, counters, 1 + tutte_round, 20 + 20 * tutte_round)
            tutte_round += 1
            if nbad == 0:
                return energy
            it = 0  # local repairs again on the untangled patch
        if not counted:
            counters[C_REPAIR_STEPS] += 1
            counted = True
        energy, nshort = geometry_forces(pos, cv, cn, box, ka, kp, a0, P0, force, area, perim,
                                         flags, t1_thr)


@njit(cache=True)
def untangle(pos, cv, cn, vc, box, counters, rings, sweeps):
    """Tutte-style untangling of every bad (inverted or self-intersecting) cell.

    The vertices of the bad cells, grown by ``rings`` rings of cells, are moved
    ``sweeps`` times (Gauss-Seidel) to the mean of their three neighbours while the vertices
    around the patch stay fixed: a barycentric (Tutte) embedding, whose faces are convex when
    the patch boundary is. Topology is unchanged. Returns the number of bad cells found."""
    Lx = box[0]
    Ly = box[1]
    xy = box[2]
    C = cn.shape[0]
    V = pos.shape[0]
    maxn = cv.shape[1]
    X = np.empty(maxn + 1)
    Y = np.empty(maxn + 1)
    mark = np.zeros(C, dtype=np.uint8)
    nbad = 0
    for c in range(C):
        if _cell_bad(c, pos, cv, cn, box, X, Y):
            mark[c] = 1
            nbad += 1
    if nbad == 0:
        return 0
    inreg = np.zeros(V, dtype=np.uint8)
    for c in range(C):
        if mark[c]:
            for k in range(cn[c]):
                inreg[cv[c, k]] = 1
    for _ in range(rings):
        for v in range(V):
            if inreg[v] == 1:
                for m in range(3):
                    mark[vc[v, m]] = 1
        for c in range(C):
            if mark[c]:
                for k in range(cn[c]):
                    if inreg[cv[c, k]] == 0:
                        inreg[cv[c, k]] = 2
        for v in range(V):
            if inreg[v] == 2:
                inreg[v] = 1
    nreg = 0
    for v in range(V):
        if inreg[v]:
            nreg += 1
    verts = np.empty(nreg, dtype=np.int64)
    nb = np.empty((nreg, 3), dtype=np.int64)
    m = 0
    for v in range(V):
        if inreg[v]:
            verts[m] = v
            c = vc[v, 0]
            n = cn[c]
            k = _find(cv[c], n, v)
            nb[m, 0] = cv[c, k - 1 if k > 0 else n - 1]
            nb[m, 1] = cv[c, (k + 1) % n]
            nb[m, 2] = _third_neighbour(v, nb[m, 0], nb[m, 1], cv, cn, vc)
            m += 1
    for _ in range(sweeps):
        for m in range(nreg):
            v = verts[m]
            sx = 0.0
            sy = 0.0
            for q in range(3):
                w = nb[m, q]
                ddx, ddy = _mi2(pos[w, 0] - pos[v, 0], pos[w, 1] - pos[v, 1], Lx, Ly, xy)
                sx += ddx
                sy += ddy
            pos[v, 0], pos[v, 1] = _wrap2(pos[v, 0] + sx / 3.0, pos[v, 1] + sy / 3.0, Lx, Ly, xy)
    counters[C_REPAIR] += 1
    return nbad


@njit(cache=True)
def core_step(t, s, c):
    """One step's work before integration: forces, T1s, crossing repair, sanity checks.

    Fills ``s.force``, ``s.area``, ``s.perim``, ``s.flags``; returns the energy. On failure
    ``s.info`` holds the status code, the step ``t`` and the cell (see the module docstring).
    """
    # 1. geometry and forces; flags mark T1 candidates and cells needing the crossing test
    energy, nshort = geometry_forces(s.pos, s.cv, s.cn, s.box, c.ka, c.kp, s.a0, s.P0, s.force, s.area,
                                     s.perim, s.flags, c.t1_threshold)
    # 2. T1 transitions on edges shorter than the threshold (then recompute)
    if nshort > 0:
        before = s.counters[C_T1]
        t1_flagged(s.pos, s.cv, s.cn, s.vc, s.box, c.t1_threshold, c.t1_length, s.counters, s.flags)
        if s.counters[C_T1] != before:
            energy, nshort = geometry_forces(s.pos, s.cv, s.cn, s.box, c.ka, c.kp, s.a0, s.P0, s.force,
                                             s.area, s.perim, s.flags, c.t1_threshold)
    # 3. crossings: repair, then recompute (repairs are rare)
    energy = repair_loop(s.pos, s.cv, s.cn, s.vc, s.box, s.force, s.area, s.perim, s.flags, c.ka, c.kp,
                         s.a0, s.P0, c.t1_threshold, c.t1_length, s.counters, s.info, c.max_repairs, energy)
    info = s.info
    if info[0] != 0:
        info[1] = t
        return energy
    # 4. sanity
    if not np.isfinite(energy):
        info[0] = NONFINITE
        info[1] = t
        return energy
    if energy > c.e_limit:
        info[0] = ENERGY_BLOWUP
        info[1] = t
        return energy
    if c.max_repairs < 0:
        return energy
    area = s.area
    for cell in range(s.cn.shape[0]):
        if area[cell] <= 0.0:
            info[0] = INVERTED
            info[1] = t
            info[2] = cell
            return energy
    return energy


@njit(cache=True)
def integrate(s, step, max_disp, t):
    """Euler step ``pos += step * s.force`` (``s.force`` holds velocities or forces), wrapped;
    a displacement above ``max_disp`` (or NaN) stops with STEP_TOO_LARGE (NONFINITE)."""
    Lx = s.box[0]
    Ly = s.box[1]
    xy = s.box[2]
    pos = s.pos
    vel = s.force
    info = s.info
    md2 = max_disp * max_disp
    for v in range(pos.shape[0]):
        ux = step * vel[v, 0]
        uy = step * vel[v, 1]
        d2 = ux * ux + uy * uy
        if not (d2 <= md2):  # also catches NaN
            info[0] = STEP_TOO_LARGE if np.isfinite(d2) else NONFINITE
            info[1] = t
            return
        pos[v, 0], pos[v, 1] = _wrap2(pos[v, 0] + ux, pos[v, 1] + uy, Lx, Ly, xy)


@njit(cache=True)
def scale_rows(a, f):
    """``a *= f`` for a (N, 2) array (forces to velocities: f = 1 / zeta)."""
    for v in range(a.shape[0]):
        a[v, 0] *= f
        a[v, 1] *= f


@njit(cache=True, inline="always")
def rotate_unit(cx, cy, a):
    """Rotate the unit vector (cx, cy) by angle a (Taylor series for small a, error < 1e-10)."""
    if -0.3 < a < 0.3:
        a2 = a * a
        s = a * (1.0 - a2 / 6.0 * (1.0 - a2 / 20.0 * (1.0 - a2 / 42.0)))
        c = 1.0 - a2 / 2.0 * (1.0 - a2 / 12.0 * (1.0 - a2 / 30.0 * (1.0 - a2 / 56.0)))
    else:
        s = np.sin(a)
        c = np.cos(a)
    nx = c * cx - s * cy
    ny = s * cx + c * cy
    # renormalise: one Newton step for 1/sqrt(q) about q = 1 (|q - 1| ~ 1e-10 here)
    inv = 1.5 - 0.5 * (nx * nx + ny * ny)
    return nx * inv, ny * inv


@njit(cache=True)
def finalize(s, c):
    """Final T1 pass and crossing repair on the state that will be returned; energy out."""
    t1_pass(s.pos, s.cv, s.cn, s.vc, s.box, c.t1_threshold, c.t1_length, s.counters)
    energy, nshort = geometry_forces(s.pos, s.cv, s.cn, s.box, c.ka, c.kp, s.a0, s.P0, s.force, s.area,
                                     s.perim, s.flags, c.t1_threshold)
    energy = repair_loop(s.pos, s.cv, s.cn, s.vc, s.box, s.force, s.area, s.perim, s.flags, c.ka, c.kp,
                         s.a0, s.P0, c.t1_threshold, c.t1_length, s.counters, s.info, c.max_repairs, energy)
    info = s.info
    if info[0] == 0:
        if not np.isfinite(energy):
            info[0] = NONFINITE
        if c.max_repairs < 0:
            return energy
        for cell in range(s.cn.shape[0]):
            if s.area[cell] <= 0.0:
                info[0] = INVERTED
                info[2] = cell
                break
    return energy


@njit(cache=True)
def count_self_intersecting(pos, cv, cn, box):
    """Number of cells whose polygon is self-intersecting (O(n^2) test on every cell)."""
    maxn = cv.shape[1]
    X = np.empty(maxn + 1)
    Y = np.empty(maxn + 1)
    bad = 0
    for c in range(cn.shape[0]):
        k1, k2 = find_crossing(c, pos, cv, cn, box, X, Y)
        if k1 >= 0:
            bad += 1
    return bad
