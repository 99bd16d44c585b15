"""Shared preparations, before and after: the same library grid built straight and branched.

    python benchmarks/build_branched_library.py static --no-branch --no-plateau --out /tmp/static_straight.csv
    python benchmarks/build_branched_library.py static --no-plateau --out /tmp/static_branched.csv
    python benchmarks/branching_before_after.py /tmp/static_straight.csv /tmp/static_branched.csv
                                                   # writes benchmarks/results/library/branching_static.{md,csv}

*Straight*: every tissue its own preparation and seed (the tissues of ``cvtinfer calibrate``).
*Branched*: one preparation per ``(p0, seed)``, continued into every ``e`` (``sim.prepare``).
Compared: the build cost from the cards (CPU of all jobs; the simulator steps each tissue needs),
the cross-validated accuracy in the cards (GroupKFold by seed), and end to end on the 100 held-out
raw static images of ``bench_inference_e2e`` (cached).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pandas as pd

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))
RESULTS = HERE / "results" / "library"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("straight", type=Path)
    ap.add_argument("branched", type=Path)
    ap.add_argument("--name", default="branching_static")
    a = ap.parse_args(argv)
    import bench_inference_e2e as e2e

    from cvtinfer.inference.library import Library

    hold = e2e.holdout_set("static", 100, p0_range=(3.7, 5.8))
    rows = []
    for label, path in (("straight", a.straight), ("branched", a.branched)):
        lib = Library.read(path)
        card = lib.card
        t = lib.table.drop_duplicates(["p0", "e", "seed"])
        planned = int(t["steps_planned"].iloc[0])
        n_groups = t.groupby(["p0", "seed"]).ngroups
        prep = planned - int(card["scene_template"]["phases"][-1]["steps"])
        sim_steps = len(t) * (planned - prep) + (n_groups if bool(t["branched"].iloc[0]) else len(t)) * prep
        pred = e2e.evaluate(lib, hold)
        s = e2e.summary(pred)
        cv = card["inference"]["cv"]
        for part in ("all", "solid", "fluid"):
            rows.append({"library": label, "part": part, "cv_mae_e": cv[part]["mae_e"],
                         "cv_mae_p0_eff": cv[part]["mae_p0_eff"], "cv_phase": cv[part]["phase_acc"],
                         "e2e_n": int(s.loc[part, "n"]), "e2e_mae_e": s.loc[part, "mae_e"],
                         "e2e_mae_p0_eff": s.loc[part, "mae_p0_eff"], "e2e_phase": s.loc[part, "phase_acc"],
                         "e2e_cover_e": s.loc[part, "cover_e"], "cpu_min": card["cpu_s"] / 60,
                         "sim_steps_per_tissue": sim_steps / len(t), "independent_preparations": n_groups
                         if bool(t["branched"].iloc[0]) else len(t)})
    df = pd.DataFrame(rows)
    RESULTS.mkdir(parents=True, exist_ok=True)
    df.to_csv(RESULTS / f"{a.name}.csv", index=False)
    lines = [f"# Shared preparations before/after ({a.straight.name} vs {a.branched.name})", "",
             "`python benchmarks/branching_before_after.py STRAIGHT.csv BRANCHED.csv`: CV from the cards (GroupKFold by "
             "seed), end to end on the 100 held-out raw static images. CPU-min from the cards (the shared machine's load "
             "inflates both; the straight build also paid the workers' first compilation, ~0.8 CPU-min).", "",
             "| library | part | CV MAE e | CV MAE p0_eff | CV phase | e2e n | e2e MAE e | e2e MAE p0_eff | e2e phase | "
             "e2e cover e | CPU-min | sim steps / tissue | independent preparations |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['library']} | {r['part']} | {r['cv_mae_e']:.4f} | {r['cv_mae_p0_eff']:.4f} | "
                     f"{r['cv_phase']:.3f} | {r['e2e_n']} | {r['e2e_mae_e']:.4f} | {r['e2e_mae_p0_eff']:.4f} | "
                     f"{r['e2e_phase']:.3f} | {r['e2e_cover_e']:.2f} | {r['cpu_min']:.2f} | "
                     f"{r['sim_steps_per_tissue']:.0f} | {r['independent_preparations']} |")
    (RESULTS / f"{a.name}.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
