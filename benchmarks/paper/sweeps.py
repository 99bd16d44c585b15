"""The sweeps behind the paper figures, shared by the figure scripts.

Each sweep is cached in ``benchmarks/results/paper/sweep_<name>[_quick].csv`` (one row per
tissue, see :mod:`_common`). Full sweeps follow the paper (N = 256, the supplement's
protocols); ``--quick`` sweeps use N = 64, a coarser grid, one seed and shorter cyclic runs.

=============  ==========================================================  ===============
sweep          points (full)                                               used by
=============  ==========================================================  ===============
none           preparation only, p0 3.70:4.50:0.05, seeds 1-3              Fig 1, S1, 2b, 3
none_voronoi   the same from a random Voronoi start, seeds 1-2            Fig 1, S1 (extra)
cyclic         cyclic stretch, p0 3.7:4.5:0.1 x e 0:0.5:0.1, seeds 1-2     Fig 2, 3, S2, eq.
static         static stretch, p0 3.7:4.5:0.1 x e 0:0.5:0.1, seeds 1-2     S3, 3d (static)
quench         p0 quench, p0 3.7:4.5:0.1 x e 0:0.5:0.1, seed 1             S4
surrogate      static at sqrt(1+e)-1 and at e/2, at the cyclic e > 0 points  equivalence
=============  ==========================================================  ===============
"""

from __future__ import annotations

from _common import RESULTS, grid

QUICK = {"n_cells": 64}
QUICK_CYCLES = 400


def csv_path(name: str, quick: bool):
    return RESULTS / f"sweep_{name}{'_quick' if quick else ''}.csv"


def p0_values(quick: bool, fine: bool = False) -> list[float]:
    if quick:
        return grid(3.7, 4.5, 0.2)
    return grid(3.7, 4.5, 0.05 if fine else 0.1)


def e_values(quick: bool) -> list[float]:
    return [0.0, 0.2, 0.4] if quick else grid(0.0, 0.5, 0.1)


def _points(scene, p0s, es, seeds, overrides, keep=False):
    quick = overrides.get("n_cells") == QUICK["n_cells"]
    return [{"scene": scene, "p0": p0, "e": e, "seed": s, "overrides": dict(overrides),
             "keep": keep, "quick": quick} for p0 in p0s for e in es for s in seeds]


def none_points(quick: bool) -> list[dict]:
    """Unstretched homogeneous tissues (the supplement's preparation only)."""
    seeds = [1] if quick else [1, 2, 3]
    return _points("none", p0_values(quick, fine=True), [0.0], seeds,
                   QUICK if quick else {}, keep=True)


def none_voronoi_points(quick: bool) -> list[dict]:
    """Unstretched tissues prepared from a random Voronoi start instead of the honeycomb.

    Not in the paper (which starts from a honeycomb); shows how much of Fig. 1's low-p0 end
    is the memory of the start. Stored as scene ``none`` in ``sweep_none_voronoi.csv``.
    """
    seeds = [1] if quick else [1, 2]
    o = dict(QUICK if quick else {}, start="voronoi")
    return _points("none", p0_values(quick, fine=True), [0.0], seeds, o)


def cyclic_points(quick: bool) -> list[dict]:
    """Cyclic stretch (ζ = 100, period 50 steps, 3 000 cycles; quick: 400 cycles)."""
    o = dict(QUICK, cycles=QUICK_CYCLES) if quick else {}
    return _points("cyclic", p0_values(quick), e_values(quick), [1] if quick else [1, 2], o,
                   keep=True)


def static_points(quick: bool) -> list[dict]:
    """Static stretch (ramp 1 000 steps, held to 5 000, ζ = 1)."""
    seeds = [1] if quick else [1, 2]
    return _points("static", p0_values(quick), e_values(quick), seeds, QUICK if quick else {})


def quench_points(quick: bool) -> list[dict]:
    """p0 quenched to p0/(1+e) over 1 000 steps, held to 5 000 (ζ = 1)."""
    return _points("quench", p0_values(quick), e_values(quick), [1], QUICK if quick else {})


def surrogate_points(quick: bool) -> list[dict]:
    """Static stretch at e_h = sqrt(1+e)-1 (the fast-cycle equivalent) and at e/2 (the paper's).

    The e/2 runs are stored as scene ``static`` with ``e`` = e/2.
    """
    o = QUICK if quick else {}
    es = [e for e in e_values(quick) if e > 0]
    p0s = p0_values(quick)
    pts = _points("static_surrogate", p0s, es, [1], o)
    pts += _points("static", p0s, [round(e / 2, 9) for e in es], [1], o)
    return pts


# ------------------------------------------------------------------------------------------------
# Sweeps with eight independent preparations per point (issue 16). Seeds 1-8: one seed is one
# preparation, and the same seed at every e of a sweep is the same preparation branched into all
# stretches (the preparation phases are identical and deterministic). ``--quick``: N = 64, two seeds.
# These rows carry the rigidity columns of sim.rigidity.library_columns.
# ================  ============================================================  =================
# sweep             points (full)                                                 used by
# ================  ============================================================  =================
# rigid_none        preparation only, p0 3.60:4.20:0.05, honeycomb start          G(p0), (a), (b), (g)
# rigid_none_vor    the same from a random Voronoi start                          G(p0), (b), (g)
# static8           static p0 3.7:4.5:0.1 x e 0:0.5:0.1                            (a), (b), 8b, 5
# cyclic8           cyclic p0 {3.7 3.8 3.9 4.0 4.2 4.5} x e {0 0.2 0.4}             (a), 5, 13, 16
# cyclic8_vor       cyclic p0 {3.7 3.8} x e {0 0.2 0.4}, Voronoi start              13
# surrogate8        static_surrogate p0 3.7:5.3:0.1 x e 0:0.8:0.1 (G: p0<=4.5, e<=.5) (d), (e), 8b
# half8             static at e/2 at the cyclic8 points with e > 0                  16
# quench8           quench p0 3.7:4.5:0.1 x e 0:0.5:0.1                            (f), 15
# ramp8             static and quench, p0 {3.9 4.2 4.5} x e {0.2 0.4}, ramp 100-3000 (c)
# ================  ============================================================  =================

SEEDS8 = tuple(range(1, 9))


def seeds8(quick: bool) -> tuple:
    return (1, 2) if quick else SEEDS8


def _q(quick: bool, **extra) -> dict:
    return dict(QUICK, **extra) if quick else dict(extra)


def _pts(scene, p0s, es, seeds, overrides, *, rigidity=True, keep_tissue=False, variant="", quick=False):
    return [{"scene": scene, "p0": p0, "e": e, "seed": s, "overrides": dict(overrides), "quick": quick,
             "rigidity": rigidity(p0, e) if callable(rigidity) else rigidity,
             "keep_tissue": keep_tissue(p0, e) if callable(keep_tissue) else keep_tissue,
             **({"variant": variant} if variant else {})}
            for p0 in p0s for e in es for s in seeds]


def rigid_none_points(quick: bool, start: str = "honeycomb") -> list[dict]:
    """Prepared, unstretched tissues with their shear modulus and T1 rate."""
    p0s = grid(3.6, 4.2, 0.2 if quick else 0.05)
    o = _q(quick) if start == "honeycomb" else _q(quick, start=start)
    return _pts("none", p0s, [0.0], seeds8(quick), o, keep_tissue=True, quick=quick,
                variant="" if start == "honeycomb" else start)


def static8_points(quick: bool) -> list[dict]:
    keep = lambda p0, e: p0 in (3.9, 4.2) and e in (0.2, 0.4)  # noqa: E731 - the tissues of claim (b)
    return _pts("static", p0_values(quick), e_values(quick), seeds8(quick), _q(quick), keep_tissue=keep,
                quick=quick)


CYCLIC8_P0 = (3.7, 3.8, 3.9, 4.0, 4.2, 4.5)
CYCLIC8_E = (0.0, 0.2, 0.4)


def cyclic8_points(quick: bool, start: str = "honeycomb") -> list[dict]:
    if start == "honeycomb":
        p0s = (3.8, 4.2) if quick else CYCLIC8_P0
    else:
        p0s = (3.8,) if quick else (3.7, 3.8)
    es = (0.0, 0.4) if quick else CYCLIC8_E
    o = _q(quick, cycles=QUICK_CYCLES) if quick else {}
    if start != "honeycomb":
        o["start"] = start
    return _pts("cyclic", p0s, es, seeds8(quick), o, quick=quick, variant="" if start == "honeycomb" else start)


def surrogate8_points(quick: bool) -> list[dict]:
    p0s = grid(3.7, 5.3, 0.4 if quick else 0.1)
    es = [0.0, 0.4, 0.8] if quick else grid(0.0, 0.8, 0.1)
    rig = lambda p0, e: p0 <= 4.5 + 1e-9 and e <= 0.5 + 1e-9  # noqa: E731
    keep = lambda p0, e: e == 0  # noqa: E731 - unstretched tissues for the Δ_CVT convention check
    return _pts("static_surrogate", p0s, es, seeds8(quick), _q(quick), rigidity=rig, keep_tissue=keep, quick=quick)


def half8_points(quick: bool) -> list[dict]:
    """Static stretch at e/2 (the paper's time average) at the cyclic8 points with e > 0."""
    c = cyclic8_points(quick)
    pts = {(p["p0"], p["e"]) for p in c if p["e"] > 0}
    out = []
    for p0, e in sorted(pts):
        out += _pts("static", [p0], [round(e / 2, 9)], seeds8(quick), _q(quick), rigidity=False, quick=quick)
    return out


def quench8_points(quick: bool) -> list[dict]:
    return _pts("quench", p0_values(quick), e_values(quick), seeds8(quick), _q(quick), quick=quick)


RAMPS = (100, 300, 1000, 3000)
RAMP_HOLD = 4000


def ramp8_points(quick: bool) -> list[dict]:
    """Static stretch and p0 quench at ramp lengths over more than a decade, each held 4 000 steps."""
    ramps = (100, 1000) if quick else RAMPS
    p0s = (4.2,) if quick else (3.9, 4.2, 4.5)
    es = (0.4,) if quick else (0.2, 0.4)
    out = []
    for scene in ("static", "quench"):
        for r in ramps:
            out += _pts(scene, p0s, es, seeds8(quick), _q(quick, ramp_steps=r, steps=r + RAMP_HOLD),
                        variant=f"ramp{r}", quick=quick)
    return out
