"""Build the shipped calibration libraries in ``models/`` with their model cards (JSON + .md).

Run (both cores, about 10 + 10 minutes on an idle 2-core machine)::

    python benchmarks/build_libraries.py            # static, cyclic and quench
    python benchmarks/build_libraries.py static     # one of them

Each library is built with :func:`cvtinfer.calibration.build.calibrate` (resumable: rerun after a kill),
then fitted, conformally calibrated and cross-validated (grouped by seed) into its card.
End-to-end figures on held-out raw images come from ``bench_inference_e2e.py`` and are merged
into the card when ``benchmarks/results/library/e2e_<name>_summary.csv`` exists.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "models"
RESULTS = ROOT / "benchmarks" / "results" / "library"

#: What each shipped library is built from. Grids are START:STOP:STEP, both ends included.
SPECS = {
    "static": {
        "scene": "static", "p0": "3.7:5.8:0.1", "e": "0:0.5:0.05", "seeds": 2, "method": "gbr", "k": 10,
        "area_pins_e": True,
        "defaults_rationale": "From benchmarks/results/library/accuracy_vs_cost.csv (end-to-end error on the same 100 held-out "
                              "raw images): 2 seeds, not 1 -- solid MAE(e) 0.043 vs 0.055 (1 seed misses the 0.05 target), "
                              "fluid MAE(p0_eff) 0.016 vs 0.019, for twice the cost (3-8 seeds were not measured: out of this "
                              "session's CPU budget); p0 step 0.1, not 0.2 -- fluid MAE(p0_eff) 0.016 vs 0.034, the fluid's <p> "
                              "tracks p0_eff and needs the finer grid; e step 0.05, not 0.1 -- fluid MAE(e) 0.064 vs 0.075 and "
                              "MAE(p0_eff) 0.016 vs 0.022 at 1.8x the cost (the whole build stays at 5.6 CPU-minutes, under 3 "
                              "minutes on two idle cores); 256 cells and the paper's step counts -- on the coarse sweep grid "
                              "(66 tissues, one view) 64/256/1024 cells gave MAE(e) 0.074/0.080/0.081, not resolved by so small "
                              "a library, so the paper's N stays (images hold ~200 interior cells, as a rendered 256-cell tissue "
                              "does); a quarter of the steps clearly hurts (MAE(e) 0.092, fluid MAE(p0_eff) 0.18) while x1/2 and "
                              "x2 are within the sweep's noise of x1, and the library must follow the experiment's protocol, "
                              "so x1 stays.",
        "limitations": "End to end on 100 held-out raw images: fluid MAE(e) 0.064 misses the 0.03 target -- in the fluid "
                       "e is identified only through the imprint of the preparation on the topology, and p0 = p0_eff (1 + e) "
                       "inherits that error (fluid MAE(p0) 0.25); the intervals say so (e intervals 0.27 wide on average, "
                       "identifiable: false). The e intervals over-cover (0.98; 1.00 in the solid, above the 85-95 % band): "
                       "conservative where e is weakly identified. The CV coverage (0.90) is 0.90 by construction (the "
                       "conformal quantile is fitted on those out-of-fold predictions); the end-to-end coverage is the "
                       "independent check. A reference area (--reference-area with --pixel-size) pins e for this scene.",
        "protocol": "Paper's static scene: 256 cells, honeycomb start; 3000 steps with self-propelled cells "
                    "(v0 = 0.5, Dr = 1, the simulator default, see scene_template) and 3000 of relaxation (zeta = 1); isotropic stretch of coordinates and box "
                    "to 1 + e over 1000 steps, held to 5000 steps; dt = 0.01, KA = KP = 1, A0 = 1.",
    },
    "cyclic": {
        "scene": "static_surrogate", "card_scene": "cyclic", "p0": "3.7:5.8:0.1", "e": "0:0.5:0.1", "seeds": 2,
        "method": "gbr", "k": 10, "area_pins_e": False,
        "surrogate": "Built from sim's static_surrogate scene (static stretch to e_h = sqrt(1 + e) - 1), not from the "
                     "150 000-step cyclic scene, to keep regeneration to minutes. Checked end to end on 24 raw images of "
                     "tissues run through the real cyclic scene (unseen seeds, random p0 in 3.7-5.8 and e in 0-0.5): phase "
                     "24/24, MAE(p0_eff) 0.038 with a bias of +0.033 (the real cyclic tissues look slightly less stretched "
                     "than the surrogate at the same e), MAE(e) 0.085; the exact-network control reads them with MAE(p0_eff) "
                     "0.21. Build from the cyclic scene itself (cvtinfer calibrate --scene cyclic ...) for a "
                     "surrogate-free library (several times the CPU time: 150 000 instead of 11 000 steps per tissue).",
        "limitations": "e is coarser here (step 0.1) and weakly identified: CV MAE(e) 0.10. A reference area does not pin e: "
                       "cyclic-stretch images are taken at some phase of the cycle and the simulation ends unstretched.",
        "protocol": "Cyclic stretch (paper: sinusoid between 1 and 1 + e, period 50 steps, zeta = 100, ends "
                    "unstretched) represented by the simulator's static surrogate: the static scene at "
                    "e_h = sqrt(1 + e) - 1 (the fast-cycle average of the stretch felt by the perimeter term). "
                    "p0_eff = p0 / sqrt(1 + e). Shape observables are scale-free, so the surrogate's stretched "
                    "final state and the cyclic scene's unstretched one measure alike.",
    },
    "quench": {
        "scene": "quench", "p0": "3.7:5.8:0.1", "e": "0:0.5:0.1", "seeds": 2, "method": "gbr", "k": 10,
        "area_pins_e": False,
        "protocol": "Paper's quench scene (Fig. S4): preparation as static, then p0 lowered linearly to p0 / (1 + e) "
                    "over 1000 steps and held to 5000 steps (zeta = 1); no stretch, so cell areas do not change and "
                    "p0_eff = p0 / (1 + e).",
        "limitations": "Coarser e grid (0.1) than static. A reference area does not pin e (a quench does not change areas). "
                       "End-to-end figures from 24 held-out raw quench images only.",
    },
}


def build(name: str, workers: int = 2, card_only: bool = False, models: Path = MODELS) -> dict:
    from cvtinfer.calibration.build import calibrate
    from cvtinfer.inference.library import Library

    spec = SPECS[name]
    out = Path(models) / f"{name}.csv"
    if card_only:
        lib = Library.read(out)
    else:
        t0 = time.perf_counter()
        calibrate(spec["scene"], out, p0=spec["p0"], e=spec["e"], seeds=spec["seeds"], workers=workers, resume=True)
        wall = time.perf_counter() - t0
        lib = Library.read(out)
        lib.card["name"] = name
        lib.finalize_card(method=spec["method"], k=spec["k"])
        t1 = time.perf_counter()
        lib.model()
        lib.card["fit_s"] = time.perf_counter() - t1
        lib.card["wall_s_build"] = lib.card.get("wall_s_last_run", wall)
    lib.card["protocol"] = spec["protocol"]
    lib.card["area_pins_e"] = spec["area_pins_e"]
    if "card_scene" in spec:
        lib.card["built_from_scene"] = spec["scene"]
        lib.card["scene"] = spec["card_scene"]
    lib.card["build_command"] = f"python benchmarks/build_libraries.py {name}"
    lib.card["cli_equivalent"] = (f"cvtinfer calibrate --scene {spec['scene']} --p0 {spec['p0']} --e {spec['e']} "
                                  f"--seeds {spec['seeds']} --out {name}.csv")
    e2e = RESULTS / f"e2e_{name}_summary.csv"
    if e2e.exists():
        s = pd.read_csv(e2e, index_col=0)
        lib.card["end_to_end"] = {idx: {c: (None if pd.isna(v) else float(v)) for c, v in row.items()}
                                  for idx, row in s.to_dict("index").items()}
    notes = MODELS / f"{name}.notes.json"
    if notes.exists():
        lib.card.update(json.loads(notes.read_text()))
    lib.save(out)
    write_markdown(lib.card, Path(models) / f"{name}.md")
    return lib.card


def _fmt(v, nd=3):
    return "n/a" if v is None else f"{v:.{nd}f}"


def write_markdown(card: dict, path: Path) -> None:
    inf = card.get("inference", {})
    g = card["grid"]
    lines = [
        f"# Model card: `{card['name']}` calibration library",
        "",
        f"- **Scene**: `{card['scene']}` (protocol hash `{card['protocol_hash']}`). {card.get('protocol', '')}",
        f"- **Grid**: p0 {g['p0'][0]}–{g['p0'][-1]} ({len(g['p0'])} values), e {g['e'][0]}–{g['e'][-1]} "
        f"({len(g['e'])} values), {g['seeds']} seeds per point; {card['n_tissues']} tissues "
        f"({card.get('n_failed', 0)} failed to simulate and are absent), {card['n_rows']} rows.",
        "- **Measured like images**: every tissue is measured as the exact periodic network (view `exact`, "
        "diagnostics only) and as three rendered raw micrographs (`img16`, `img24`, `img36`: cell diameter 16/24/36 px, "
        "SNR 6/10/15) segmented and measured by `cvtinfer.analyze(image, kind='raw')`, exactly as a user's image. "
        "The model is fitted on the image views.",
        f"- **Cost**: {card['cpu_s'] / 60:.1f} CPU-minutes to generate "
        f"(wall {_fmt(card.get('wall_s_build'), 0)} s on the shared 2-core machine); model refit at load {_fmt(card.get('fit_s'), 1)} s.",
        f"- **Model**: `{inf.get('method')}` (k = {inf.get('k')}) on {len(inf.get('features', []))} standardised, "
        "scale-free observables; 90 % normalised conformal intervals (normaliser: target spread over the k nearest library "
        "tissues in an importance-weighted metric); p_solid from a gradient-boosting classifier.",
        f"- **Version**: cvtinfer {card.get('version')}; CSV SHA-256 `{card.get('csv_sha256')}`.",
        "",
        "## Accuracy",
        "",
        "| evaluation | part | n | MAE e | MAE p0 | MAE p0_eff | phase acc | cover e | cover p0 | cover p0_eff |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for label, block in (("CV (grouped by seed)", inf.get("cv", {})), ("end to end, raw images", card.get("end_to_end", {}))):
        for part in ("all", "solid", "fluid"):
            r = block.get(part)
            if not r:
                continue
            lines.append(f"| {label} | {part} | {int(r['n'])} | {_fmt(r.get('mae_e'))} | {_fmt(r.get('mae_p0'))} | "
                         f"{_fmt(r.get('mae_p0_eff'))} | {_fmt(r.get('phase_acc'))} | {_fmt(r.get('cover_e'), 2)} | "
                         f"{_fmt(r.get('cover_p0'), 2)} | {_fmt(r.get('cover_p0_eff'), 2)} |")
    for key in ("defaults_rationale", "limitations", "surrogate"):
        if card.get(key):
            lines += ["", f"## {key.replace('_', ' ').capitalize()}", "", card[key]]
    lines += ["", f"Regenerate: `{card.get('build_command')}` (or `{card.get('cli_equivalent')}`).", ""]
    path.write_text("\n".join(lines))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*", default=list(SPECS))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--card-only", action="store_true", help="merge results into the cards of existing libraries")
    ap.add_argument("--models", type=Path, default=MODELS, help="folder to build in (default: models/)")
    a = ap.parse_args(argv)
    for name in a.names:
        card = build(name, a.workers, a.card_only, a.models)
        cv = card["inference"]["cv"]["all"]
        print(f"{name}: {card['n_tissues']} tissues, {card['cpu_s'] / 60:.1f} CPU-min; CV MAE e {cv['mae_e']:.3f}, "
              f"p0_eff {cv['mae_p0_eff']:.3f}, phase {cv['phase_acc']:.3f}")


if __name__ == "__main__":
    main()
