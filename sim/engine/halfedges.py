"""Half-edge tables of the vertex network and the edge-wise geometry of a step (private).

Every undirected edge ``e`` (``0 <= e < E``, ``E = 3V/2`` on the torus, vertices being 3-fold) is
stored once, as the pair ``ea[e] -> eb[e]``. Its two half-edges are ``h = e`` (``ea -> eb``) and
``h = e + E`` (``eb -> ea``); ``hc[h]`` is the cell on the left of half-edge ``h`` (cells are
counter-clockwise, so a cell's loop runs along the half-edges that have it on their left), and
``ch[c, k]`` is the half-edge of slot ``k`` of cell ``c`` (from ``cv[c, k]`` to ``cv[c, k + 1]``).
The tables are topology: :func:`sim.engine.kernels.t1` keeps them in step with ``cv`` (the only
place topology changes), and :func:`check` compares them with a fresh build.

Why: an edge's vector and length are computed once per step, not once from each of its two
cells: the endpoints are gathered, then the minimum image, the square root and the short-edge
count run as one branch-free loop over contiguous arrays, which the compiler turns into vector
instructions. The cells then only add up lengths and areas from their half-edges, and the forces
are one pass over the edges (each edge pulls its two vertices with the line tension of its two
cells and pushes them with their pressure difference; the one division per edge sits there,
where the divider is otherwise idle).

Force on the tail ``a`` and head ``b`` of an edge ``d = r_b - r_a`` (unit ``u``) with cell ``L`` on
its left and ``R`` on its right, from ``E = Σ_c ka (A_c - a0_c)² + kp (P_c - P0_c)²``:
``F_a = T u + q (-d_y, d_x)`` and ``F_b = -T u + q (-d_y, d_x)``, where
``T = 2 kp (P_L - P0_L) + 2 kp (P_R - P0_R)`` and ``q = ka (A_L - a0_L) - ka (A_R - a0_R)``
(``dA_L/dr_a = dA_L/dr_b = (d_y, -d_x) / 2`` for the cell that runs ``a -> b``).
"""

from __future__ import annotations

import numpy as np

from ..jit import njit

__all__ = ["build", "tables", "check", "edge_geometry", "cell_geometry", "mark_short", "edge_forces"]

#: numba options of the vectorised loops: fused multiply-adds allowed, and IEEE division
#: (``x / 0`` is inf, not an exception: the step checks finiteness itself)
_FAST = dict(cache=True, fastmath={"contract"}, error_model="numpy")


@njit(cache=True)
def build(cv, cn, V):
    """Half-edge tables ``(ea, eb, hc, ch, ok)`` of the cell loops ``cv``/``cn`` over ``V`` vertices.

    ``ok`` is False when the loops are not a closed 3-fold network (an edge not run once in each
    direction by two cells, or ``V`` odd)."""
    C = cn.shape[0]
    E = 3 * V // 2
    ea = np.full(E, -1, np.int64)
    eb = np.full(E, -1, np.int64)
    hc = np.full(2 * E, -1, np.int64)
    ch = np.full(cv.shape, -1, np.int64)
    if V % 2:
        return ea, eb, hc, ch, False
    out_v = np.full((V, 3), -1, np.int64)  # per vertex: heads of its edges stored so far
    out_e = np.full((V, 3), -1, np.int64)  # ... and their edge ids
    m = 0
    for c in range(C):  # every edge once: from the cell that runs it from smaller to larger vertex
        n = cn[c]
        for k in range(n):
            a = cv[c, k]
            b = cv[c, k + 1] if k + 1 < n else cv[c, 0]
            if a < b:
                if m >= E:
                    return ea, eb, hc, ch, False
                q = 0
                while q < 3 and out_v[a, q] >= 0:
                    q += 1
                if q == 3:
                    return ea, eb, hc, ch, False
                out_v[a, q] = b
                out_e[a, q] = m
                ea[m] = a
                eb[m] = b
                hc[m] = c
                ch[c, k] = m
                m += 1
    if m != E:
        return ea, eb, hc, ch, False
    for c in range(C):  # ... and the reverse half-edges
        n = cn[c]
        for k in range(n):
            a = cv[c, k]
            b = cv[c, k + 1] if k + 1 < n else cv[c, 0]
            if a > b:
                e = -1
                for q in range(3):
                    if out_v[b, q] == a:
                        e = out_e[b, q]
                if e < 0 or hc[e + E] >= 0:
                    return ea, eb, hc, ch, False
                hc[e + E] = c
                ch[c, k] = e + E
    for h in range(2 * E):
        if hc[h] < 0:
            return ea, eb, hc, ch, False
    return ea, eb, hc, ch, True


def tables(cv: np.ndarray, cn: np.ndarray, V: int) -> tuple[np.ndarray, ...]:
    """``(ea, eb, hc, ch)`` of a network, or ValueError when it is not a closed 3-fold network."""
    ea, eb, hc, ch, ok = build(cv, cn, int(V))
    if not ok:
        raise ValueError("the cell loops are not a closed network of 3-fold vertices (every edge must be run "
                         "once in each direction by two cells)")
    return ea, eb, hc, ch


def check(cv, cn, ea, eb, hc, ch) -> None:
    """Raise AssertionError unless the tables describe the loops ``cv``/``cn`` (tests, debugging)."""
    E = len(ea)
    used = np.zeros(2 * E, dtype=bool)
    for c in range(len(cn)):
        n = int(cn[c])
        for k in range(n):
            a, b = int(cv[c, k]), int(cv[c, (k + 1) % n])
            h = int(ch[c, k])
            assert 0 <= h < 2 * E and not used[h], f"cell {c} slot {k}: half-edge {h} missing or used twice"
            used[h] = True
            e = h % E
            tail, head = (ea[e], eb[e]) if h < E else (eb[e], ea[e])
            assert (tail, head) == (a, b), f"cell {c} slot {k}: half-edge {h} runs {tail}->{head}, not {a}->{b}"
            assert hc[h] == c, f"half-edge {h} has cell {hc[h]} on its left, not {c}"
        assert np.all(ch[c, n:] == -1) or n == ch.shape[1], f"cell {c}: stale slots past its {n} sides"
    assert used.all(), "some half-edges belong to no cell"


@njit(**_FAST)
def _gather(pos, ea, eb, hx, hy):
    for e in range(ea.shape[0]):
        a = np.uint64(ea[e])  # unsigned: no negative-index wraparound code in the address
        b = np.uint64(eb[e])
        hx[e] = pos[b, 0] - pos[a, 0]
        hy[e] = pos[b, 1] - pos[a, 1]


@njit(**_FAST)
def _minimum_image(hx, hy, hl, Lx, Ly, xy, thr):
    """Vectorised: edge vectors to their minimum image (whole ``(xy, Ly)`` first, then ``(Lx, 0)``,
    as :func:`sim.engine.kernels._mi2`) and their lengths; returns the number of
    edges shorter than ``thr``."""
    iLx = 1.0 / Lx
    iLy = 1.0 / Ly
    nshort = 0
    for e in range(hx.shape[0]):
        dx = hx[e]
        dy = hy[e]
        ny = np.floor(dy * iLy + 0.5)
        dy -= ny * Ly
        dx -= ny * xy
        dx -= np.floor(dx * iLx + 0.5) * Lx
        hx[e] = dx
        hy[e] = dy
        ln = np.sqrt(dx * dx + dy * dy)
        nshort += np.int64(ln < thr)
        hl[e] = ln
    return nshort


@njit(**_FAST)
def _negated(src, dst):
    for e in range(dst.shape[0]):
        dst[e] = -src[e]


@njit(**_FAST)
def _copied(src, dst):
    for e in range(dst.shape[0]):
        dst[e] = src[e]


@njit(cache=True)
def edge_geometry(pos, ea, eb, box, hx, hy, hl, thr):
    """Every half-edge's vector ``(hx, hy)`` and length ``hl`` (2E,); returns the number of edges
    shorter than ``thr``."""
    E = ea.shape[0]
    fx = hx[:E]
    fy = hy[:E]
    fl = hl[:E]
    _gather(pos, ea, eb, fx, fy)
    nshort = _minimum_image(fx, fy, fl, box[0], box[1], box[2], thr)
    _negated(fx, hx[E:])
    _negated(fy, hy[E:])
    _copied(fl, hl[E:])
    return nshort


@njit(cache=True, fastmath={"contract"})
def cell_geometry(cn, ch, a0, P0, ka, kp, hx, hy, hl, area, perim, flags, ca, cp):
    """Areas, perimeters and the energy from the half-edges; ``ca = ka (A - a0)`` and
    ``cp = 2 kp (P - P0)`` for the forces.

    ``flags[c]`` is set to 1 when cell c is not strictly convex with winding one (it then needs
    the full self-intersection test), else 0. Returns ``(energy, number of flagged cells)``.
    """
    energy = 0.0
    nflag = 0
    for c in range(cn.shape[0]):
        n = cn[c]
        h = np.uint64(ch[c, n - 1])
        pdx = hx[h]
        pdy = hy[h]
        prev_up = pdy >= 0.0
        P = 0.0
        X = 0.0
        Y = 0.0
        A2 = 0.0
        bad = False
        turns = 0
        for k in range(n):
            h = np.uint64(ch[c, k])
            ex = hx[h]
            ey = hy[h]
            P += hl[h]
            A2 += X * ey - Y * ex  # shoelace on the loop unwrapped from its first vertex
            X += ex
            Y += ey
            bad |= pdx * ey - pdy * ex <= 0.0  # not a left turn
            up = ey >= 0.0
            turns += np.int64(up != prev_up)  # sign changes of dy: 2 for winding one
            prev_up = up
            pdx = ex
            pdy = ey
        A = 0.5 * A2
        area[c] = A
        perim[c] = P
        f = np.uint8(bad or turns != 2 or A <= 0.0)
        flags[c] = f
        nflag += f
        dA = A - a0[c]
        dP = P - P0[c]
        energy += ka * dA * dA + kp * dP * dP
        ca[c] = ka * dA
        cp[c] = 2.0 * kp * dP
    return energy, nflag


@njit(cache=True)
def mark_short(hc, hl, thr, flags):
    """Set flag bit 1 (a T1 candidate) on both cells of every edge shorter than ``thr``."""
    E = hl.shape[0] // 2
    for e in range(E):
        if hl[e] < thr:
            flags[hc[e]] |= 2
            flags[hc[e + E]] |= 2


@njit(cache=True, fastmath={"contract"})
def edge_forces(ea, eb, hc, hx, hy, hl, ca, cp, force):
    """``force = -grad E`` from every edge's tension and pressure difference (module docstring)."""
    E = ea.shape[0]
    force[:, :] = 0.0
    for e in range(E):
        a = np.uint64(ea[e])
        b = np.uint64(eb[e])
        L = np.uint64(hc[e])
        R = np.uint64(hc[e + E])
        T = (cp[L] + cp[R]) / hl[e]  # the divider is idle in this loop, busy in the vector one
        q = ca[L] - ca[R]
        dx = hx[e]
        dy = hy[e]
        tx = T * dx
        ty = T * dy
        qx = q * dy
        qy = q * dx
        force[a, 0] += tx - qx
        force[a, 1] += ty + qy
        force[b, 0] += -tx - qx
        force[b, 1] += -ty + qy
