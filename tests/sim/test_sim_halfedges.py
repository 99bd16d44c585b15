"""The half-edge step (sim.engine.halfedges): forces against finite differences and the per-cell
reference kernel, tables kept in step with the loops through thousands of T1s and repairs."""

import math

import numpy as np
import pytest

import sim
from sim import _start
from sim.engine import halfedges as H
from sim.engine import kernels as K
from sim.engine.run import Arrays

from simhelpers import check_invariants, quick, ref_energy


def _arrays(pos, cells, box):
    return Arrays(pos, cells, box)


def _perturbed(seed=0, n=36, sigma=0.08, tilt=0.0):
    """A perturbed honeycomb, sheared affinely into a box of tilt ``tilt``."""
    pos, cells, box = _start.honeycomb(n)
    rng = np.random.default_rng(seed)
    pos = pos + sigma * rng.standard_normal(pos.shape)
    pos[:, 0] += tilt / box[1] * pos[:, 1]
    b = sim.Box(box[0], box[1], tilt)
    return _arrays(b.wrap(pos), cells, [box[0], box[1], tilt])


def _state(st, p0, a0=1.0):
    C = st.n_cells
    a0 = np.broadcast_to(np.asarray(a0, float), (C,)).copy()
    p0 = np.broadcast_to(np.asarray(p0, float), (C,))
    return st.kernel_state(a0, np.ascontiguousarray(p0 * np.sqrt(a0)))


def _energy_np(pos, st, s, ka, kp):
    """Independent NumPy energy with per-cell targets, in the (tilted) box of the state."""
    box = sim.Box(*st.box)
    e = 0.0
    for c in range(st.n_cells):
        idx = st.cv[c, :st.cn[c]]
        d = box.minimum_image(np.diff(pos[np.r_[idx, idx[:1]]], axis=0))
        xy = np.concatenate([[[0.0, 0.0]], np.cumsum(d[:-1], 0)])
        x, y = xy[:, 0], xy[:, 1]
        A = 0.5 * (np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))
        P = np.linalg.norm(d, axis=1).sum()
        e += ka * (A - s.a0[c]) ** 2 + kp * (P - s.P0[c]) ** 2
    return e


@pytest.mark.parametrize("tilt", [0.0, 1.3])
@pytest.mark.parametrize("p0", [3.6, 4.3])
def test_forces_match_finite_differences(p0, tilt):
    st = _perturbed(3, n=36, sigma=0.1, tilt=tilt)
    rng = np.random.default_rng(1)
    s = _state(st, p0 * (1 + 0.05 * rng.standard_normal(st.n_cells)), 1 + 0.2 * rng.random(st.n_cells))
    energy, nshort, nflag = K.geometry(s, 1.3, 0.7, 0.0)
    assert energy == pytest.approx(_energy_np(st.pos, st, s, 1.3, 0.7), rel=1e-12)
    h = 1e-6
    F = np.zeros_like(st.pos)
    for v in range(len(st.pos)):
        for d in range(2):
            out = []
            for sign in (h, -h):
                x = st.pos.copy()
                x[v, d] += sign
                out.append(_energy_np(x, st, s, 1.3, 0.7))
            F[v, d] = -(out[0] - out[1]) / (2 * h)
    np.testing.assert_allclose(s.force, F, atol=1e-6)
    np.testing.assert_allclose(s.force.sum(axis=0), 0.0, atol=1e-12)


def test_matches_the_per_cell_kernel_after_t1s():
    """Areas, perimeters, flags, energy and forces equal the per-cell reference to rounding."""
    t = sim.simulate(quick("none", p0=4.4, seed=5, n_cells=64, prep_motility_steps=1500, v0=1.0))
    assert t.meta["n_t1"] > 50 and set(t.n_sides()) != {6}
    st = Arrays.from_tissue(t)
    s = _state(st, 4.4)
    C, V = st.n_cells, len(st.pos)
    ref = [np.zeros((V, 2)), np.zeros(C), np.zeros(C), np.zeros(C, np.uint8)]
    e_ref, short_ref = K.geometry_forces(st.pos, st.cv, st.cn, st.box, 1.0, 1.0, s.a0, s.P0, *ref, 0.05)
    energy, nshort, nflag = K.geometry(s, 1.0, 1.0, 0.05)
    assert energy == pytest.approx(e_ref, rel=1e-13)
    np.testing.assert_allclose(s.force, ref[0], atol=1e-13)
    np.testing.assert_allclose(s.area, ref[1], rtol=1e-13)
    np.testing.assert_allclose(s.perim, ref[2], rtol=1e-13)
    np.testing.assert_array_equal(s.flags, ref[3])
    assert (nshort > 0) == (short_ref > 0) and nflag == int(np.sum(ref[3] & 1))


def test_tables_of_a_honeycomb():
    pos, cells, box = _start.honeycomb(16)
    st = _arrays(pos, cells, box)
    ea, eb, hc, ch = H.tables(st.cv, st.cn, len(st.pos))
    assert len(ea) == 3 * len(st.pos) // 2 == 48
    H.check(st.cv, st.cn, ea, eb, hc, ch)
    E = len(ea)
    for e in range(E):  # the two half-edges of an edge have the two cells that share it
        shared = {c for c in range(st.n_cells) if ea[e] in st.cv[c] and eb[e] in st.cv[c]}
        assert shared == {hc[e], hc[e + E]}


def test_tables_refuse_an_open_network():
    pos, cells, box = _start.honeycomb(16)
    st = _arrays(pos, cells, box)
    cv = st.cv.copy()
    cv[0, :st.cn[0]] = cv[0, :st.cn[0]][::-1]  # one cell clockwise: its edges run the wrong way
    with pytest.raises(ValueError, match="closed network"):
        H.tables(cv, st.cn, len(st.pos))
    with pytest.raises(ValueError, match="closed network"):
        H.tables(st.cv, st.cn, len(st.pos) + 1)


def test_check_catches_a_stale_table():
    pos, cells, box = _start.honeycomb(16)
    st = _arrays(pos, cells, box)
    ea, eb, hc, ch = H.tables(st.cv, st.cn, len(st.pos))
    ch = ch.copy()
    ch[0, 0], ch[0, 1] = ch[0, 1], ch[0, 0]
    with pytest.raises(AssertionError):
        H.check(st.cv, st.cn, ea, eb, hc, ch)


def test_tables_follow_thousands_of_t1s_and_repairs():
    """A strongly motile fluid: every T1 and forced repair keeps the tables exact."""
    from sim.effects.motility import Motility, MotilityParams
    from sim.engine.compose import phase_kernel

    t = sim.simulate(quick("none", p0=5.0, seed=2, n_cells=64, prep_motility_steps=200, prep_relax_steps=10))
    st = Arrays.from_tissue(t)
    s = _state(st, 5.0)
    rng = np.random.default_rng(0)
    th = rng.uniform(0, 2 * np.pi, st.n_cells)
    rec = MotilityParams(pol=np.ascontiguousarray(np.stack([np.cos(th), np.sin(th)], 1)), third=1.0 / 3,
                         sth=math.sqrt(2 * 0.01), dr=1.0)
    core = K.Core(dt=0.01, zeta=1.0, ka=1.0, kp=1.0, t1_threshold=0.01, t1_length=0.02, max_disp=0.5,
                  e_limit=1e9, max_repairs=50)
    kernel = phase_kernel((Motility,))
    for _ in range(6):
        kernel(s, core, 0, 400, rng, rec)
        assert s.info[0] == 0
        H.check(st.cv, st.cn, s.ea, s.eb, s.hc, s.ch)
    assert s.counters[K.C_T1] > 500 and s.counters[K.C_REPAIR] > 100
    check_invariants(st.tissue({}))


def test_legacy_entry_points_edit_in_place():
    """sim.mechanics' plain-array entry points (t1, t1_pass, repair_loop) still work."""
    t = quick("none", p0=4.1, seed=3, n_cells=36)
    t = sim.simulate(t)
    out = sim.mechanics.flip_edge(t, int(t.cells()[0][0]), int(t.cells()[0][1]))
    check_invariants(out)
    assert sim.mechanics.energy(out, 4.1) == pytest.approx(
        ref_energy(out.vertices, out.cells(), out.box, 4.1), rel=1e-12)
