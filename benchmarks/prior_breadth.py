"""Does a broader prior over preparations make the static library honest on histories it never drew?

The shipped prior prepares a varied tissue by self-propelled cells or, for a third, by thermal
noise (T 0.0005-0.01), for 0.5-2 times the scene's preparation. Held-out tissues with other
histories (``benchmarks/heldout_tissues.py``, set ``histories``: junction-tension pulses,
hotter noise, barely any preparation) are read with intervals that cover ``p0`` in 67 % only.
This builds the static library's design again with a broader prior (:data:`BROAD`): a quarter
of the varied tissues prepared by junction-tension pulses (``prep = "tension"``: a
``sim.TensionFluctuations`` of s.d. 0.1-0.6 and correlation time 0.5-4 in place of the
crawling), noise up to T = 0.03, preparations from 0.15 to 2 times the scene's length. Read
side by side with the shipped library (``benchmarks/bench_real_tissue.py static <csv>``), it
must keep the homogeneous and heterogeneous figures and improve coverage on ``histories`` (now
partly inside the prior) *and* on ``deformed``, histories neither prior draws (sheared and
sheared back, or quenched from a softer tissue).

Run::

    python benchmarks/prior_breadth.py --out /tmp/broad      # builds /tmp/broad/static.csv (~16 min)
    python benchmarks/bench_real_tissue.py static /tmp/broad/static.csv --tags static,static_broad
    python benchmarks/heldout_by_prep.py benchmarks/results/realtissue/answers_static.csv \
        benchmarks/results/realtissue/answers_static_broad.csv
    python benchmarks/prior_breadth.py --report              # writes results/realtissue/prior_breadth.md
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from cvtinfer.calibration import nuisance
from cvtinfer.calibration.nuisance import Choice, LogUniform

ROOT = Path(__file__).resolve().parents[1]

#: The shipped prior with broader preparations (everything else as shipped).
BROAD = dataclasses.replace(nuisance.DEFAULT_PRIOR, tissue={
    **nuisance.DEFAULT_PRIOR.tissue,
    "prep": Choice(("motility", "noise", "tension"), (2, 1, 1)),
    "prep_temperature": LogUniform(0.0005, 0.03),
    "prep_tension": LogUniform(0.1, 0.6),
    "prep_tension_tau": LogUniform(0.5, 4.0),
    "prep_scale": LogUniform(0.15, 2.0),
})


HELD = ROOT / "benchmarks" / "results" / "realtissue"
_COLS = ("flagged", "mae_e_solid", "mae_p0eff_fluid", "phase_acc", "cover_e", "cover_p0", "cover_p0_eff")


def report() -> str:
    """The shipped and the broad-prior library side by side on every held-out set (Markdown)."""
    import pandas as pd

    a, b = (pd.read_csv(HELD / f"summary_{t}.csv") for t in ("static", "static_broad"))
    a, b = (x[x["stratum"] == "all"].set_index(["set", "input"]) for x in (a, b))
    lines = ["# A broader prior over preparations, side by side with the shipped one", "",
             "`python benchmarks/prior_breadth.py` (see its docstring for the four commands). Both libraries have "
             "the static design (2048 tissues, p0 3.7-5.4, e 0-0.5, seed 21); *broad* adds junction-tension-pulse "
             "preparations (a quarter of the varied tissues), noise up to T = 0.03 and preparations 0.15-2x the "
             "scene's. `histories` is then partly inside the broad prior; `deformed` is inside neither. "
             "Each cell: shipped → broad.", "",
             "| set | input | n | " + " | ".join(_COLS) + " |", "|---|---|---|" + "---|" * len(_COLS)]
    for key in a.index:
        if key not in b.index:
            continue
        cells = []
        for c in _COLS:
            x, y = a.loc[key, c], b.loc[key, c]
            cells.append("–" if pd.isna(x) else f"{x:.3f} → {y:.3f}")
        lines.append(f"| {key[0]} | {key[1]} | {int(a.loc[key, 'n'])} | " + " | ".join(cells) + " |")
    h, hb = a.loc[("homogeneous", "raw")], b.loc[("homogeneous", "raw")]
    lines += ["", f"Homogeneous raw fluids: MAE(p0_eff) {h['mae_p0eff_fluid']:.3f} → {hb['mae_p0eff_fluid']:.3f} "
              f"(issue 11 allows ≤ 0.03 and no more than 10 % worse). Coverage of e on histories "
              f"{a.loc[('histories', 'raw'), 'cover_e']:.2f} → {b.loc[('histories', 'raw'), 'cover_e']:.2f} (raw), of p0 "
              f"{a.loc[('histories', 'raw'), 'cover_p0']:.2f} → {b.loc[('histories', 'raw'), 'cover_p0']:.2f}; on the "
              f"deformed set e {a.loc[('deformed', 'raw'), 'cover_e']:.2f} → {b.loc[('deformed', 'raw'), 'cover_e']:.2f}, "
              f"p0 {a.loc[('deformed', 'raw'), 'cover_p0']:.2f} → {b.loc[('deformed', 'raw'), 'cover_p0']:.2f}."]
    by = [HELD / f"answers_{t}_by_prep.csv" for t in ("static", "static_broad")]
    if all(p.exists() for p in by):
        pa, pb = (pd.read_csv(p).set_index(["set", "input", "prep"]) for p in by)
        lines += ["", "Per preparation (`benchmarks/heldout_by_prep.py`), coverage of e / p0 / p0_eff, shipped → broad:", "",
                  "| set | input | prep | n | shipped | broad |", "|---|---|---|---|---|---|"]
        for key in pa.index:
            if key[0] in ("histories", "deformed") and key in pb.index:
                f = lambda r: f"{r['cover_e']:.2f} / {r['cover_p0']:.2f} / {r['cover_p0_eff']:.2f}"
                lines.append(f"| {key[0]} | {key[1]} | {key[2]} | {int(pa.loc[key, 'n'])} | {f(pa.loc[key])} | "
                             f"{f(pb.loc[key])} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", help="folder for static.csv and its card")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--report", action="store_true", help="only write results/realtissue/prior_breadth.md")
    args = ap.parse_args(argv)
    if args.report:
        md = report()
        (HELD / "prior_breadth.md").write_text(md)
        print(md)
        return 0
    if not args.out:
        ap.error("--out is needed to build")
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import build_libraries

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    nuisance.DEFAULT_PRIOR = BROAD  # build() reads the module's prior at call time
    card = build_libraries.build("static", workers=args.workers, models=out)
    print(f"{card['n_tissues']} tissues, {card['n_rows']} rows, {card['cpu_s'] / 60:.1f} CPU-min -> {out / 'static.csv'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
