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
