"""What the anisotropic effects and observables cost, measured side by side in one process.

Prints one table and writes ``benchmarks/results/aniso/zero_cost.json``:

* ``source_identical``: the generated step loops of every phase of the built-in isotropic scenes are
  byte for byte those of a checkout without the new effects (``--baseline``, default the lead's
  ``/work/main`` when present): an absent effect is not in the loop, so it cannot cost anything;
* per-step CPU time (µs, N = 256, best of ``--repeat``) of a held phase with no deformation, with
  the isotropic static stretch, with the anisotropic one at ``e_aniso = 0`` and ``0.2``, and with
  simple shear, all run on copies of one prepared tissue;
* the measurement: the anisotropy observables' share of ``measure`` on a 256-cell tissue.

Run: ``python benchmarks/aniso/bench_zero_cost.py [--repeat 5] [--baseline /work/main]``
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

import sim
from sim.effects import AnisoStaticStretch, SimpleShear, StaticStretch
from sim.engine.run import Arrays, run
from sim.scene import Phase, Scene

ROOT = Path(__file__).resolve().parents[2]
OUT = ROOT / "benchmarks" / "results" / "aniso"
CLOCK = time.process_time
STEPS = 4000

_SOURCES = """
import json, sim
from sim.engine.compose import source
from sim.engine.run import _active
out = {}
for name in ("none", "static", "cyclic", "quench", "static_surrogate"):
    s = sim.scenes.get(name, p0=3.9, e=0.2, cycles=10)
    for ph in s.phases:
        out[name + "/" + ph.name] = source(tuple(type(e) for e in _active(s.tissue + ph.effects)))
print(json.dumps(out))
"""


def loop_sources(root: Path) -> dict:
    env = {**os.environ, "PYTHONPATH": str(root)}
    res = subprocess.run([sys.executable, "-c", _SOURCES], env=env, capture_output=True, text=True, check=True)
    return json.loads(res.stdout)


def _copy(state):
    return Arrays(state.pos, state.tissue({}).cells(), state.box)


def per_step(state, effects, repeat: int) -> float:
    scene = Scene(name="bench", p0=3.8, n_cells=256, phases=(Phase("held", STEPS, 1.0, effects),))
    best = float("inf")
    for _ in range(repeat):
        st = _copy(state)
        t0 = CLOCK()
        run(scene, state=st)
        best = min(best, CLOCK() - t0)
    return best / STEPS * 1e6


def measure_share(repeat: int) -> dict:
    from cvtinfer.geometry.network import Network
    from cvtinfer.observables import summary
    from cvtinfer.observables.anisotropy import anisotropy_statistics

    net = Network.from_tissue(sim.simulate(sim.scenes.aniso_static(p0=3.8, e=0.1, e_aniso=0.15, seed=1)))
    full = aniso = float("inf")
    for _ in range(repeat):
        t0 = CLOCK()
        summary.measure(net, extended=False)
        full = min(full, CLOCK() - t0)
        cells = summary._cells(net)
        dc = summary._dcvt(net, cells)
        el = summary.elongation(cells.inertia)
        t0 = CLOCK()
        anisotropy_statistics(net, used=cells.used, area=cells.area, inertia=cells.inertia, entry_nb=cells.entry_nb,
                              elongation=el, dcvt=dc)
        aniso = min(aniso, CLOCK() - t0)
    return {"measure_ms": 1e3 * full, "anisotropy_ms": 1e3 * aniso, "anisotropy_share": aniso / full}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--baseline", default="/work/main")
    args = ap.parse_args(argv)
    out: dict = {}
    base = Path(args.baseline)
    if (base / "sim").is_dir():
        ours, theirs = loop_sources(ROOT), loop_sources(base)
        out["source_identical"] = ours == theirs
        out["phases_compared"] = len(ours)
    state, _ = run(sim.scenes.none(p0=3.8, seed=1, n_cells=256))
    cases = {"no deformation": (), "static_stretch e=0.1": (StaticStretch(0.1, 1000),),
             "aniso_static e=0.1 e_aniso=0": (AnisoStaticStretch(0.1, 0.0, 1000),),
             "aniso_static e=0.1 e_aniso=0.2": (AnisoStaticStretch(0.1, 0.2, 1000),),
             "aniso_static inactive (0, 0)": (AnisoStaticStretch(0.0, 0.0, 1000),),
             "simple_shear gamma=0.2": (SimpleShear(0.2, 1000),)}
    per_step(state, (), 1)  # compile everything first
    for effs in cases.values():
        per_step(state, effs, 1)
    times = {name: per_step(state, effs, args.repeat) for name, effs in cases.items()}
    ref = times["no deformation"]
    out["us_per_step"] = times
    out["ratio_to_no_deformation"] = {k: v / ref for k, v in times.items()}
    out["measurement"] = measure_share(args.repeat)
    out["load"] = os.getloadavg()
    print(json.dumps(out, indent=1))
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "zero_cost.json").write_text(json.dumps(out, indent=1) + "\n")
    return out


if __name__ == "__main__":
    main()
