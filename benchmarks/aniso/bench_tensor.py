"""End-to-end accuracy of the stretch tensor on held-out tissues, and what the isotropic library says of them.

Held-out tissues are simulated with seeds no library derives, at random ``(p0, e, e_aniso)`` (a
quarter exactly isotropic), stretched along the box axes and imaged turned by a random angle
θ (uniform 0-180°) with microscope settings (field of view included) drawn from the shipped
prior; each rendering is segmented and measured like a user's raw image and measured again from
its exact label image (answered by the library's labels model). Two sets:

``prior``
    tissue nuisance drawn from the shipped prior (a third in the paper's world; else start,
    motility, preparation length, cell-size and shape spread, junction-tension fluctuations), as
    the library's own tissues;
``paper``
    the paper's preparation (honeycomb start, fixed motility, uniform cells, no fluctuations);
``iso``
    as ``prior`` but every tissue isotropic (``e_aniso = 0``): enough of them to measure whether
    isotropic tissues read ``e_aniso ≈ 0`` within their interval in 90 % (a quarter of 120 is
    too few: ±6 %).

The tensor library (``--library``) answers each image from its geometry alone and, as the
control, with the stretch pinned by the reference area (the unstretched cell area of the
simulation, in pixels). The isotropic library (``--iso-library``, e.g. one built with
``--build-iso``) answers the same images: the share it flags (out of distribution or model
inadequate) and why. Prints the tables and writes, under ``benchmarks/results/aniso/``,
``heldout_<set>.csv`` (observables and truth), ``answers_<set>.csv``, ``table.csv``/``table.md``
(by phase, anisotropy and θ), ``isotropic.csv`` (every set's isotropic tissues together),
``iso_flags.csv`` and ``accuracy.png``.

Run::

    python benchmarks/aniso/bench_tensor.py --n 120 --iso-library models/static.csv
    python benchmarks/aniso/bench_tensor.py --n 120 --library /tmp/old/aniso_static.csv --out /tmp/before
"""

from __future__ import annotations

import argparse
import math
import os
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[2]
OUT = ROOT / "benchmarks" / "results" / "aniso"
HOLDOUT_SEED0 = 9_100_000_000   # library seeds are 62-bit hashes of their design; these are never derived
P0, E, E_ANISO, ISO_FRACTION = (3.6, 4.8), (0.0, 0.4), (0.0, 0.25), 0.25
SETS = ("prior", "paper", "iso")
#: Every held-out rendering is measured twice: the micrograph segmented, and its exact label image.
INPUTS = ("raw", "labels")


def _draw(kind: str, i: int) -> dict:
    from cvtinfer.calibration.nuisance import DEFAULT_PRIOR

    rng = np.random.default_rng([SETS.index(kind), i, 20261216])
    p0, e = rng.uniform(*P0), rng.uniform(*E)
    a = 0.0 if rng.random() < ISO_FRACTION or kind == "iso" else rng.uniform(*E_ANISO)
    # the prior's own mapping (a 'paper' world draw has no variability), its first view (field included)
    values = DEFAULT_PRIOR.values(rng.random(DEFAULT_PRIOR.n_dims))
    view = values.pop("views")[0]
    tissue = values if kind in ("prior", "iso") else {}
    return {"p0": float(p0), "e": float(e), "e_aniso": float(a), "rotation_deg": float(rng.uniform(0, 180)),
            "tissue": tissue, "view": view, "seed": HOLDOUT_SEED0 + 1000 * SETS.index(kind) + i,
            "render_seed": int(rng.integers(2**31))}


def one(args) -> list[dict]:
    """Simulate, turn, render and measure held-out tissue ``i`` of set ``kind`` (one row per input)."""
    kind, i = args
    import sim

    from cvtinfer.calibration.aniso import render_turned, tensor_truth, with_anisotropy
    from cvtinfer.calibration.nuisance import apply
    from cvtinfer.errors import CvtinferError
    from cvtinfer.front.measurement import measure_image
    from cvtinfer.geometry.network import Network

    d = _draw(kind, i)
    t0 = time.process_time()
    scene = apply(sim.scenes.aniso_static(p0=d["p0"], e=d["e"], seed=d["seed"]), d["tissue"])
    scene = with_anisotropy(scene, d["e_aniso"])
    truth = tensor_truth(scene)
    m = scene.meaning()
    row = {"set": kind, "i": i, "p0": d["p0"], "e": d["e"], "e_aniso": truth["e_aniso"], "e1": truth["e1"],
           "e2": truth["e2"], "theta_deg": (truth["theta_box_deg"] + d["rotation_deg"]) % 180.0,
           "rotation_deg": d["rotation_deg"], "p0_eff": m.p0_eff, "e_eff": m.e_eff,
           **{f"tissue_{k}": v for k, v in d["tissue"].items()}, **{f"render_{k}": v for k, v in d["view"].items()}}
    try:
        net = Network.from_tissue(sim.simulate(scene))
        r = render_turned(net, d["rotation_deg"], **d["view"], seed=d["render_seed"])
    except (CvtinferError, sim.SimulationError, ValueError) as exc:
        return [{**row, "input": kind_, "error": f"{type(exc).__name__}: {exc}"[:300]} for kind_ in INPUTS]
    out = []
    for kind_, image in (("raw", r.image), ("labels", r.labels)):
        try:
            obs = measure_image(image, kind=kind_).observables
        except (CvtinferError, ValueError) as exc:
            out.append({**row, "input": kind_, "error": f"{type(exc).__name__}: {exc}"[:300]})
            continue
        # the unstretched cell area (a0 = 1) in pixels: the reference a control would give
        out.append({**row, "input": kind_, "scale_px": r.scale, "reference_area_px": r.scale ** 2 * scene.a0, **obs,
                    "cpu_s": time.process_time() - t0})
    return out


def heldout(kind: str, n: int, workers: int, out: Path) -> pd.DataFrame:
    """The held-out observables of set ``kind`` (cached in ``out/heldout_<kind>.csv``)."""
    path = out / f"heldout_{kind}.csv"
    if path.exists():
        old = pd.read_csv(path)
        if "input" in old and old["i"].nunique() >= n:
            return old[old["i"] < n].reset_index(drop=True)
    with ProcessPoolExecutor(workers) as pool:
        rows = [r for rs in pool.map(one, [(kind, i) for i in range(n)]) for r in rs]
    df = pd.DataFrame(rows)
    out.mkdir(parents=True, exist_ok=True)
    df.to_csv(path, index=False)
    return df


def _flat(ans: dict, prefix: str) -> dict:
    out = {}
    for k, v in ans.items():
        if isinstance(v, dict) and "value" in v:
            for part in ("value", "low", "high"):
                out[f"{prefix}{k}_{part}"] = v[part]
        elif k in ("phase", "p_solid", "in_distribution", "confident", "why_out_of_distribution", "model_input"):
            out[f"{prefix}{k}"] = v
    out[f"{prefix}adequacy_ok"] = ans["adequacy"]["ok"]
    out[f"{prefix}verdict"] = ans["adequacy"]["verdict"]
    ident = ans.get("identifiable", {})
    for k in ("theta_deg", "anisotropic", "e", "e1", "e2", "e_aniso"):
        if k in ident:
            out[f"{prefix}ident_{k}"] = ident[k]
    return out


def answers(lib, iso, df: pd.DataFrame) -> pd.DataFrame:
    rows = []
    for _, r in df.iterrows():
        if isinstance(r.get("error"), str):
            continue
        obs = r.to_dict()
        kind = r["input"]
        row = {"set": r["set"], "i": r["i"], "input": kind}
        row.update(_flat(lib.infer(obs, input_kind=kind), "geo_"))
        row.update(_flat(lib.infer(obs, reference_area=r["reference_area_px"], pixel_size=1.0, input_kind=kind), "ref_"))
        if iso is not None:
            row.update(_flat(iso.infer(obs, input_kind=kind), "iso_"))
        rows.append(row)
    return pd.DataFrame(rows)


def _theta_err(pred, true):
    return np.abs((np.asarray(pred) - np.asarray(true) + 90.0) % 180.0 - 90.0)


def _covers(lo, hi, y):
    return (np.asarray(y) >= np.asarray(lo) - 1e-9) & (np.asarray(y) <= np.asarray(hi) + 1e-9)


def summarize(df: pd.DataFrame, ans: pd.DataFrame, prefix: str) -> pd.DataFrame:
    """The table by phase, anisotropy and θ for one way of answering (``geo_`` or ``ref_``)."""
    d = df.merge(ans, on=["set", "i", "input"])
    solid = d["p0_eff"] < 3.81
    aniso = d["e_aniso"]
    bins = {"iso (e_aniso = 0)": aniso == 0, "0 < e_aniso < 0.1": (aniso > 0) & (aniso < 0.1),
            "e_aniso >= 0.1": aniso >= 0.1}
    rows = []
    groups = [("all", "all", np.ones(len(d), bool))]
    for ph, pm in (("solid", solid), ("fluid", ~solid)):
        groups.append((ph, "all", pm.to_numpy()))
        for bn, bm in bins.items():
            groups.append((ph, bn, (pm & bm).to_numpy()))
        for lo in (0, 45, 90, 135):
            tm = (d["theta_deg"] >= lo) & (d["theta_deg"] < lo + 45) & (aniso >= 0.1)
            groups.append((ph, f"e_aniso >= 0.1, θ {lo}-{lo + 45}°", (pm & tm).to_numpy()))
    for ph, part, m in groups:
        if not m.any():
            continue
        s = d[m]
        r = {"set": "+".join(sorted(set(s["set"]))), "phase": ph, "part": part, "n": int(m.sum())}
        for t in ("e1", "e2", "e_aniso", "e"):
            r[f"mae_{t}"] = float(np.mean(np.abs(s[f"{prefix}{t}_value"] - s[t])))
            r[f"cover_{t}"] = float(np.mean(_covers(s[f"{prefix}{t}_low"], s[f"{prefix}{t}_high"], s[t])))
        th = s["e_aniso"] >= 0.1
        if th.any():
            err = _theta_err(s[f"{prefix}theta_deg_value"][th], s["theta_deg"][th])
            half = (s[f"{prefix}theta_deg_high"] - s[f"{prefix}theta_deg_low"])[th] / 2
            r["mae_theta_deg"] = float(err.mean())
            r["theta_within_10"] = float(np.mean(err <= 10))
            r["cover_theta"] = float(np.mean(err <= half + 1e-9))
        iso = s["e_aniso"] == 0
        if iso.any():
            r["iso_reads_zero"] = float(np.mean(s[f"{prefix}e_aniso_low"][iso] <= 1e-9 + 0.0))
        if th.any():  # the anisotropy is detected: the e_aniso interval leaves 0
            r["aniso_detected"] = float(np.mean(s[f"{prefix}e_aniso_low"][th] > 1e-9))
        r["confident"] = float(np.mean(s[f"{prefix}confident"].astype(bool)))
        rows.append(r)
    return pd.DataFrame(rows)


def isotropic_pooled(df: pd.DataFrame, ans: pd.DataFrame) -> pd.DataFrame:
    """Every set's isotropic tissues together, by input, answer and phase: how often the
    ``e_aniso`` interval reaches 0 (``iso_reads_zero``; the rest are false alarms of anisotropy)."""
    d = df.merge(ans, on=["set", "i", "input"])
    d = d[d["e_aniso"] == 0]
    rows = []
    for inp in INPUTS:
        for prefix, how in (("geo_", "geometry"), ("ref_", "reference area")):
            for ph, m in (("all", np.ones(len(d), bool)), ("solid", (d.p0_eff < 3.81).to_numpy()),
                          ("fluid", (d.p0_eff >= 3.81).to_numpy())):
                s = d[m & (d.input == inp).to_numpy()]
                if not len(s):
                    continue
                rows.append({"input": inp, "answer": how, "phase": ph, "n": len(s),
                             "iso_reads_zero": float(np.mean(s[f"{prefix}e_aniso_low"] <= 1e-9)),
                             "mae_e_aniso": float(np.mean(np.abs(s[f"{prefix}e_aniso_value"]))),
                             "confident": float(np.mean(s[f"{prefix}confident"].astype(bool)))})
    return pd.DataFrame(rows)


def iso_flags(df: pd.DataFrame, ans: pd.DataFrame) -> pd.DataFrame:
    """How often the isotropic library flags an image (out of distribution or model inadequate), by anisotropy."""
    if "iso_confident" not in ans:
        return pd.DataFrame()
    d = df.merge(ans, on=["set", "i", "input"])
    rows = []
    for name, m in (("e_aniso = 0", d.e_aniso == 0), ("0 < e_aniso < 0.1", (d.e_aniso > 0) & (d.e_aniso < 0.1)),
                    ("0.1 <= e_aniso < 0.15", (d.e_aniso >= 0.1) & (d.e_aniso < 0.15)),
                    ("e_aniso >= 0.15", d.e_aniso >= 0.15)):
        for ph, pm in (("solid", d.p0_eff < 3.81), ("fluid", d.p0_eff >= 3.81)):
            s = d[m & pm]
            if not len(s):
                continue
            reasons = s.loc[~s.iso_confident.astype(bool), "iso_verdict"].fillna("")
            elong = reasons.str.contains("elong").mean() if len(reasons) else float("nan")
            rows.append({"anisotropy": name, "phase": ph, "n": len(s),
                         "flagged": float(np.mean(~s.iso_confident.astype(bool))),
                         "out_of_distribution": float(np.mean(~s.iso_in_distribution.astype(bool))),
                         "flag_reason_names_elongation": float(elong),
                         "iso_mae_e": float(np.mean(np.abs(s.iso_e_value - s.e)))})
    return pd.DataFrame(rows)


def plot(df: pd.DataFrame, ans: pd.DataFrame, path: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    d = df.merge(ans, on=["set", "i", "input"])
    solid = d.p0_eff < 3.81
    fig = Figure(figsize=(13, 3.6), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots(1, 4)
    for j, (t, lab) in enumerate((("e1", "e1"), ("e2", "e2"), ("e_aniso", "e_aniso"))):
        for m, c, name in ((solid, "tab:blue", "solid"), (~solid, "tab:orange", "fluid")):
            ax[j].errorbar(d[t][m], d[f"geo_{t}_value"][m],
                           yerr=[d[f"geo_{t}_value"][m] - d[f"geo_{t}_low"][m], d[f"geo_{t}_high"][m] - d[f"geo_{t}_value"][m]],
                           fmt=".", color=c, alpha=0.5, ms=4, elinewidth=0.5, label=name)
        lo, hi = float(d[t].min()), float(d[t].max())
        ax[j].plot([lo, hi], [lo, hi], "k--", lw=0.8)
        ax[j].set_xlabel(f"true {lab}")
        ax[j].set_ylabel(f"inferred {lab} (90 %)")
        ax[j].legend(fontsize=7, frameon=False)
    err = _theta_err(d.geo_theta_deg_value, d.theta_deg)
    for m, c, name in ((solid, "tab:blue", "solid"), (~solid, "tab:orange", "fluid")):
        ax[3].scatter(d.e_aniso[m], err[m], s=8, color=c, alpha=0.6, label=name)
    ax[3].axhline(10, color="k", ls=":", lw=0.8)
    ax[3].set_xlabel("true e_aniso")
    ax[3].set_ylabel("|θ error| (deg)")
    ax[3].set_yscale("symlog", linthresh=1)
    ax[3].set_ylim(bottom=0)
    ax[3].legend(fontsize=7, frameon=False)
    fig.suptitle("stretch tensor, held-out rendered images turned at random (geometry only)", fontsize=9)
    fig.savefig(path, dpi=110)


def build_iso(path: Path, n: int, workers: int) -> None:
    """A small isotropic library over the same prior and ranges (the lead's calibrate + finalize)."""
    from cvtinfer.calibration.build import calibrate
    from cvtinfer.calibration.design import sobol_design
    from cvtinfer.calibration.nuisance import DEFAULT_PRIOR
    from cvtinfer.inference.library import Library

    design = sobol_design(n, p0=P0, e=E, prior=DEFAULT_PRIOR, seed=3)
    calibrate("static", path, design=design, design_info={"kind": "sobol", "prior": DEFAULT_PRIOR.describe()},
              workers=workers)
    lib = Library.read(path)
    lib.finalize_card(method="gbr", k=10)
    lib.save(path)


def _md(t: pd.DataFrame) -> str:
    cols = list(t.columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for _, r in t.iterrows():
        lines.append("| " + " | ".join(f"{v:.3f}" if isinstance(v, float) and math.isfinite(v) else
                                       ("–" if isinstance(v, float) else str(v)) for v in r) + " |")
    return "\n".join(lines)


def main(argv=None) -> None:
    from cvtinfer.inference.library import Library

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--library", default=str(ROOT / "models" / "aniso_static.csv"))
    ap.add_argument("--iso-library", default=str(ROOT / "models" / "static.csv"))
    ap.add_argument("--build-iso", action="store_true", help="build the isotropic library first")
    ap.add_argument("--iso-n", type=int, default=256)
    ap.add_argument("--n", type=int, default=120)
    ap.add_argument("--sets", default=",".join(SETS))
    ap.add_argument("--out", default=str(OUT),
                    help="where the answers, tables and plot go (the held-out observables stay in "
                         "benchmarks/results/aniso/: every library is read on the same images)")
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.build_iso:
        build_iso(Path(args.iso_library), args.iso_n, args.workers)
    lib = Library.read(args.library)
    iso = Library.read(args.iso_library) if Path(args.iso_library).exists() else None
    frames, answer_frames = [], []
    for kind in args.sets.split(","):
        t0 = time.time()
        df = heldout(kind, args.n, args.workers, OUT)
        ans = answers(lib, iso, df)
        ans.to_csv(out / f"answers_{kind}.csv", index=False)
        bad = int(df["error"].notna().sum()) if "error" in df else 0
        print(f"{kind}: {df['i'].nunique()} tissues, {bad} of {len(df)} images not measurable, "
              f"{time.time() - t0:.0f} s", flush=True)
        frames.append(df)
        answer_frames.append(ans)
    df, ans = pd.concat(frames, ignore_index=True), pd.concat(answer_frames, ignore_index=True)
    tables = []
    sets = args.sets.split(",")
    mixed = [k for k in ("prior", "paper") if k in sets]  # the sets with anisotropic tissues, together
    for kind in sets + (["+".join(mixed)] if len(mixed) > 1 else []):
        for inp in INPUTS:
            for prefix, how in (("geo_", "geometry"), ("ref_", "reference area")):
                members = kind.split("+")
                m_df, m_ans = df.set.isin(members) & (df.input == inp), ans.set.isin(members) & (ans.input == inp)
                if not m_ans.any():
                    continue
                t = summarize(df[m_df], ans[m_ans], prefix)
                t.insert(1, "input", inp)
                t.insert(2, "answer", how)
                tables.append(t)
    table = pd.concat(tables, ignore_index=True)
    table.to_csv(out / "table.csv", index=False)
    pooled = isotropic_pooled(df, ans)
    pooled.to_csv(out / "isotropic.csv", index=False)
    flags = pd.concat([iso_flags(df[df.input == inp], ans[ans.input == inp]).assign(input=inp) for inp in INPUTS],
                      ignore_index=True)
    flags.to_csv(out / "iso_flags.csv", index=False)
    text = ["# Stretch tensor on held-out images (`benchmarks/aniso/bench_tensor.py`)", "",
            f"Library `{Path(args.library).name}` ({lib.card.get('n_tissues')} tissues); isotropic library "
            f"`{Path(args.iso_library).name}` ({iso.card.get('n_tissues') if iso else '–'} tissues). Each held-out "
            "rendering is read as the raw micrograph (`raw`) and as its exact label image (`labels`).", "",
            _md(table), "", "## Isotropic tissues of every set together", "",
            "`iso_reads_zero`: the `e_aniso` interval reaches 0 (target ≥ 90 %); `mae_e_aniso` is the mean "
            "point estimate, the bias of a magnitude at its boundary.", "", _md(pooled), "",
            "## The isotropic library on the same images", "", _md(flags) if len(flags) else "(none)", ""]
    (out / "table.md").write_text("\n".join(text))
    first = (df.set == df.set.iloc[0]) & (df.input == "raw")
    plot(df[first], ans[(ans.set == df.set.iloc[0]) & (ans.input == "raw")], out / "accuracy.png")
    with pd.option_context("display.width", 250, "display.max_columns", 40):
        print(table.round(3).to_string(index=False))
        print(pooled.round(3).to_string(index=False))
        print(flags.round(3).to_string(index=False))


if __name__ == "__main__":
    main()
