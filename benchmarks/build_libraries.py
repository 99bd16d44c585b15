"""Build the shipped calibration libraries in ``models/`` with their model cards (JSON + .md).

Run (both cores; an idle 2-core machine takes about 21 min for static, 38 for cyclic, 12 for quench)::

    python benchmarks/build_libraries.py            # static, cyclic and quench
    python benchmarks/build_libraries.py static     # one of them
    python benchmarks/build_libraries.py --refit    # refit the models on the rows already built

Every library is a scrambled Sobol design over ``p0``, ``e`` and the nuisance prior
:data:`cvtinfer.calibration.nuisance.DEFAULT_PRIOR` (preparation, cell-size and tension
variability, microscope; ``docs/library.md``), built with
:func:`cvtinfer.calibration.build.calibrate` (resumable: rerun after a kill), then fitted,
conformally calibrated and cross-validated (grouped by tissue) into its card, for raw images and,
separately, for exact label images. Every tissue's shear modulus and T1 rate are measured too
(``sim.rigidity.library_columns``), and the model infers the shear modulus. Held-out figures (``benchmarks/bench_real_tissue.py``) are
merged into the card when ``benchmarks/results/realtissue/summary_<name>.csv`` exists.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "models"
HELD_OUT = ROOT / "benchmarks" / "results" / "realtissue"

_PREP_MOTILITY = ("Each tissue's preparation, variability and microscope come from the nuisance prior: a third in the "
         "paper's world (the scene's own preparation, uniform cells), two thirds varied (honeycomb or random "
         "start, motility strength and duration, lognormal cell-size spread sigma_area 0-0.5, per-cell p0 spread "
         "sigma_p0 0-0.06, junction-tension fluctuations 0-0.15); each tissue is rendered twice, each time with a random "
         "microscope (cell diameter 14-60 px, blur, junction width, SNR, illumination, field of view 20-100 %), "
         "segmented as a user's raw image would be, and measured again from the render's exact labels.")
# the prior since noise preparations joined it (every shipped isotropic library is built with it)
_PREP = ("Each tissue's preparation, variability and microscope come from the nuisance prior: a third in the "
         "paper's world (the scene's own preparation, uniform cells), two thirds varied (honeycomb or random "
         "start; a preparation by self-propelled cells of random strength, or, for a third of them, by thermal noise "
         "on the vertices at T 0.0005-0.01; random duration; lognormal cell-size spread sigma_area 0-0.5, per-cell p0 spread "
         "sigma_p0 0-0.06, junction-tension fluctuations 0-0.15); each tissue is rendered twice, each time with a random "
         "microscope (cell diameter 14-60 px, blur, junction width, SNR, illumination, field of view 20-100 %), "
         "segmented as a user's raw image would be, and measured again from the render's exact labels.")

#: What each shipped library is built from: a Sobol design of ``n`` tissues over these ranges.
SPECS = {
    "static": {
        "scene": "static", "n": 2048, "seed": 21, "p0": (3.7, 5.4), "e": (0.0, 0.5), "method": "gbr", "k": 10,
        "protocol": "Paper's static scene: 256 cells; a preparation (3000 steps with self-propelled cells, 3000 of "
                    "relaxation, zeta = 1), then an isotropic stretch of coordinates and box to 1 + e over 1000 steps, "
                    "held to 5000 steps; dt = 0.01, KA = KP = 1. ",
        "limitations": "Tissues prepared by a history the prior lacks are read worse than the library's own CV "
                       "says: on held-out heterogeneous tissues prepared by junction-tension pulses alone, by thermal "
                       "noise hotter than the prior's, or not at all (benchmarks/results/realtissue/, set histories) "
                       "the raw intervals cover e, p0 and p0_eff in 78 %, 68 % and 88 %. Near the transition a spread "
                       "of p0 makes tissues with p0_eff just above 3.81 rigid, and their p0_eff reads low. A "
                       "two-cell-type tissue imaged raw is not told from a broad single population. A reference area "
                       "(--reference-area with --pixel-size) pins e for this scene.",
    },
    "cyclic": {
        "scene": "cyclic", "n": 1024, "seed": 22, "p0": (3.7, 5.4), "e": (0.0, 0.5), "method": "gbr", "k": 10,
        "protocol": "Paper's cyclic scene (zebrafish heartbeat): the static scene's preparation, then 150 000 steps "
                    "of a sinusoidal stretch between 1 and 1 + e with period 50 steps at zeta = 100, measured "
                    "unstretched at the end of a cycle; p0_eff = p0 / sqrt(1 + e). ",
        "limitations": "e is weakly identified (the tissue is imaged unstretched); a reference area does not pin it. "
                       "On 64 held-out raw images of cyclic runs in the paper's world "
                       "(benchmarks/results/library/cyclic_scene_vs_surrogate.md): solid MAE(e) 0.052, fluid "
                       "MAE(p0_eff) 0.046, phase 95 % by the p0_eff label (the misses: p0_eff 3.815-3.85, "
                       "called solid; two of them are rigid by their measured G: benchmarks/cyclic_rigidity_check.py), "
                       "intervals covering 0.87-0.97; the paper-world grid library "
                       "benchmarks/results/library/cyclic_scene.csv (--library) reads them with solid MAE(e) 0.055 "
                       "and fluid MAE(p0_eff) 0.035: sharper in p0_eff where the preparation is known.",
    },
    "quench": {
        "scene": "quench", "n": 1024, "seed": 23, "p0": (3.7, 5.8), "e": (0.0, 0.5), "method": "gbr", "k": 10,
        "protocol": "Paper's quench scene (Fig. S4): the static scene's preparation, then p0 lowered linearly to "
                    "p0 / (1 + e) over 1000 steps and held to 5000 steps (zeta = 1); no stretch, so cell areas do not "
                    "change and p0_eff = p0 / (1 + e). ",
        "limitations": "A reference area does not pin e (a quench does not change areas). A quench and a static "
                       "stretch of the same depth give nearly the same shapes: the image does not tell them apart. "
                       "On 24 held-out raw quench images in the paper's world (benchmarks/bench_inference_e2e.py "
                       "--library quench --scene quench --n 24): MAE(e) 0.051, MAE(p0_eff) 0.042, phase 24 of 24 (by "
                       "p0_eff), intervals covering e and p0_eff in 1.00, against 0.036, 0.028 and 96 % for cvtinfer 0.1's paper-world grid "
                       "library. 23 tissues (random starts at high p0 with strong motility) could not be prepared and "
                       "are absent.",
    },
}


def build(name: str, workers: int | None = None, card_only: bool = False, models: Path = MODELS,
          refit: bool = False) -> dict:
    from cvtinfer.calibration.build import calibrate
    from cvtinfer.calibration.design import sobol_design, sobol_info
    from cvtinfer.calibration.nuisance import DEFAULT_PRIOR
    from cvtinfer.calibration.views import View
    from cvtinfer.inference.library import Library

    spec = SPECS[name]
    out = Path(models) / f"{name}.csv"
    if card_only or refit:
        lib = Library.read(out)
        if refit:  # fit, calibrate and cross-validate the models again on the rows already built
            t1 = time.perf_counter()
            lib.finalize_card(method=spec["method"], k=spec["k"])
            lib.card["fit_s"] = time.perf_counter() - t1
    else:
        how = dict(p0=spec["p0"], e=spec["e"], prior=DEFAULT_PRIOR, seed=spec["seed"])
        pts, info = sobol_design(spec["n"], **how), sobol_info(**how)
        t0 = time.perf_counter()
        calibrate(spec["scene"], out, design=pts, design_info=info, views=[View("exact")], workers=workers,
                  resume=True, rigidity=True)
        wall = time.perf_counter() - t0
        lib = Library.read(out)
        lib.card["name"] = name
        t1 = time.perf_counter()
        lib.finalize_card(method=spec["method"], k=spec["k"])
        lib.card["fit_s"] = time.perf_counter() - t1
        lib.card["wall_s_build"] = lib.card.get("wall_s_last_run", wall)
    # the prior the rows were drawn from, as the card records it, says which preparations they have
    prior = lib.card.get("grid", {}).get("prior", {}).get("tissue", {})
    lib.card["protocol"] = spec["protocol"] + (_PREP if "prep" in prior else _PREP_MOTILITY)
    lib.card["limitations"] = spec["limitations"]
    lib.card["build_command"] = f"python benchmarks/build_libraries.py {name}"
    lib.card["cli_equivalent"] = (f"cvtinfer calibrate --scene {spec['scene']} --tissues {spec['n']} --design-seed "
                                  f"{spec['seed']} --p0 {spec['p0'][0]}:{spec['p0'][1]} --e {spec['e'][0]}:{spec['e'][1]} "
                                  f"--rigidity --out {name}.csv")
    held = HELD_OUT / f"summary_{name}.csv"
    if held.exists():
        s = pd.read_csv(held)
        s = s[s["stratum"] == "all"]
        lib.card["held_out"] = [{k: (None if pd.isna(v) else (v if isinstance(v, str) else float(v)))
                                 for k, v in r.items() if k != "stratum"} for r in s.to_dict("records")]
    lib.save(out)
    write_markdown(lib.card, Path(models) / f"{name}.md")
    return lib.card


def _fmt(v, nd=3):
    return "n/a" if v is None else f"{v:.{nd}f}"


def write_markdown(card: dict, path: Path) -> None:
    """The card as Markdown: what the library is, what it costs, how accurate it is."""
    g = card["grid"]
    prior = g.get("prior", {})
    lines = [
        f"# Model card: `{card['name']}` calibration library",
        "",
        f"- **Scene**: `{card['scene']}` (protocol hash `{card['protocol_hash']}`). {card.get('protocol', '')}",
        f"- **Design**: {card['n_tissues']} tissues ({card.get('n_failed', 0)} failed to simulate and are absent), "
        f"a scrambled Sobol sequence (seed {g.get('seed')}) over p0 {g['p0'][0]}–{g['p0'][-1]}, e {g['e'][0]}–{g['e'][-1]} "
        f"and the nuisance prior below; {card['n_rows']} rows (two renders per tissue, each measured as a raw image and from its exact labels).",
        f"- **Cost**: {card['cpu_s'] / 60:.1f} CPU-minutes to generate (wall {_fmt(card.get('wall_s_build'), 0)} s "
        f"on the 2-core machine); fitting and calibrating the models {_fmt(card.get('fit_s'), 0)} s, stored as "
        "`.trees.npz` beside the CSV (no refit at load).",
        f"- **Model**: `{card.get('inference', {}).get('method')}` quantile trees (k = {card.get('inference', {}).get('k')}); "
        "90 % conformal intervals; one model for raw images, one for label images, skeletons and networks; the "
        "adequacy test (joint distance, predictive check, envelope) decides whether an answer is backed.",
        f"- **Phase**: *solid* means {card.get('inference', {}).get('phase_definition', 'p0_eff < 3.81')} "
        "(`p_solid` is its probability; `docs/rigidity.md`).",
        f"- **Version**: cvtinfer {card.get('version')}; CSV SHA-256 `{card.get('csv_sha256')}`.",
        "",
        "## Nuisance prior",
        "",
        "| key | prior |",
        "|---|---|",
    ]
    for scope in ("tissue", "view"):
        for k, v in prior.get(scope, {}).items():
            lines.append(f"| {k} | {v} |")
    lines += ["", "## Accuracy", "",
              "Cross-validated over the whole prior (grouped by tissue):", "",
              "| input | n | MAE e | MAE p0 | MAE p0_eff | MAE sigma_area | phase acc | cover e | cover p0_eff |",
              "|---|---|---|---|---|---|---|---|---|"]
    blocks = [("raw images", card.get("inference", {}).get("cv", {}).get("all"))]
    for kind, block in card.get("inference_by_input", {}).items():
        blocks.append((f"{kind} (exact labels)", block.get("cv", {}).get("all")))
    for label, r in blocks:
        if r:
            lines.append(f"| {label} | {int(r['n'])} | {_fmt(r.get('mae_e'))} | {_fmt(r.get('mae_p0'))} | "
                         f"{_fmt(r.get('mae_p0_eff'))} | {_fmt(r.get('mae_sigma_area'))} | {_fmt(r.get('phase_acc'))} | "
                         f"{_fmt(r.get('cover_e'), 2)} | {_fmt(r.get('cover_p0_eff'), 2)} |")
    held = card.get("held_out")
    if held:
        lines += ["", "On held-out tissues made the way no library is (`benchmarks/heldout_tissues.py`, "
                  "`benchmarks/bench_real_tissue.py`; *flagged*: answer not backed):", "",
                  "| set | input | n | flagged | solid MAE e | fluid MAE p0_eff | phase acc | cover e | cover p0_eff |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for r in held:
            lines.append(f"| {r['set']} | {r['input']} | {int(r['n'])} | {_fmt(r.get('flagged'), 2)} | "
                         f"{_fmt(r.get('mae_e_solid'))} | {_fmt(r.get('mae_p0eff_fluid'))} | {_fmt(r.get('phase_acc'), 2)} | "
                         f"{_fmt(r.get('cover_e'), 2)} | {_fmt(r.get('cover_p0_eff'), 2)} |")
    for key in ("limitations",):
        if card.get(key):
            lines += ["", f"## {key.capitalize()}", "", card[key]]
    lines += ["", f"Regenerate: `{card.get('build_command')}` (or `{card.get('cli_equivalent')}`).", ""]
    path.write_text("\n".join(lines))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*", default=list(SPECS))
    ap.add_argument("--workers", type=int, default=None, help="worker processes (default: every core)")
    ap.add_argument("--card-only", action="store_true", help="merge results into the cards of existing libraries")
    ap.add_argument("--refit", action="store_true",
                    help="fit, calibrate and cross-validate existing libraries again, without simulating")
    ap.add_argument("--models", type=Path, default=MODELS, help="folder to build in (default: models/)")
    a = ap.parse_args(argv)
    for name in a.names:
        card = build(name, a.workers, a.card_only, a.models, refit=a.refit)
        cv = card["inference"]["cv"]["all"]
        print(f"{name}: {card['n_tissues']} tissues, {card['cpu_s'] / 60:.1f} CPU-min; CV MAE e {cv['mae_e']:.3f}, "
              f"p0_eff {cv['mae_p0_eff']:.3f}, phase {cv['phase_acc']:.3f}")


if __name__ == "__main__":
    main()
