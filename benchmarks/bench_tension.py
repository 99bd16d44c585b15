"""Cost of junction-tension fluctuations per step, the 0.3.0 effect and the current one side by side.

    python benchmarks/bench_tension.py      # table; writes benchmarks/results/sim/bench_tension.json

What is timed (N = 256, p0 = 3.9, zeta = 1, on a prepared tissue, after warm-up, process CPU time
of the single-threaded step loop, best of ``--repeat`` interleaved runs of ``--steps`` steps):

* ``us_per_step_none``: the elastic step alone (T1s and crossing checks on);
* ``us_per_step_v030``: with ``TensionFluctuations(sigma, tau)`` as sim 0.3.0 had it (per-cell
  junction tables looked up through a vertex-pair cache; frozen in ``_tension_v030.py``);
* ``us_per_step_current``: with the current effect (per-edge tensions on the half-edge tables);
* ``effect_us_*``: the effect's own cost, the step with it minus the step without; ``ratio``: the
  0.3.0 effect's cost over the current one's, measured in the same run;
* ``*_code``: the same at ``sigma = 1e-9``: the effect's code runs in full but the tissue moves
  as without it (no extra T1s), so the difference to ``none`` is the code's own cost;
* ``rng_us_per_step``: the floor set by the random numbers alone (one standard normal per edge
  per step, ``E = 3N``), timed in the same run.

Same physics, shown on ensembles (``--seeds K``, 0 skips it): K tissues per implementation, each
prepared as ``sim.scenes.none`` (same seed, so the same preparation) and then run for
``--ens-steps`` steps with the fluctuations at ``p0 = 3.85`` (just fluid, where they drive T1s);
the table compares the T1s of that phase, ⟨p⟩, var(p) and P(6) of the final tissues (mean and
standard error over the seeds; the draws differ, so the tissues differ, but their laws must not).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

import sim
from sim.engine.compose import phase_kernel
from sim.engine.kernels import Core
from sim.engine.run import Arrays, PhaseContext, run
from sim.jit import njit
from sim.scene import Scene

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _tension_v030 import TensionFluctuationsV030  # noqa: E402

sim.effects.register(TensionFluctuationsV030)

CLOCK = time.process_time
OUT = Path(__file__).resolve().parent / "results" / "sim"


@njit(cache=True)
def _normals(rng, z, steps):
    for _ in range(steps):
        for e in range(z.shape[0]):
            z[e] = rng.standard_normal()


def _setup(base: Arrays, effect, p0: float):
    """A copy of ``base`` as kernel state, the phase constants and the effect's record."""
    st = Arrays(base.pos, base.tissue({}).cells(), base.box)
    C = st.n_cells
    scene = Scene(name="bench", p0=p0, n_cells=C)
    a0, p0s = np.ones(C), np.full(C, p0)
    s = st.kernel_state(a0, p0s * np.sqrt(a0))
    core = Core(dt=scene.dt, zeta=1.0, ka=scene.ka, kp=scene.kp, t1_threshold=scene.t1_threshold,
                t1_length=scene.t1_length, max_disp=0.5, e_limit=1e4 * C * (1 + p0 ** 2), max_repairs=max(16, C // 8))
    ctx = PhaseContext(scene=scene, rng=np.random.default_rng(1), a0=a0, p0=p0s, p0_nominal=p0)
    ctx.core, ctx.state = core, s
    records = ()
    if effect is not None:
        effect.setup(ctx)
        records = (effect.record(ctx),)
    return s, core, ctx.rng, records


def time_steps(base: Arrays, effect, steps: int, p0: float) -> float:
    """CPU seconds per step of the generated step loop with ``effect`` (None: elastic only)."""
    s, core, rng, records = _setup(base, effect, p0)
    kernel = phase_kernel(() if effect is None else (type(effect),))
    t0 = CLOCK()
    kernel(s, core, 0, steps, rng, *records)
    dt = CLOCK() - t0
    if s.info[0] != 0:
        raise RuntimeError(f"the step loop failed with status {s.info[0]}")
    return dt / steps


def ensemble(effect, seeds: int, steps: int, sigma_p0: float = 3.85, n: int = 256) -> dict:
    """Mean and standard error over ``seeds`` tissues of what the fluctuation phase leaves."""
    rows = []
    for seed in range(seeds):
        base = sim.scenes.none(p0=sigma_p0, seed=100 + seed, n_cells=n)
        prep = sim.simulate(base)
        scene = base.replace(phases=base.phases + (sim.Phase("fluctuating", steps, 1.0, (effect,)),))
        t = sim.simulate(scene)
        p = t.shape_indices()
        rows.append({"t1": t.meta["n_t1"] - prep.meta["n_t1"], "mean_p": p.mean(), "var_p": p.var(),
                     "p6": float(np.mean(t.n_sides() == 6))})
    out = {}
    for k in rows[0]:
        x = np.array([r[k] for r in rows], dtype=float)
        out[k] = (float(x.mean()), float(x.std(ddof=1) / np.sqrt(len(x))))
    return out


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--sigma", type=float, default=0.1)
    ap.add_argument("--tau", type=float, default=1.0)
    ap.add_argument("--n", type=int, default=256)
    ap.add_argument("--seeds", type=int, default=8, help="tissues per implementation in the ensemble check")
    ap.add_argument("--ens-steps", type=int, default=20000)
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)
    p0 = 3.9
    base, _ = run(sim.scenes.none(p0=p0, seed=1, n_cells=args.n))
    effects = {"none": None, "v030": TensionFluctuationsV030(args.sigma, args.tau),
               "current": sim.TensionFluctuations(args.sigma, args.tau),
               "v030_code": TensionFluctuationsV030(1e-9, args.tau), "current_code": sim.TensionFluctuations(1e-9, args.tau)}
    z = np.empty(3 * args.n)
    rng = np.random.default_rng(2)
    cases = {k: (lambda eff=eff: time_steps(base, eff, args.steps, p0)) for k, eff in effects.items()}
    cases["rng"] = lambda: _timed(lambda: _normals(rng, z, args.steps)) / args.steps
    for fn in cases.values():  # warm-up: compile or load every kernel
        fn() if fn is not cases["rng"] else _normals(rng, z, 10)
    best = {k: float("inf") for k in cases}
    for r in range(args.repeat):  # interleaved, so that load changes hit every case alike
        for k in (list(cases) if r % 2 == 0 else list(cases)[::-1]):
            best[k] = min(best[k], cases[k]())
    us = {k: v * 1e6 for k, v in best.items()}
    eff_old, eff_new = us["v030"] - us["none"], us["current"] - us["none"]
    out = {
        "us_per_step_none": round(us["none"], 3),
        "us_per_step_v030": round(us["v030"], 3),
        "us_per_step_current": round(us["current"], 3),
        "effect_us_v030": round(eff_old, 3),
        "effect_us_current": round(eff_new, 3),
        "ratio": round(eff_old / eff_new, 2),
        "step_with_effect_v030_over_current": round(us["v030"] / us["current"], 3),
        "effect_code_us_v030": round(us["v030_code"] - us["none"], 3),
        "effect_code_us_current": round(us["current_code"] - us["none"], 3),
        "code_ratio": round((us["v030_code"] - us["none"]) / (us["current_code"] - us["none"]), 2),
        "rng_us_per_step": round(us["rng"], 3),
        "n_cells": args.n, "edges": 3 * args.n, "p0": p0, "sigma": args.sigma, "tau": args.tau,
        "steps": args.steps, "repeat": args.repeat, "clock": "process_time",
        "load_avg_1min": round(os.getloadavg()[0], 2), "cpu_count": os.cpu_count(), "sim_version": sim.__version__,
    }
    if args.seeds:
        ens = {k: ensemble(effects[k], args.seeds, args.ens_steps) for k in ("v030", "current")}
        out["ensemble"] = {"seeds": args.seeds, "steps": args.ens_steps, "p0": 3.85,
                           **{k: {q: [round(m, 5), round(se, 5)] for q, (m, se) in v.items()} for k, v in ens.items()}}
    if not args.no_write:
        OUT.mkdir(parents=True, exist_ok=True)
        (OUT / "bench_tension.json").write_text(json.dumps(out) + "\n")
    for k, v in out.items():
        print(f"{k:>36}: {v}")
    return out


def _timed(fn) -> float:
    t0 = CLOCK()
    fn()
    return CLOCK() - t0


if __name__ == "__main__":
    main()
