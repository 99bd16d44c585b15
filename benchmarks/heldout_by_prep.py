"""Held-out answers by preparation: errors and 90 % coverage per set, input and preparation.

    python benchmarks/heldout_by_prep.py benchmarks/results/realtissue/answers_static.csv \
        benchmarks/results/realtissue/answers_static_prev.csv

Reads the answers ``benchmarks/bench_real_tissue.py`` wrote (one row per held-out tissue and
input) and prints, for the heterogeneous, histories and deformed sets, per preparation and overall: n, the
share not backed, MAE of e in tissues rigid by their true G, of p0_eff in floppy ones, and the
coverage of e, p0 and p0_eff (and of p0 among the rigid tissues). Writes ``<answers>_by_prep.csv``
beside each input.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pandas as pd

from cvtinfer.inference.model import G_SOLID
from cvtinfer.inference.validation import coverage

SETS = ("heterogeneous", "histories", "deformed")


def _cover(d: pd.DataFrame, t: str) -> float:
    return coverage(d[t], d[f"{t}_low"], d[f"{t}_high"], target=t)


def by_prep(ans: pd.DataFrame) -> pd.DataFrame:
    """The per-preparation table of one library's answers."""
    a = ans[ans["set"].isin(SETS) & ans["measured"].astype(bool)]
    rows = []
    for keys, d in [*a.groupby(["set", "input", "prep"]), *((k + ("all",), g) for k, g in a.groupby(["set", "input"]))]:
        rigid, floppy = d["shear_modulus"] >= G_SOLID, d["shear_modulus"] < G_SOLID
        rows.append({"set": keys[0], "input": keys[1], "prep": keys[2], "n": len(d),
                     "flagged": float((~d["confident"].astype(bool)).mean()),
                     "mae_e_rigid": float((d["e_pred"] - d["e"])[rigid].abs().mean()),
                     "mae_p0eff_floppy": float((d["p0_eff_pred"] - d["p0_eff"])[floppy].abs().mean()),
                     "cover_e": _cover(d, "e"), "cover_p0": _cover(d, "p0"), "cover_p0_eff": _cover(d, "p0_eff"),
                     "cover_p0_rigid": _cover(d[rigid], "p0")})
    return pd.DataFrame(rows)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("answers", nargs="+", type=Path)
    pd.set_option("display.width", 200)
    for path in ap.parse_args(argv).answers:
        t = by_prep(pd.read_csv(path))
        t.to_csv(path.with_name(path.stem + "_by_prep.csv"), index=False)
        print(f"\n== {path}")
        print(t.round(3).to_string(index=False))


if __name__ == "__main__":
    main()
