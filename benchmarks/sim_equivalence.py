"""The half-edge step against the 0.1/0.2 cell-by-cell simulator: same observables, statistically.

    python benchmarks/sim_equivalence.py          # writes benchmarks/results/sim/equivalence.{csv,md}

A different summation order changes the last bits of the forces, and chaotic dynamics turns that
into a different trajectory, so tissues are no longer byte-identical. What must hold is that the
ensembles are the same: for each scene below, ``--seeds`` tissues with the frozen old simulator
(``/work/notes/simref/sim_old``) and as many with the new one, same seeds, and for every
observable (⟨p⟩, var(p), P(6), Δ_CVT from cvtinfer's measurement; T1 count and final energy from
the simulator) the difference of the two ensemble means in units of its standard error
(``z``; |z| < 3 everywhere is what equivalence at the 0.3 % level looks like), plus the mean
absolute difference of same-seed pairs and whether each pair ends with the same topology and how far
apart its vertices are (how far the trajectories drift apart: in this overdamped dynamics, hardly).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

OUT = Path(__file__).resolve().parent / "results" / "sim"
OBS = ("mean_p", "var_p", "p6", "delta_cvt", "n_t1", "energy")


def scenes(mod, seed):
    yield "static p0=3.8 e=0.2", mod.scenes.static(p0=3.8, e=0.2, seed=seed)
    yield "static p0=4.2 e=0.1", mod.scenes.static(p0=4.2, e=0.1, seed=seed)
    yield "static p0=4.6 e=0.3", mod.scenes.static(p0=4.6, e=0.3, seed=seed)
    yield "quench p0=4.4 e=0.2", mod.scenes.quench(p0=4.4, e=0.2, seed=seed)
    yield "cyclic p0=4.3 e=0.2 (200 cycles)", mod.scenes.cyclic(p0=4.3, e=0.2, seed=seed, cycles=200)


def observables(tissue) -> dict:
    import sim
    from cvtinfer.geometry.network import Network
    from cvtinfer.observables.summary import measure

    t = sim.Tissue(tissue.vertices, tissue.cell_vertices, tissue.cell_offsets, tissue.box, dict(tissue.meta))
    obs = measure(Network.from_tissue(t), extended=False)
    return {"mean_p": obs["mean_p"], "var_p": obs["var_p"], "p6": obs["p6"], "delta_cvt": obs["delta_cvt"],
            "n_t1": float(tissue.meta["n_t1"]), "energy": float(tissue.meta["energy"])}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=12)
    ap.add_argument("--old", default="/work/notes/simref")
    args = ap.parse_args(argv)
    sys.path.insert(0, args.old)
    import pandas as pd

    import sim
    import sim_old

    rows, pairs = [], []
    for seed in range(args.seeds):
        for (name, new), (_, old) in zip(scenes(sim, 1000 + seed), scenes(sim_old, 1000 + seed)):
            tissues = {}
            for which, mod, sc in (("new", sim, new), ("old", sim_old, old)):
                tissues[which] = mod.simulate(sc)
                rows.append({"scene": name, "seed": seed, "kernel": which, **observables(tissues[which])})
            a, b = tissues["new"], tissues["old"]
            same = a.cell_vertices.shape == b.cell_vertices.shape and bool(np.all(a.cell_vertices == b.cell_vertices))
            pairs.append({"scene": name, "seed": seed, "same_topology": same,
                          "max_dpos": float(np.abs(a.vertices - b.vertices).max()) if same else np.nan})
        print(f"seed {seed + 1}/{args.seeds} done", flush=True)
    pairs = pd.DataFrame(pairs)
    df = pd.DataFrame(rows)
    OUT.mkdir(parents=True, exist_ok=True)
    df.to_csv(OUT / "equivalence.csv", index=False)
    lines = ["# Half-edge step vs the cell-by-cell simulator (sim_old): ensemble equivalence", "",
             f"`python benchmarks/sim_equivalence.py --seeds {args.seeds}`: per scene {args.seeds} tissues with each "
             "kernel, same seeds. `z` = (mean new - mean old) / standard error of that difference; `pair` = mean "
             "|new - old| over same-seed pairs, relative to the ensemble's standard deviation.", "",
             "| scene | " + " | ".join(f"{o} old / new (z, pair)" for o in OBS) + " |",
             "|---|" + "---|" * len(OBS)]
    worst = 0.0
    for name, g in df.groupby("scene", sort=False):
        o = g[g.kernel == "old"].set_index("seed")
        n = g[g.kernel == "new"].set_index("seed")
        cells = []
        for k in OBS:
            se = np.sqrt(o[k].var(ddof=1) / len(o) + n[k].var(ddof=1) / len(n))
            z = (n[k].mean() - o[k].mean()) / se if se > 0 else 0.0
            sd = np.sqrt(0.5 * (o[k].var(ddof=1) + n[k].var(ddof=1)))
            pair = float(np.mean(np.abs(n[k] - o[k]))) / sd if sd > 0 else 0.0
            worst = max(worst, abs(z))
            cells.append(f"{o[k].mean():.4g} / {n[k].mean():.4g} ({z:+.2f}, {pair:.2f})")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += ["", f"Largest |z|: {worst:.2f} over {len(OBS) * df.scene.nunique()} comparisons.", "",
              "Same-seed pairs: final topology identical, and the largest vertex displacement between them:", "",
              "| scene | pairs with identical topology | median max abs(Δpos) | largest max abs(Δpos) |", "|---|---|---|---|"]
    for name, g in pairs.groupby("scene", sort=False):
        lines.append(f"| {name} | {int(g.same_topology.sum())} / {len(g)} | {g.max_dpos.median():.1e} | "
                     f"{g.max_dpos.max():.1e} |")
    pairs.to_csv(OUT / "equivalence_pairs.csv", index=False)
    (OUT / "equivalence.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
