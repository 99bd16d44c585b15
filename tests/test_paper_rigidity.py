"""The arithmetic of the issue-16 paper scripts (benchmarks/paper/claim_*, rigidity_curve, recheck).

Small hand-made inputs with known answers; nothing here runs a sweep (the ``slow`` test at the
end runs one script in ``--quick`` mode end to end).
"""

from __future__ import annotations

import importlib
import math
import sys
from pathlib import Path

import numpy as np
import pytest

PAPER = Path(__file__).resolve().parents[1] / "benchmarks" / "paper"
NAMES = ("_common", "claim_b_eq_tracks_evm", "claim_d_p6_threshold", "claim_f_quench_depth", "claim_g_mean_field",
         "recheck", "rigidity_curve", "claim_a_stretch_stiffens", "sweeps")


@pytest.fixture(scope="module")
def mods():
    sys.path.insert(0, str(PAPER))
    try:
        yield {n: importlib.import_module(n) for n in NAMES}
    finally:
        sys.path.remove(str(PAPER))


def honeycomb(n=36):
    import sim

    return sim.simulate(sim.scenes.none(p0=3.6, n_cells=n, prep_motility_steps=0, prep_relax_steps=0))


def test_row_key_tells_variants_apart(mods):
    key = mods["_common"]._key
    a = {"scene": "static", "p0": 4.2, "e": 0.2, "seed": 1}
    assert key(a) == key(dict(a, variant=""))
    assert key(a) != key(dict(a, variant="ramp100"))


def test_broken_stick_finds_the_break(mods):
    bs = mods["claim_d_p6_threshold"].broken_stick
    x = np.repeat(np.linspace(0, 0.8, 9), 3)
    y = 0.6 - 0.5 * np.minimum(x, 0.3) + np.tile([-1e-3, 0, 1e-3], 9)
    xs, a, b, rss = bs(x, y, np.unique(x)[1:-1])
    assert xs == pytest.approx(0.3)
    assert a == pytest.approx(0.6, abs=1e-3) and b == pytest.approx(-0.5, abs=1e-2)


def test_transition_of_a_linear_modulus(mods):
    tr = mods["rigidity_curve"].transition
    p0 = np.round(np.arange(3.6, 4.11, 0.05), 3)
    g = np.maximum(0.0, 2.0 * (3.9 - p0))
    out = tr(p0, g)
    assert out["linear_zero"] == pytest.approx(3.9, abs=1e-9)
    assert out["first_p0_below_floor"] == pytest.approx(3.9)


def test_polar_energy_matches_cvtinfer_and_honeycomb(mods):
    from cvtinfer.geometry.network import Network
    from cvtinfer.observables.quantizer import quantizer_energy
    from sim.engine.run import Arrays

    t = honeycomb()
    st = Arrays.from_tissue(t)
    e = mods["claim_b_eq_tracks_evm"].polar_energy(st.pos, st.cv, st.cn, st.box)
    assert e == pytest.approx(quantizer_energy(Network.from_tissue(t), normalize=False), rel=1e-12)
    assert e / 36 == pytest.approx(5 / (18 * math.sqrt(3)), rel=1e-12)   # unit hexagons


def test_smooth_field_is_periodic(mods):
    f = mods["claim_b_eq_tracks_evm"].smooth_field
    box = np.array([5.0, 4.0])
    pos = np.array([[0.3, 0.7], [0.3 + 5.0, 0.7], [0.3, 0.7 + 4.0]])
    u = f(np.random.default_rng(0), pos, box)
    np.testing.assert_allclose(u[0], u[1], atol=1e-12)
    np.testing.assert_allclose(u[0], u[2], atol=1e-12)


def test_mean_field_helpers(mods):
    g = mods["claim_g_mean_field"]
    for n in (5, 6, 7, 8):
        assert g.p_affine(n, 0.0) == pytest.approx(g.p_reg(n), rel=1e-12)
        # claim 20: P ≈ P_reg (1 + 15/32 m²) for n >= 5
        h = 1e-4
        assert (g.p_affine(n, h) / g.p_reg(n) - 1) / h == pytest.approx(15 / 32, rel=2e-3)
        m2 = g.m_star2(n, 4.0)
        assert g.p_affine(n, m2) == pytest.approx(4.0, abs=1e-9)
    assert g.m_star2(6, 3.6) == 0.0
    # a regular hexagon has m = 0, a stretched one the m of its deformation
    t = honeycomb()
    n, p, m2 = g.cell_shapes(t)
    assert np.all(n == 6) and np.allclose(m2, 0.0, atol=1e-12) and np.allclose(p, g.p_reg(6))


def test_monotone_steps_counts_branches_and_mixtures(mods):
    ms = mods["recheck"].monotone_steps
    rows = [{"p0": 4.0, "e": e, "seed": s, "delta_cvt": d}
            for (e, s, d) in ((0.0, 1, 0.3), (0.1, 1, 0.2), (0.0, 2, 0.15), (0.1, 2, 0.1))]
    same, other = ms(rows)
    assert same == [2, 2]            # each preparation falls
    assert other == [1, 2]           # 0.3 -> 0.1 falls, 0.15 -> 0.2 rises


def test_dcvt_conventions_vanish_on_a_honeycomb(mods):
    out = mods["recheck"].dcvt_conventions(honeycomb())
    assert out["delta_cvt"] == pytest.approx(0.0, abs=1e-9)
    assert out["delta_nearest"] == pytest.approx(0.0, abs=1e-9)
    assert out["delta_matched_only"] == pytest.approx(0.0, abs=1e-9)
    assert out["frac_unmatched"] == 0.0


def test_knn_never_uses_its_own_preparation(mods):
    knn = mods["claim_f_quench_depth"].knn_e
    rows = [{"mean_p": 3.8, "e": 0.4, "seed": 1}, {"mean_p": 3.8, "e": 0.0, "seed": 2},
            {"mean_p": 3.9, "e": 0.2, "seed": 1}, {"mean_p": 3.9, "e": 0.1, "seed": 2}]
    pred = knn(rows, ("mean_p",), k=1)
    np.testing.assert_allclose(pred, [0.0, 0.4, 0.1, 0.2])


def test_claim_a_pairs_each_tissue_with_its_own_preparation(mods):
    a = mods["claim_a_stretch_stiffens"]
    rows = [{"p0": 4.0, "e": e, "seed": s, "shear_modulus": g, "t1_rate": t}
            for (e, s, g, t) in ((0.0, 1, 0.0, 0.01), (0.2, 1, 0.5, 0.0), (0.0, 2, 0.0, 0.02), (0.2, 2, 0.4, 0.0))]
    pairs = a.paired(rows)
    assert {(x["seed"], y["seed"]) for x, y in pairs} == {(1, 1), (2, 2)}
    summary, table = a.analyse(rows, "static")
    vals = {s["claim"]: s["value"] for s in summary}
    assert vals["static: fluid at e=0 -> solid after stretch (fraction of the fluid preparations)"] == 1.0
    assert a.felt_p0_eff("cyclic", 4.0, 0.44) == pytest.approx(4.0 / 1.2)


def test_sweeps_have_eight_preparations(mods):
    s = mods["sweeps"]
    for pts in (s.static8_points(False), s.cyclic8_points(False), s.quench8_points(False), s.ramp8_points(False),
                s.surrogate8_points(False), s.rigid_none_points(False)):
        per_point = {}
        for p in pts:
            per_point.setdefault((p["scene"], p["p0"], p["e"], p.get("variant", "")), set()).add(p["seed"])
        assert all(len(v) == 8 for v in per_point.values())


@pytest.mark.slow
def test_rigidity_curve_quick_end_to_end(tmp_path, mods, monkeypatch):
    monkeypatch.setenv("MPLBACKEND", "Agg")
    assert mods["rigidity_curve"].main(["--quick"]) == 0
