"""Build the stretch-tensor library ``models/aniso_static.*`` (CSV, card JSON + Markdown, trees).

A Sobol design over p0 3.6-4.8, e 0-0.4, e_aniso 0-0.25 (a fifth of the tissues exactly
isotropic) and the shipped nuisance prior (preparation, cell-size and shape spread, junction-tension
fluctuations, microscope), each tissue simulated with the ``aniso_static`` scene and measured as
its exact network plus two raw images rendered at random angles
(:mod:`cvtinfer.calibration.aniso`); then fitted, conformally calibrated and cross-validated
(grouped by tissue) with the tensor targets (:mod:`cvtinfer.inference.tensor`).

Run (resumable: rerun after a kill)::

    python benchmarks/aniso/build_library.py                     # models/aniso_static, 1024 tissues
    python benchmarks/aniso/build_library.py --n 128 --out /tmp/aniso_dev.csv   # a quick one
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
MODELS = ROOT / "models"

PROTOCOL = ("aniso_static scene: 256 cells; the shipped preparation (honeycomb or random start, 3000 steps of "
            "self-propelled cells at a drawn v0 and length, 3000 of relaxation, zeta = 1), then a stretch along the box "
            "axes to 1 + e_x = (1 + e)(1 + e_aniso), 1 + e_y = (1 + e)/(1 + e_aniso) over 1000 steps, held to 5000 "
            "steps; junction-tension fluctuations (sigma 0-0.15) in every phase when drawn; dt = 0.01, KA = KP = 1, A0 = 1. "
            "Preparation, variability and microscope from the shipped nuisance prior (a third of the tissues in the "
            "paper's world, two thirds varied; field of view 20-100 % of the box). Each tissue is imaged twice, each "
            "time turned by a random angle (uniform 0-180 deg) with a random microscope, segmented as a user's raw "
            "image would be, and measured again from the render's exact labels.")
LIMITATIONS = ("Anisotropy is read from cell shape, which rearrangements erase: in a fluid with junction-tension "
               "fluctuations the shapes forget the stretch and e_aniso, e1 - e2 and theta are not identified "
               "(their intervals say so). The isotropic part e is identified as in the static library (solid) and weakly "
               "in the fluid. The design's e_aniso stops at 0.25 (e1/e2 up to 1.56): stronger anisotropy is out of "
               "distribution. theta is the measured axis of the cells' mean elongation; its interval comes from "
               "neighbouring library tissues' axis errors.")


def main(argv=None) -> None:
    from cvtinfer.calibration.aniso import build_aniso_library

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1024, help="tissues (a power of two)")
    ap.add_argument("--out", default=str(MODELS / "aniso_static.csv"))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--resume", action="store_true")
    ap.add_argument("--card-only", action="store_true",
                    help="rewrite the card's end-to-end figures and the Markdown card of a built library")
    args = ap.parse_args(argv)
    if args.card_only:
        from cvtinfer.inference.card import card_path, read_card, write_card

        card = read_card(card_path(args.out))
        _merge_end_to_end(card)
        write_card(card_path(args.out), card)
        write_markdown(card, Path(args.out).with_suffix(".md"))
        return
    t0 = time.time()
    lib = build_aniso_library(args.out, n=args.n, seed=args.seed, workers=args.workers, resume=args.resume)
    lib.card.update(protocol=PROTOCOL, limitations=LIMITATIONS, scene="aniso_static",
                    build_command=f"python benchmarks/aniso/build_library.py --n {args.n}")
    _merge_end_to_end(lib.card)
    lib.save(args.out)
    write_markdown(lib.card, Path(args.out).with_suffix(".md"))
    inf = lib.card["inference"]
    print(f"built {args.out}: {lib.card['n_tissues']} tissues, {lib.card['n_rows']} rows, "
          f"{lib.card['cpu_s'] / 60:.1f} CPU-min, {time.time() - t0:.0f} s wall")
    print(json.dumps({"cv": inf["cv"], "tensor": lib.card["tensor"]}, indent=1))


E2E = ROOT / "benchmarks" / "results" / "aniso" / "table.csv"


def _merge_end_to_end(card: dict) -> None:
    """The held-out figures of ``benchmarks/aniso/bench_tensor.py`` (when it has run) into the card."""
    import pandas as pd

    if not E2E.exists():
        return
    t = pd.read_csv(E2E)
    keep = t[t["part"].isin(["all", "iso (e_aniso = 0)", "e_aniso >= 0.1"])]
    card["end_to_end"] = {
        "source": "benchmarks/aniso/bench_tensor.py (benchmarks/results/aniso/table.md)",
        "rows": [{k: (None if isinstance(v, float) and v != v else v) for k, v in r.items()}
                 for r in keep.to_dict("records")]}


def _fmt(v, nd=3):
    return "–" if v is None else f"{v:.{nd}f}"


def write_markdown(card: dict, path: Path) -> None:
    """The model card as Markdown: what the library is, its cross-validated accuracy and its limits."""
    inf = card["inference"]
    cv = inf["cv"]
    ten = card["tensor"]
    lines = [f"# Model card: `{card['name']}` (stretch tensor)", "",
             f"Scene `{card.get('scene')}`, protocol hash `{card['protocol_hash']}`, {card['n_tissues']} tissues, "
             f"{card['n_rows']} rows; built with `{card.get('build_command', '')}` in {card['cpu_s'] / 60:.1f} CPU-minutes; "
             f"CSV SHA-256 `{card['csv_sha256']}`.",
             "", "## Protocol", "", card.get("protocol", ""), "",
             f"Design: {json.dumps(card['grid'].get('ranges', {}))}; nuisance prior of the shipped libraries.", "",
             "## Inference", "",
             f"Method `{inf['method']}` (k = {inf['k']}), targets {', '.join(inf['targets'])}; "
             f"{len(inf['features'])} rotation-invariant features, among them {', '.join(inf.get('extra_features', []))}. "
             f"theta: the measured `{ten['axis']}`, interval from the k = {ten['k']} nearest tissues' axis errors "
             f"(q = {ten['q']:.2f}).", "",
             "## Cross-validated accuracy (grouped by tissue, image views)", "",
             "| part | n | " + " | ".join(f"MAE {t}" for t in inf["targets"]) + " | " +
             " | ".join(f"cover {t}" for t in inf["targets"]) + " |",
             "|---|---|" + "---|" * (2 * len(inf["targets"]))]
    for part in ("all", "solid", "fluid"):
        r = cv.get(part, {})
        lines.append(f"| {part} | {int(r.get('n') or 0)} | " + " | ".join(_fmt(r.get(f'mae_{t}')) for t in inf["targets"])
                     + " | " + " | ".join(_fmt(r.get(f'cover_{t}'), 2) for t in inf["targets"]) + " |")
    tc = ten["cv"]
    lines += ["", f"theta: MAE {tc['mae_theta_deg']:.1f}° (all), {_fmt(tc['mae_theta_deg_solid_aniso'], 1)}° on "
              f"{tc['n_solid_aniso']} solid rows with e_aniso >= 0.1; 90 % intervals cover {tc['cover_theta']:.2f} "
              f"({_fmt(tc['cover_theta_solid_aniso'], 2)} there).", "",
              "End-to-end figures on held-out tissues: `benchmarks/results/aniso/table.md` (`benchmarks/aniso/bench_tensor.py`).",
              ""]
    e2e = card.get("end_to_end", {}).get("rows", [])
    if e2e:
        lines += ["| set | answer | phase | part | n | MAE e1 | MAE e2 | MAE e_aniso | θ error (°) | cover e1 / e2 / θ |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        for r in e2e:
            lines.append(f"| {r['set']} | {r['answer']} | {r['phase']} | {r['part']} | {r['n']} | {_fmt(r.get('mae_e1'))} | "
                         f"{_fmt(r.get('mae_e2'))} | {_fmt(r.get('mae_e_aniso'))} | {_fmt(r.get('mae_theta_deg'), 1)} | "
                         f"{_fmt(r.get('cover_e1'), 2)} / {_fmt(r.get('cover_e2'), 2)} / {_fmt(r.get('cover_theta'), 2)} |")
        lines.append("")
    lines += ["## Limitations", "", card.get("limitations", ""), ""]
    path.write_text("\n".join(lines))


if __name__ == "__main__":
    main()
