"""Build the stretch-tensor library ``models/aniso_static.*`` (CSV, card JSON + Markdown, trees).

A Sobol design over p0 3.6-4.8, e 0-0.4, e_aniso 0-0.25 (a fifth of the tissues exactly
isotropic) and the shipped nuisance prior (a third in the paper's world; preparation, cell-size and
shape spread, junction-tension fluctuations, microscope, field of view), each tissue simulated with
the ``aniso_static`` scene and measured as its exact network plus two images rendered at random
angles, each read as the raw micrograph and as its exact label image
(:mod:`cvtinfer.calibration.aniso`); then fitted, conformally calibrated and cross-validated
(grouped by tissue) with the tensor targets, one model per input class, with the θ intervals and
the anisotropy test of each (:mod:`cvtinfer.inference.tensor`). 1024 tissues: 8.3 CPU-minutes of
simulation and measurement (4.3 min wall with 2 workers on the 2-core machine), then about
3 min to fit and calibrate.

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
            "self-propelled cells at a drawn v0 and length or, for a third of the varied tissues, of thermal noise "
            "on the vertices at T 0.0005-0.01, then 3000 of relaxation, zeta = 1), then a stretch along the box "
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
    keep = t[t["part"].isin(["all", "e_aniso >= 0.1"]) & (t["set"] != "iso")]

    def plain(frame):
        return [{k: (None if isinstance(v, float) and v != v else v) for k, v in r.items()} for r in frame.to_dict("records")]

    card["end_to_end"] = {"source": "benchmarks/aniso/bench_tensor.py (benchmarks/results/aniso/table.md)",
                          "rows": plain(keep)}
    iso = E2E.with_name("isotropic.csv")
    if iso.exists():  # every held-out set's isotropic tissues together
        card["end_to_end"]["isotropic"] = plain(pd.read_csv(iso))


def _fmt(v, nd=3):
    return "–" if v is None else f"{v:.{nd}f}"


def write_markdown(card: dict, path: Path) -> None:
    """The model card as Markdown: what the library is, its cross-validated accuracy and its limits."""
    inf = card["inference"]
    cv = inf["cv"]
    ten = card["tensor"]
    lines = [f"# Model card: `{card['name']}` (stretch tensor)", "",
             f"Scene `{card.get('scene')}`, protocol hash `{card['protocol_hash']}`, {card['n_tissues']} tissues, "
             f"{card['n_rows']} rows (exact networks, raw micrographs and their label images); built with "
             f"`{card.get('build_command', '')}` in {card['cpu_s'] / 60:.1f} CPU-minutes of simulation and measurement"
             + (f" ({card['wall_s_last_run'] / 60:.1f} min wall)" if card.get("wall_s_last_run") else "")
             + f"; CSV SHA-256 `{card['csv_sha256']}`.",
             "", "## Protocol", "", card.get("protocol", ""), "",
             f"Design: {json.dumps(card['grid'].get('ranges', {}))}; nuisance prior of the shipped libraries.", "",
             "## Inference", "",
             f"Method `{inf['method']}` (k = {inf['k']}), targets {', '.join(inf['targets'])}; "
             f"{len(inf['features'])} rotation-invariant features, among them {', '.join(inf.get('extra_features', []))}. "
             f"theta: the measured `{ten['axis']}`, interval from the k = {ten['k']} nearest tissues' axis errors "
             f"(q = {ten['q']:.2f}" + ("; " + ", ".join(f"{g} axes {v:.2f}" for g, v in ten["q_group"].items())
                                        if ten.get("q_group") else "") + ").", "",
             "## Cross-validated accuracy (grouped by tissue, image views)", "",
             "| input, part | n | " + " | ".join(f"MAE {t}" for t in inf["targets"]) + " | " +
             " | ".join(f"cover {t}" for t in inf["targets"]) + " |",
             "|---|---|" + "---|" * (2 * len(inf["targets"]))]
    blocks = [("raw", inf)] + [(kind, b) for kind, b in (card.get("inference_by_input") or {}).items()]
    for kind, block in blocks:
        for part in ("all", "solid", "fluid"):
            r = block["cv"].get(part, {})
            lines.append(f"| {kind}, {part} | {int(r.get('n') or 0)} | "
                         + " | ".join(_fmt(r.get(f'mae_{t}')) for t in inf["targets"])
                         + " | " + " | ".join(_fmt(r.get(f'cover_{t}'), 2) for t in inf["targets"]) + " |")
    lines += [""]
    for kind, t in [("raw", ten)] + list((ten.get("by_input") or {}).items()):
        tc = t["cv"]
        lines.append(f"theta ({kind}): MAE {tc['mae_theta_deg']:.1f}° (all), {_fmt(tc['mae_theta_deg_solid_aniso'], 1)}° on "
                     f"{tc['n_solid_aniso']} solid rows with e_aniso >= 0.1; 90 % intervals cover {tc['cover_theta']:.2f} "
                     f"({_fmt(tc['cover_theta_solid_aniso'], 2)} there).")
        iso = (t.get("isotropy") or {}).get("plain")
        if iso:
            c = iso["cv"]
            lines.append(f"Anisotropy test ({kind}): z = e_aniso / (σ + floor) above {iso['threshold_by_phase']['solid']:.2f} "
                         f"(predicted solid) or {iso['threshold_by_phase']['fluid']:.2f} (fluid), calibrated on "
                         f"{iso['n_isotropic']} isotropic rows; out of fold isotropic rows read e_aniso ≈ 0 in "
                         f"{c['iso_reads_zero']:.2f} (symmetric interval alone {c['iso_reads_zero_symmetric']:.2f}), "
                         f"e_aniso >= 0.1 detected in {_fmt(c['detected_aniso_ge_0.1_solid'], 2)} of solids and "
                         f"{_fmt(c['detected_aniso_ge_0.1_fluid'], 2)} of fluids.")
        lines.append("")
    lines += ["End-to-end figures on held-out tissues: `benchmarks/results/aniso/table.md` (`benchmarks/aniso/bench_tensor.py`).",
              ""]
    e2e = card.get("end_to_end", {}).get("rows", [])
    if e2e:
        lines += ["| set | input | answer | phase | part | n | MAE e1 | MAE e2 | MAE e_aniso | θ error (°) | cover e1 / e2 / θ |",
                  "|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in e2e:
            lines.append(f"| {r['set']} | {r.get('input', 'raw')} | {r['answer']} | {r['phase']} | {r['part']} | {r['n']} | {_fmt(r.get('mae_e1'))} | "
                         f"{_fmt(r.get('mae_e2'))} | {_fmt(r.get('mae_e_aniso'))} | {_fmt(r.get('mae_theta_deg'), 1)} | "
                         f"{_fmt(r.get('cover_e1'), 2)} / {_fmt(r.get('cover_e2'), 2)} / {_fmt(r.get('cover_theta'), 2)} |")
        lines.append("")
    pooled = card.get("end_to_end", {}).get("isotropic", [])
    if pooled:
        lines += ["Held-out isotropic tissues (every set): the e_aniso interval reaches 0 in", "",
                  "| input | answer | phase | n | reads e_aniso ≈ 0 | mean e_aniso read |", "|---|---|---|---|---|---|"]
        lines += [f"| {r['input']} | {r['answer']} | {r['phase']} | {r['n']} | {r['iso_reads_zero']:.2f} | "
                  f"{r['mae_e_aniso']:.3f} |" for r in pooled]
        lines.append("")
    lines += ["## Limitations", "", card.get("limitations", ""), ""]
    path.write_text("\n".join(lines))


if __name__ == "__main__":
    main()
