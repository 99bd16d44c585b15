"""The cyclic library from the real cyclic scene vs the shipped static-surrogate one, side by side.

    python benchmarks/cyclic_library_compare.py cyclic "0.1 surrogate=/path/cyclic_0_1.csv" \\
        "grid cyclic scene=benchmarks/results/library/cyclic_scene.csv"   # writes cyclic_scene_vs_surrogate.{md,csv}

Both libraries infer the same held-out raw images of tissues run through the real cyclic scene
(ζ = 100 sinusoid, 3 000 cycles, measured at s = 1, seeds no library used), rendered at random
microscope settings and analysed as a user's image (``bench_inference_e2e.holdout_set``): the
24 images of the shipped card's evaluation (p0 3.7–5.8, e 0–0.5) plus ``--extra`` more from the
solid side (p0 3.7–4.3), where the first set holds only five. Reported per library: MAE, bias,
phase accuracy and 90 % interval coverage, for the solid and the fluid, and the build cost from
its card.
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
    ap.add_argument("libraries", nargs="+", help="shipped names or CSVs, each optionally as LABEL=PATH")
    ap.add_argument("--extra", type=int, default=40)
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args(argv)
    import bench_inference_e2e as e2e

    from cvtinfer.inference.library import Library

    sets = [e2e.holdout_set("cyclic", 24, p0_range=(3.7, 5.8), workers=a.workers)]
    if a.extra:
        sets.append(e2e.holdout_set("cyclic", a.extra, p0_range=(3.7, 4.3), seed=1, workers=a.workers))
    hold = pd.concat(sets, ignore_index=True)
    libs = {}
    for spec in a.libraries:
        label, _, where = spec.rpartition("=")
        libs[label or where] = Library.load(where)
    rows, per_image = [], []
    for name, lib in libs.items():
        pred = e2e.evaluate(lib, hold)
        pred["library"] = name
        per_image.append(pred)
        s = e2e.summary(pred)
        card = lib.card
        for part in ("all", "solid", "fluid"):
            r = s.loc[part]
            rows.append({"library": name, "part": part, "n": int(r["n"]), "mae_e": r["mae_e"], "bias_e": r["bias_e"],
                         "mae_p0_eff": r["mae_p0_eff"], "bias_p0_eff": r["bias_p0_eff"], "phase_acc": r["phase_acc"],
                         "cover_e": r["cover_e"], "cover_p0_eff": r["cover_p0_eff"], "cover_p0": r["cover_p0"],
                         "cpu_min": card.get("cpu_s", float("nan")) / 60, "n_tissues": card.get("n_tissues"),
                         "wall_s": card.get("wall_s_build", card.get("wall_s_last_run"))})
    table = pd.DataFrame(rows)
    RESULTS.mkdir(parents=True, exist_ok=True)
    table.to_csv(RESULTS / "cyclic_scene_vs_surrogate.csv", index=False)
    pd.concat(per_image).to_csv(RESULTS / "cyclic_scene_vs_surrogate_images.csv", index=False)
    lines = ["# Cyclic libraries on the same held-out images of the real cyclic scene", "",
             f"`python benchmarks/cyclic_library_compare.py {' '.join(repr(x) if ' ' in x else x for x in a.libraries)}`: "
             f"{len(hold)} held-out raw images of real cyclic-scene tissues ({len(sets[0])} of the shipped card's "
             f"evaluation, {len(hold) - len(sets[0])} more at p0 3.7-4.3). Targets (issue 12): solid MAE(e) <= 0.05, "
             "fluid MAE(p0_eff) <= 0.02, phase >= 98 %, 90 % intervals covering 85-95 %. *phase* is scored "
             "against the label p0_eff < 3.81 (these tissues' shear modulus is not measured); a library that "
             "defines its phase by rigidity (the shipped ones) calls tissues solid that are rigid just above "
             "3.81, where homogeneous tissues still are (docs/rigidity.md).", "",
             "| library | part | n | MAE e | bias e | MAE p0_eff | bias p0_eff | phase | cover e | cover p0_eff | "
             "tissues | CPU-min | wall s |", "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['library']} | {r['part']} | {r['n']} | {r['mae_e']:.3f} | {r['bias_e']:+.3f} | "
                     f"{r['mae_p0_eff']:.3f} | {r['bias_p0_eff']:+.3f} | {r['phase_acc']:.3f} | {r['cover_e']:.2f} | "
                     f"{r['cover_p0_eff']:.2f} | {r['n_tissues']} | {r['cpu_min']:.1f} | "
                     f"{'n/a' if r['wall_s'] is None else round(r['wall_s'])} |")
    (RESULTS / "cyclic_scene_vs_surrogate.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
