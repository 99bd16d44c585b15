"""Two builds of the stretch-tensor library on the same held-out images, side by side.

``bench_tensor.py`` answers its cached held-out images with one library; run it a second time
with ``--library`` another build and ``--out`` another folder holding copies of the same
``heldout_*.csv``. This reads both builds' answers (the images from the second folder) and writes
the summary ``docs/anisotropy.md`` quotes:
the solid tissues of ``prior`` + ``paper`` (MAE and 90 % coverage of e1, e2, e_aniso; θ for
``e_aniso >= 0.1``), every set's isotropic tissues (how often the ``e_aniso`` interval reaches 0),
and the anisotropic fluids (θ within 10°, anisotropy detected)::

    mkdir -p /tmp/prev && cp benchmarks/results/aniso/heldout_*.csv /tmp/prev/
    python benchmarks/aniso/bench_tensor.py --library /tmp/old/aniso_static.csv --iso-library none --out /tmp/prev
    python benchmarks/aniso/compare_builds.py /tmp/prev benchmarks/results/aniso --out benchmarks/results/aniso/compare_builds.md

The previous build's answers are kept in ``benchmarks/results/aniso/previous_build/``, so the
committed table recomputes with that folder as the first argument.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_tensor as B  # noqa: E402


def _load(folder: Path, images: Path, sets) -> tuple[pd.DataFrame, pd.DataFrame]:
    return (pd.concat([pd.read_csv(images / f"heldout_{s}.csv") for s in sets]),
            pd.concat([pd.read_csv(folder / f"answers_{s}.csv") for s in sets]))


def rows(folder: Path, images: Path) -> dict:
    """The summary figures of one build's answers in ``folder`` to the held-out images in ``images``."""
    out = {}
    df, ans = _load(folder, images, ("prior", "paper"))
    dfi, ansi = _load(folder, images, ("prior", "paper", "iso"))
    for inp in B.INPUTS:
        for prefix, how in (("geo_", "geometry"), ("ref_", "reference area")):
            t = B.summarize(df[df.input == inp], ans[ans.input == inp], prefix)
            s = t[(t.phase == "solid") & (t.part == "all")].iloc[0]
            a = t[(t.phase == "solid") & (t.part == "e_aniso >= 0.1")].iloc[0]
            out[("solid", inp, how)] = {"n": int(s.n), "e1": s.mae_e1, "e2": s.mae_e2, "e_aniso": s.mae_e_aniso,
                                        "e": s.mae_e, "theta10": a.theta_within_10, "theta_mae": a.mae_theta_deg,
                                        "theta_cover": a.cover_theta, "n_aniso": int(a.n),
                                        "cover": (s.cover_e1, s.cover_e2, s.cover_e_aniso)}
        t = B.summarize(dfi[dfi.input == inp], ansi[ansi.input == inp], "geo_")
        f = t[(t.phase == "fluid") & (t.part == "e_aniso >= 0.1")].iloc[0]
        out[("fluid", inp)] = {"n": int(f.n), "theta10": f.theta_within_10, "detected": f.aniso_detected}
    df3, ans3 = _load(folder, images, ("iso",))
    d3 = df3.merge(ans3, on=["set", "i", "input"])
    for inp in B.INPUTS:  # the isotropic solids of the iso set: this build's e against the isotropic library's
        s = d3[(d3.input == inp) & (d3.p0_eff < 3.81)]
        out[("iso_e", inp)] = {"n": len(s), "tensor": float(np.mean(np.abs(s.geo_e_value - s.e))),
                               "isotropic": (float(np.mean(np.abs(s.iso_e_value - s.e))) if "iso_e_value" in s
                                             else float("nan"))}
    iso = B.isotropic_pooled(dfi, ansi)
    for inp in B.INPUTS:
        g = iso[(iso.input == inp) & (iso.answer == "geometry")].set_index("phase")
        out[("iso", inp)] = {ph: (int(g.loc[ph, "n"]), g.loc[ph, "iso_reads_zero"], g.loc[ph, "confident"])
                             for ph in ("all", "solid", "fluid")}
    return out


def markdown(a: dict, b: dict, names=("previous", "rebuilt")) -> str:
    arrow = lambda x, y, nd=3: f"{x:.{nd}f} → {y:.{nd}f}"
    lines = [f"# `aniso_static`: {names[0]} → {names[1]} build, on the same held-out images", "",
             "`python benchmarks/aniso/compare_builds.py` (see its docstring).", "",
             "| solid tissues of prior + paper | n | MAE e1 | MAE e2 | MAE e_aniso | MAE e | θ within 10° / θ covered "
             "(e_aniso ≥ 0.1) | cover e1 / e2 / e_aniso |", "|---|---|---|---|---|---|---|---|"]
    for key in a:
        if key[0] != "solid":
            continue
        x, y = a[key], b[key]
        cov = lambda c: " / ".join(f"{v:.2f}" for v in c)
        lines.append(f"| {key[1]}, {key[2]} | {x['n']} | {arrow(x['e1'], y['e1'])} | {arrow(x['e2'], y['e2'])} | "
                     f"{arrow(x['e_aniso'], y['e_aniso'])} | {arrow(x['e'], y['e'])} | "
                     f"{x['theta10']:.0%} / {x['theta_cover']:.0%} → {y['theta10']:.0%} / {y['theta_cover']:.0%} "
                     f"({y['n_aniso']}) | {cov(x['cover'])} → {cov(y['cover'])} |")
    lines += ["", "| isotropic tissues of all three sets (geometry) | n | read e_aniso ≈ 0 | solid / fluid | confident |",
              "|---|---|---|---|---|"]
    for inp in B.INPUTS:
        x, y = a[("iso", inp)], b[("iso", inp)]
        lines.append(f"| {inp} | {x['all'][0]} | {x['all'][1]:.0%} → {y['all'][1]:.0%} | "
                     f"{x['solid'][1]:.0%} / {x['fluid'][1]:.0%} → {y['solid'][1]:.0%} / {y['fluid'][1]:.0%} | "
                     f"{x['all'][2]:.0%} → {y['all'][2]:.0%} |")
    lines += ["", "| fluids with e_aniso ≥ 0.1 (all sets, geometry) | n | θ within 10° | anisotropy detected |",
              "|---|---|---|---|"]
    for inp in B.INPUTS:
        x, y = a[("fluid", inp)], b[("fluid", inp)]
        lines.append(f"| {inp} | {x['n']} | {x['theta10']:.0%} → {y['theta10']:.0%} | "
                     f"{x['detected']:.0%} → {y['detected']:.0%} |")
    lines += ["", "| isotropic solids of the iso set, MAE(e) | n | this library | the isotropic library |",
              "|---|---|---|---|"]
    for inp in B.INPUTS:
        x, y = a[("iso_e", inp)], b[("iso_e", inp)]
        iso = lambda r: "–" if r["isotropic"] != r["isotropic"] else f"{r['isotropic']:.3f}"
        lines.append(f"| {inp} | {y['n']} | {x['tensor']:.3f} → {y['tensor']:.3f} | {iso(x)} → {iso(y)} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("before", type=Path)
    ap.add_argument("after", type=Path)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    md = markdown(rows(args.before, args.after), rows(args.after, args.after))
    if args.out:
        args.out.write_text(md)
    print(md)
    return 0


if __name__ == "__main__":
    np.seterr(all="ignore")
    raise SystemExit(main())
