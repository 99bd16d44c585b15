"""How a library does on tissues it was not built from (issue 11's targets), side by side.

For each library given (a shipped name or a CSV) and each held-out set of
``benchmarks/heldout_tissues.py``, every tissue's observables are inferred as a user's image
would be, and the table printed and written to ``benchmarks/results/realtissue/``:

* in-model sets (``homogeneous``, ``heterogeneous``, ``histories``, ``deformed``): MAE of e in the solid and of p0_eff in the
  fluid (solid/fluid by the true p0_eff), phase accuracy, 90 % interval coverage per stratum
  (phase x start x variability x blur x preparation), and the fraction the adequacy test flags (should be
  <= 5 %). The phase is scored against the library's own definition (``phase_acc``; rigid by the
  true shear modulus where the library measured G: ``heldout_tissues.py --rigidity`` adds it) and
  against both definitions side by side (``phase_acc_p0_eff``, ``phase_acc_rigid``), and the MAEs
  also with solid/fluid by the true rigidity (``mae_e_rigid``, ``mae_p0eff_floppy``);
* out-of-model sets (``mixed_types``, ``anisotropic``, ``noise``): the fraction flagged (the
  answer is not confident; should be >= 90 %).

Every figure is given per input: the raw micrograph, and its exact label image (answered by the
library's labels model where it has one).

Run: ``python benchmarks/bench_real_tissue.py static /tmp/other/static.csv --tags static,other``
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
import pandas as pd

from cvtinfer.inference.model import G_SOLID, P_RIGIDITY

OUT = Path(__file__).resolve().parent / "results" / "realtissue"
IN_MODEL = ("homogeneous", "heterogeneous", "histories", "deformed")
OUT_OF_MODEL = ("mixed_types", "anisotropic", "noise")


def load_library(name: str):
    from cvtinfer.inference.library import Library

    return Library.load(name)


def answers(lib, held: pd.DataFrame) -> pd.DataFrame:
    """One row per held-out tissue: truth, the answer's values, intervals and flags."""
    rows = []
    if "input" not in held:
        held = held.assign(input="raw")
    for r in held.to_dict("records"):
        if isinstance(r.get("error"), str):
            rows.append({**{k: r.get(k) for k in ("set", "i", "input", "p0", "e", "p0_eff", "shear_modulus")},
                         "measured": False, "confident": False})
            continue
        a = lib.infer(r, input_kind=r["input"])
        plausible = bool(r.get("plausible", True))  # as analyze does: an implausible segmentation is not backed
        out = {k: r.get(k) for k in ("set", "i", "input", "p0", "e", "p0_eff", "shear_modulus", "sigma_area",
                                       "sigma_p0", "start", "prep", "render_blur_px", "render_cell_diameter_px",
                                       "render_field")}
        out.update(measured=True, confident=a["confident"] and plausible, plausible=plausible,
                   in_distribution=a["in_distribution"],
                   adequate=a["adequacy"]["ok"], verdict=a["adequacy"]["verdict"], p_solid=a["p_solid"],
                   phase_by="p0_eff" if a.get("phase_definition", "p0_eff").startswith("p0_eff") else "rigidity")
        for t in ("e", "p0", "p0_eff", "sigma_area", "sigma_p0"):
            if t in a:
                band = a[t].get("model_interval", [a[t]["low"], a[t]["high"]])
                out.update({f"{t}_pred": a[t]["value"], f"{t}_low": a[t]["low"], f"{t}_high": a[t]["high"],
                            f"{t}_mlow": band[0], f"{t}_mhigh": band[1]})
        rows.append(out)
    return pd.DataFrame(rows)


def _cover(df, t, model=False):
    from cvtinfer.inference.validation import coverage

    lo, hi = (f"{t}_mlow", f"{t}_mhigh") if model else (f"{t}_low", f"{t}_high")
    return coverage(df[t], df[lo], df[hi], target=t) if lo in df else math.nan


def summary(ans: pd.DataFrame) -> pd.DataFrame:
    """Per set (and per stratum of the in-model sets) the issue's figures."""
    out = []
    for (s, kind), df in ans.groupby(["set", "input"], sort=False):
        m = df[df["measured"]]
        rec = {"set": s, "input": kind, "stratum": "all", "n": len(df), "measured": len(m),
               "flagged": float((~df["confident"].astype(bool)).mean())}
        if s in IN_MODEL and len(m):
            solid = m["p0_eff"] < P_RIGIDITY
            said_solid = m["p_solid"] >= 0.5
            g = m["shear_modulus"] if "shear_modulus" in m else pd.Series(np.nan, index=m.index)
            acc_p = float((said_solid == solid).mean())
            acc_g = float((said_solid == (g >= G_SOLID))[g.notna()].mean()) if g.notna().any() else math.nan
            by = m["phase_by"].iloc[0]
            rec.update(
                mae_e_solid=float((m.loc[solid, "e_pred"] - m.loc[solid, "e"]).abs().mean()),
                mae_p0eff_fluid=float((m.loc[~solid, "p0_eff_pred"] - m.loc[~solid, "p0_eff"]).abs().mean()),
                phase_by=by, phase_acc=acc_g if by == "rigidity" else acc_p, phase_acc_p0_eff=acc_p,
                phase_acc_rigid=acc_g,
                # the same errors with solid/fluid by the true rigidity (tissues with a measured G)
                mae_e_rigid=float((m.loc[g >= G_SOLID, "e_pred"] - m.loc[g >= G_SOLID, "e"]).abs().mean()),
                mae_p0eff_floppy=float((m.loc[g < G_SOLID, "p0_eff_pred"] - m.loc[g < G_SOLID, "p0_eff"]).abs().mean()),
                cover_e=_cover(m, "e"), cover_p0=_cover(m, "p0"), cover_p0_eff=_cover(m, "p0_eff"),
                model_cover_e=_cover(m, "e", True), model_cover_p0_eff=_cover(m, "p0_eff", True),
            )
            if "sigma_area_pred" in m and m["sigma_area"].notna().any():
                rec["mae_sigma_area"] = float((m["sigma_area_pred"] - m["sigma_area"]).abs().mean())
        out.append(rec)
        if s in IN_MODEL and len(m):
            strata = pd.DataFrame({"phase": np.where(m["p0_eff"] < P_RIGIDITY, "solid", "fluid"),
                                   "start": m.get("start", "honeycomb"),
                                   "variability": np.where(m.get("sigma_area", 0).fillna(0) > 0.01, "hetero", "homo"),
                                   "blur": np.where(m["render_blur_px"] > 1.6, "blur>1.6", "blur<=1.6"),
                                   "prep": m["prep"].fillna("motility") if "prep" in m else "motility"}, index=m.index)
            for key, g in m.groupby([strata[c] for c in strata.columns]):
                out.append({"set": s, "input": kind, "stratum": " ".join(key), "n": len(g), "measured": len(g),
                            "flagged": float((~g["confident"].astype(bool)).mean()),
                            "cover_e": _cover(g, "e"), "cover_p0": _cover(g, "p0"), "cover_p0_eff": _cover(g, "p0_eff"),
                            "model_cover_e": _cover(g, "e", True), "model_cover_p0_eff": _cover(g, "p0_eff", True)})
    return pd.DataFrame(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("libraries", nargs="+")
    ap.add_argument("--sets", default=",".join(IN_MODEL + OUT_OF_MODEL))
    ap.add_argument("--tags", default=None,
                    help="comma-separated names of the output files, one per library (default: each CSV's stem)")
    args = ap.parse_args(argv)
    tags = args.tags.split(",") if args.tags else [Path(n).stem for n in args.libraries]
    if len(tags) != len(args.libraries):
        ap.error("--tags needs one name per library")
    pd.set_option("display.width", 200)
    for name, tag in zip(args.libraries, tags):
        lib = load_library(name)
        frames = []
        for s in args.sets.split(","):
            path = OUT / f"heldout_{s}.csv"
            if not path.exists():
                print(f"missing {path}: run benchmarks/heldout_tissues.py first")
                continue
            frames.append(answers(lib, pd.read_csv(path)))
        ans = pd.concat(frames, ignore_index=True)
        ans.to_csv(OUT / f"answers_{tag}.csv", index=False)
        s = summary(ans)
        s.to_csv(OUT / f"summary_{tag}.csv", index=False)
        print(f"\n== library {name}")
        print(s.round(3).to_string(index=False))


if __name__ == "__main__":
    main()
