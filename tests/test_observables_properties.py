"""Invariances of the observables (Hypothesis): translation, rotation, scale, relabelling."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cvtinfer.geometry.voronoi import voronoi_tessellation
from cvtinfer.geometry.network import Network
from cvtinfer.observables.anisotropy import DIRECTIONAL
from cvtinfer.observables.summary import measure

SETTINGS = settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
MC = ("eq_steepness",)  # Monte-Carlo: equal under transformations of space, not under relabelling


def tissue(seed, n, periodic):
    rng = np.random.default_rng(seed)
    L = np.sqrt(n)
    pts = rng.uniform(0, L, (n, 2))
    for _ in range(2):  # two Lloyd steps: less extreme than Poisson-Voronoi, still disordered
        net = voronoi_tessellation(pts, box=[L, L])
        pts = np.asarray(net.cell_centroid())
    return voronoi_tessellation(pts, box=[L, L] if periodic else None)


def same(a, b, skip=(), rtol=1e-8):
    assert list(a) == list(b)
    for k in a:
        if k in skip:
            continue
        assert b[k] == pytest.approx(a[k], rel=rtol, abs=1e-10), k


_SAME = object()


def rebuilt(net, vertices=None, box=_SAME):
    return Network(
        net.vertices if vertices is None else vertices,
        net.cell_vertices,
        net.cell_offsets,
        box=net.box if box is _SAME else box,
        border=net.border,
    )


@SETTINGS
@given(seed=st.integers(0, 10**6), n=st.integers(30, 70), dx=st.floats(-50, 50), dy=st.floats(-50, 50))
def test_periodic_translation_and_scale(seed, n, dx, dy):
    net = tissue(seed, n, periodic=True)
    ref = measure(net)
    moved = rebuilt(net, np.mod(np.asarray(net.vertices) + [dx, dy], net.box))
    same(ref, measure(moved), rtol=1e-7)
    k = 3.3
    same(ref, measure(rebuilt(net, np.asarray(net.vertices) * k, box=net.box * k)), rtol=1e-7)


@SETTINGS
@given(
    seed=st.integers(0, 10**6),
    n=st.integers(80, 140),
    angle=st.floats(0, 2 * np.pi),
    scale=st.floats(0.01, 100),
    shift=st.tuples(st.floats(-1e3, 1e3), st.floats(-1e3, 1e3)),
)
def test_open_rotation_translation_scale(seed, n, angle, scale, shift):
    net = tissue(seed, n, periodic=False)
    ref = measure(net)
    c, s = np.cos(angle), np.sin(angle)
    v = np.asarray(net.vertices) @ np.array([[c, s], [-s, c]]) * scale + shift
    got = measure(rebuilt(net, v, box=None))
    # rotation turns the configuration under the same noise draws: only the MC estimate moves
    # (by its sampling error, large for the ~10-40 interior cells here; see test_cvt for its mean);
    # directions turn with the tissue (tests/test_anisotropy.py checks by how much)
    same(ref, got, skip=MC + DIRECTIONAL, rtol=1e-7)
    assert np.isfinite(got["eq_steepness"])
    # the elongation axis is a direction: it turns with the tissue (mod 180 degrees)
    turn = np.radians(got["elong_axis_deg"] - ref["elong_axis_deg"] - np.degrees(angle))
    assert np.angle(np.exp(2j * turn)) == pytest.approx(0.0, abs=1e-6)


@SETTINGS
@given(seed=st.integers(0, 10**6), periodic=st.booleans(), perm_seed=st.integers(0, 10**6))
def test_relabelling_cells_and_vertices_changes_nothing(seed, periodic, perm_seed):
    net = tissue(seed, 60 if periodic else 110, periodic)
    rng = np.random.default_rng(perm_seed)
    C, V = net.n_cells, net.n_vertices
    cell_perm = rng.permutation(C)
    vert_perm = rng.permutation(V)  # new index of each old vertex
    new_vertices = np.empty_like(np.asarray(net.vertices))
    new_vertices[vert_perm] = net.vertices
    loops = []
    for c in cell_perm:
        loop = vert_perm[net.cell(c)]
        loops.append(np.roll(loop, rng.integers(len(loop))))  # start each loop anywhere
    relabelled = Network(
        new_vertices,
        np.concatenate(loops),
        np.concatenate([[0], np.cumsum([len(x) for x in loops])]),
        box=net.box,
        border=np.asarray(net.border)[cell_perm],
    )
    ref, got = measure(net), measure(relabelled)
    same(ref, got, skip=MC, rtol=1e-9)
    assert np.isfinite(got["eq_steepness"])


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 10**6),
    periodic=st.booleans(),
    jitter=st.sampled_from([0.0, 0.05, 0.3, 1.0, 3.0]),
    collapse=st.integers(0, 3),
)
def test_mangled_networks_give_finite_rows_or_a_clear_error(seed, periodic, jitter, collapse):
    """Vertices thrown about (crossings, folds) and cells collapsed to a point: never NaN, never a crash."""
    from cvtinfer.errors import InputError

    net = tissue(seed, 40 if periodic else 90, periodic)
    rng = np.random.default_rng(seed)
    v = np.array(net.vertices) + rng.normal(scale=jitter * 0.6, size=(net.n_vertices, 2))
    for c in rng.choice(net.n_cells, size=collapse, replace=False):
        v[net.cell(c)] = v[net.cell(c)[0]]
    if periodic:
        v = np.mod(v, net.box)
    try:
        mangled = rebuilt(net, v)  # an edge thrown past half the box no longer closes its cell: NetworkError
        obs = measure(mangled)
    except InputError as exc:
        assert str(exc)  # a clear message, e.g. no usable cell left
        return
    assert all(np.isfinite(x) for x in obs.values())
    assert 1 <= obs["n_cells"] <= obs["n_cells_total"] - obs["n_self_intersecting"] - obs["n_degenerate"]
    if collapse:  # (collapsing a neighbour later may stretch a collapsed cell into a sliver)
        assert obs["n_degenerate"] + obs["n_self_intersecting"] >= 1
