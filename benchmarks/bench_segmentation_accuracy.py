"""Accuracy of the image front end against exactly known networks.

    python benchmarks/bench_segmentation_accuracy.py [--quick] [--out benchmarks/results/segmentation]

Simulated vertex-model tissues (``sim``, static scene) and Voronoi tilings (Poisson and
Lloyd-relaxed, near a CVT) are rendered with :func:`cvtinfer.front.render.render_network` over
cell diameters 10-40 px, SNR 2-20 and blur 0.5-2 px, then analysed by the front end
(``segment`` + ``network_from_labels`` + ``measure``, what :func:`cvtinfer.analyze` runs) in
every front-end variant side by side on the same images:

* ``lines``  -- edges fitted by lines through the whole edge (the front end before the
  curvature-aware fits; bit-identical to it);
* ``curves`` -- ``network_from_labels`` defaults: parabola tangents where an edge bends;
* ``image``  -- raw images only: ``curves`` then :func:`cvtinfer.front.vertices.refine_vertices`
  on the micrograph (what ``analyze`` runs once the lead wires it in),

each as

* ``labels``   -- the exact label image (junction band 1.5 px),
* ``labels_min_edge0`` -- the same, with ``network_from_labels(min_edge=0)`` (no short-edge
  collapse), to show what the default threshold costs,
* ``labels_touching`` -- the labels grown over the junction band (EpiTools-style, every
  pixel in a cell),
* ``skeleton`` -- the one-pixel skeleton,
* ``raw``      -- the rendered micrograph (``--cell-diameter`` given, as a user would).

Each is compared with the exact network of the same window measured the same way (border
cells left out by the observables' own rule). Errors: ``d_mean_p``, ``d_var_p``, ``d_p6`` (absolute),
``rel_dcvt`` = (measured - true) / true Δ_CVT. Targets (issue 4): labels/skeleton
``|d_mean_p| <= 0.01``, ``|d_p6| <= 0.02``; raw with cells >= 20 px and SNR >= 5
``|d_mean_p| <= 0.02``, ``|d_p6| <= 0.04``, ``|rel_dcvt| <= 0.15``.

Writes ``accuracy.csv`` (one row per image and variant), ``summary.md`` (target tables per
variant, the before/after table, breakdown), ``accuracy_vs_diameter.png`` and
``accuracy_vs_blur.png`` (variant ``curves`` for labels/skeletons, ``image`` for raw).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "results" / "segmentation"
KEYS = ("n_cells", "mean_p", "var_p", "p6", "delta_cvt")


def tissues(quick: bool, *, resimulate: bool = False):
    """name -> periodic Network.

    The simulated tissues are cached under ``tissues/`` next to the results (they are the
    benchmark's fixed inputs: the front end is measured, not the simulator); ``--resimulate``
    makes them again with ``sim``.
    """
    from cvtinfer.geometry.network import Network, load_network
    from cvtinfer.front.render import voronoi_network

    out = {}
    specs = [("vm_p3.80_e0", 3.80, 0.0), ("vm_p4.10_e0", 4.10, 0.0), ("vm_p3.90_e0.2", 3.90, 0.2)]
    if quick:
        specs = specs[:1]
    cache = OUT / "tissues"
    for name, p0, e in specs:
        f = cache / f"{name}.npz"
        if f.is_file() and not resimulate:
            out[name] = load_network(f)
            continue
        import sim

        out[name] = Network.from_tissue(sim.simulate(sim.scenes.static(p0=p0, e=e, seed=7)))
        out[name].save(f)
    out["voronoi_poisson"] = voronoi_network(256, seed=7, lloyd=0)
    if not quick:
        out["voronoi_cvt"] = voronoi_network(256, seed=7, lloyd=60)
        out["voronoi_cvt15"] = voronoi_network(256, seed=11, lloyd=15)  # true Δ_CVT ~ 0.01, like a held-out CVT
    return out


VARIANTS = ("lines", "curves", "image")


def front_end(data, kind: str, *, diameter: float | None, min_edge: float | None = None) -> dict:
    """Observables of one image in every front-end variant (one segmentation, several networks)."""
    from cvtinfer.front.labels import network_from_labels
    from cvtinfer.front.segmentation import segment
    from cvtinfer.front.vertices import refine_vertices
    from cvtinfer.io.images import ImageInput
    from cvtinfer.observables.summary import measure

    img = ImageInput.from_array(data, kind=kind)
    labels, info = segment(img, cell_diameter=diameter if kind == "raw" else None, return_info=True)
    kw = {} if min_edge is None else {"min_edge": min_edge}
    out = {}
    for variant in VARIANTS:
        if variant == "image" and kind != "raw":
            continue
        net = network_from_labels(labels, vertex_exclusion=info.get("vertex_exclusion"), curvature=variant != "lines",
                                  **kw)
        if variant == "image":
            net = refine_vertices(net, img.data, line_sigma=info["ridge_sigma"])
        out[variant] = measure(net, extended=False)
    return out


def run_one(net, kind: str, *, diameter: float, snr: float, blur: float, seed: int) -> list[dict]:
    from cvtinfer.observables.summary import measure
    from cvtinfer.front.render import render_network

    t0 = time.perf_counter()
    r = render_network(net, cell_diameter_px=diameter, snr=snr, blur_px=blur, seed=seed)
    render_s = time.perf_counter() - t0
    truth = measure(r.network, extended=False)
    if kind == "labels_touching":  # EpiTools-style: every pixel belongs to a cell, no 0 band
        from skimage.segmentation import expand_labels

        data = expand_labels(r.labels, distance=3)
    else:
        data = {"raw": r.image, "labels": r.labels, "labels_min_edge0": r.labels, "skeleton": r.skeleton}[kind]
    base = {"kind": kind, "diameter_px": diameter, "snr": snr, "blur_px": blur, "image_h": r.image.shape[0],
            "image_w": r.image.shape[1], "render_seconds": render_s}
    base.update({f"true_{k}": truth[k] for k in KEYS})
    t0 = time.perf_counter()
    as_kind = {"labels_touching": "labels", "labels_min_edge0": "labels"}.get(kind, kind)
    try:
        results = front_end(data, as_kind, diameter=diameter, min_edge=0.0 if kind == "labels_min_edge0" else None)
        error = ""
    except Exception as exc:  # noqa: BLE001 - a failure is a result here
        results, error = {v: None for v in VARIANTS if v != "image" or kind == "raw"}, f"{type(exc).__name__}: {exc}"[:200]
    seconds = (time.perf_counter() - t0) / max(1, len(results))
    rows = []
    for variant, obs in results.items():
        row = dict(base, variant=variant, error=error, seconds=seconds)
        row.update({f"meas_{k}": (obs[k] if obs else np.nan) for k in KEYS})
        row["frac_4fold"] = obs.get("frac_4fold", np.nan) if obs else np.nan
        rows.append(row)
    return rows


def grid(quick: bool):
    diam = [10, 20, 40] if quick else [10, 15, 20, 30, 40]
    snrs = [2, 5, 20] if quick else [2, 5, 10, 20]
    blurs = [0.5, 2.0] if quick else [0.5, 1.0, 2.0]
    return diam, snrs, blurs


def collect(quick: bool, resimulate: bool = False) -> pd.DataFrame:
    diam, snrs, blurs = grid(quick)
    rows = []
    for ti, (name, net) in enumerate(tissues(quick, resimulate=resimulate).items()):
        for d in diam:
            for kind in ("labels", "labels_min_edge0", "labels_touching", "skeleton"):  # no noise or blur here
                rows += [{"tissue": name, **r} for r in run_one(net, kind, diameter=d, snr=10.0, blur=1.0, seed=ti)]
            for s in snrs:
                for b in blurs:
                    rows += [{"tissue": name, **r} for r in run_one(net, "raw", diameter=d, snr=s, blur=b, seed=ti)]
        print(f"  {name}: done ({len(rows)} images so far)", flush=True)
    df = pd.DataFrame(rows)
    df["d_n_cells"] = df.meas_n_cells - df.true_n_cells
    df["d_mean_p"] = df.meas_mean_p - df.true_mean_p
    df["d_var_p"] = df.meas_var_p - df.true_var_p
    df["d_p6"] = df.meas_p6 - df.true_p6
    df["rel_dcvt"] = (df.meas_delta_cvt - df.true_delta_cvt) / df.true_delta_cvt
    return df


def target_table(df: pd.DataFrame) -> pd.DataFrame:
    """Pass rates and worst errors inside each target's domain."""
    out = []
    ok = df.error == ""
    vm = df.tissue.str.startswith("vm_")
    raw_dom = (df.kind == "raw") & (df.diameter_px >= 20) & (df.snr >= 5)
    doms = [
        ("labels", (df.kind == "labels"), {"d_mean_p": 0.01, "d_p6": 0.02}),
        ("labels, VM tissues", (df.kind == "labels") & vm, {"d_mean_p": 0.01, "d_p6": 0.02}),
        ("labels, min_edge=0", (df.kind == "labels_min_edge0"), {"d_mean_p": 0.01, "d_p6": 0.02}),
        ("labels touching (no 0 band), VM tissues", (df.kind == "labels_touching") & vm,
         {"d_mean_p": 0.01, "d_p6": 0.02}),
        ("skeleton", (df.kind == "skeleton"), {"d_mean_p": 0.01, "d_p6": 0.02}),
        ("skeleton, VM tissues", (df.kind == "skeleton") & vm, {"d_mean_p": 0.01, "d_p6": 0.02}),
        ("raw, d >= 20 px, SNR >= 5", raw_dom, {"d_mean_p": 0.02, "d_p6": 0.04, "rel_dcvt": 0.15}),
        ("raw, d >= 20 px, SNR >= 5, VM tissues", raw_dom & vm, {"d_mean_p": 0.02, "d_p6": 0.04, "rel_dcvt": 0.15}),
    ]
    for label, dom, limits in doms:
        sub = df[dom]
        n_fail = int((~ok[dom]).sum())
        for col, lim in limits.items():
            v = sub[col].abs()
            out.append({
                "domain": label, "metric": f"|{col}|", "target": lim, "images": len(sub), "failed_runs": n_fail,
                "pass_rate": float((v <= lim).mean()), "median": float(v.median()), "p90": float(v.quantile(0.9)),
                "worst": float(v.max()), "mean_signed": float(sub[col].mean()),
            })
    return pd.DataFrame(out)


def select(df: pd.DataFrame, which: str) -> pd.DataFrame:
    """Rows of one front end: ``before`` (variant lines), ``labels-only`` (curves, what analyze runs
    without an image fit), ``after`` (curves; raw images also with the image vertex fit)."""
    if "variant" not in df:
        return df
    if which == "before":
        return df[df.variant == "lines"]
    if which == "labels-only":
        return df[df.variant == "curves"]
    return df[((df.kind == "raw") & (df.variant == "image")) | ((df.kind != "raw") & (df.variant == "curves"))]


def before_after(df: pd.DataFrame) -> pd.DataFrame:
    """The target table of every front end side by side: pass rate and median |error|."""
    tabs = {w: target_table(select(df, w)).set_index(["domain", "metric"]) for w in ("before", "labels-only", "after")}
    out = tabs["before"][["target", "images"]].copy()
    for w, t in tabs.items():
        out[f"pass {w}"] = t.pass_rate
        out[f"median {w}"] = t["median"]
        out[f"mean signed {w}"] = t.mean_signed
    return out.reset_index()


def floor_table(df: pd.DataFrame) -> pd.DataFrame:
    """Δ_CVT of the near-CVT tilings (raw, SNR >= 5, mean over blur) in every variant, against the truth."""
    sel = df[df.tissue.str.startswith("voronoi_cvt") & (df.kind == "raw") & (df.snr >= 5)]
    if not len(sel):
        return pd.DataFrame()
    t = sel.pivot_table(index=["tissue", "diameter_px"], columns="variant", values="meas_delta_cvt", aggfunc="mean")
    t.insert(0, "true", sel.groupby(["tissue", "diameter_px"]).true_delta_cvt.mean())
    return t.reset_index()


def breakdown(df: pd.DataFrame) -> pd.DataFrame:
    """Mean |error| by kind and cell diameter (raw: SNR >= 5), and by tissue."""
    sel = (df.kind != "raw") | (df.snr >= 5)
    g = df[sel].groupby(["kind", "diameter_px"])
    return pd.DataFrame({
        "images": g.size(),
        "mean|d_mean_p|": g.d_mean_p.apply(lambda s: s.abs().mean()),
        "mean|d_var_p|": g.d_var_p.apply(lambda s: s.abs().mean()),
        "mean|d_p6|": g.d_p6.apply(lambda s: s.abs().mean()),
        "mean d_p6": g.d_p6.mean(),
        "mean|rel_dcvt|": g.rel_dcvt.apply(lambda s: s.abs().mean()),
        "mean d_n_cells": g.d_n_cells.mean(),
    }).reset_index()


def by_tissue(df: pd.DataFrame) -> pd.DataFrame:
    """Mean errors per tissue and kind, cells >= 20 px (raw: SNR >= 5)."""
    sel = (df.diameter_px >= 20) & ((df.kind != "raw") | (df.snr >= 5))
    g = df[sel].groupby(["tissue", "kind"])
    return pd.DataFrame({
        "images": g.size(),
        "true Δ_CVT": g.true_delta_cvt.mean(),
        "true P(6)": g.true_p6.mean(),
        "mean d_mean_p": g.d_mean_p.mean(),
        "mean|d_mean_p|": g.d_mean_p.apply(lambda s: s.abs().mean()),
        "mean d_p6": g.d_p6.mean(),
        "mean|d_p6|": g.d_p6.apply(lambda s: s.abs().mean()),
        "mean d_Δ_CVT": (df[sel].meas_delta_cvt - df[sel].true_delta_cvt).groupby([df[sel].tissue, df[sel].kind]).mean(),
        "mean rel_dcvt": g.rel_dcvt.mean(),
        "mean d_n_cells": g.d_n_cells.mean(),
    }).reset_index()


def plots(df: pd.DataFrame, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    metrics = [("d_mean_p", "|Δ⟨p⟩|", 0.02), ("d_var_p", "|Δvar(p)|", None), ("d_p6", "|ΔP(6)|", 0.04),
               ("rel_dcvt", "|ΔΔ_CVT| / Δ_CVT", 0.15)]
    fig, axes = plt.subplots(1, 4, figsize=(17, 4.2), layout="constrained")
    raw = df[(df.kind == "raw") & (np.isclose(df.blur_px, 1.0) | (df.blur_px == df.blur_px.min()))]
    blur_ref = 1.0 if np.isclose(df.blur_px, 1.0).any() else df.blur_px.min()
    raw = df[(df.kind == "raw") & np.isclose(df.blur_px, blur_ref)]
    cmap = plt.get_cmap("viridis")
    snrs = sorted(raw.snr.unique())
    for ax, (col, label, target) in zip(axes, metrics):
        for i, s in enumerate(snrs):
            m = raw[raw.snr == s].groupby("diameter_px")[col].apply(lambda v: v.abs().median())
            ax.plot(m.index, m.values, "o-", color=cmap(i / max(len(snrs) - 1, 1)), label=f"raw, SNR {s:g}")
        for kind, style in (("labels", "k--"), ("labels_min_edge0", "C1--"), ("labels_touching", "C2--"),
                            ("skeleton", "k:")):
            m = df[df.kind == kind].groupby("diameter_px")[col].apply(lambda v: v.abs().median())
            ax.plot(m.index, m.values, style, marker="s", label=kind)
        if target is not None:
            ax.axhline(target, color="tab:red", lw=1, label="raw target")
        if col in ("d_mean_p", "d_p6"):
            ax.axhline({"d_mean_p": 0.01, "d_p6": 0.02}[col], color="tab:red", lw=1, ls="--", label="labels target")
        ax.set_xlabel("cell diameter (px)")
        ax.set_ylabel(f"median {label}")
        ax.set_yscale("log")
        ax.set_title(label + f"  (raw: blur {blur_ref:g} px)")
    axes[0].legend(fontsize=7)
    fig.suptitle("Front-end accuracy against the exact network (median over tissues)")
    fig.savefig(out / "accuracy_vs_diameter.png", dpi=120)
    plt.close(fig)

    fig, axes = plt.subplots(1, 4, figsize=(17, 4.2), layout="constrained")
    raw = df[(df.kind == "raw") & (df.snr >= 5)]
    diams = sorted(raw.diameter_px.unique())
    for ax, (col, label, target) in zip(axes, metrics):
        for i, d in enumerate(diams):
            m = raw[raw.diameter_px == d].groupby("blur_px")[col].apply(lambda v: v.abs().median())
            ax.plot(m.index, m.values, "o-", color=cmap(i / max(len(diams) - 1, 1)), label=f"{d:g} px")
        if target is not None:
            ax.axhline(target, color="tab:red", lw=1)
        ax.set_xlabel("blur s.d. (px)")
        ax.set_ylabel(f"median {label}")
        ax.set_yscale("log")
        ax.set_title(f"raw, SNR >= 5: {label}")
    axes[0].legend(fontsize=7, title="cell diameter")
    fig.savefig(out / "accuracy_vs_blur.png", dpi=120)
    plt.close(fig)


def timing(df: pd.DataFrame) -> str:
    """Rendering against analysing the same raw images, measured side by side."""
    if "render_seconds" not in df:
        return ""
    lines = ["## Time per image (raw kind, medians, same run, same images)", "",
             "| cell diameter (px) | image (px) | render (ms) | analyze (ms) | analyze / render |", "|---|---|---|---|---|"]
    raw = df[df.kind == "raw"]
    for d, g in raw.groupby("diameter_px"):
        r, a = g.render_seconds.median(), g.seconds.median()
        lines.append(f"| {d:g} | {int(g.image_h.median())} x {int(g.image_w.median())} | {1e3 * r:.1f} | "
                     f"{1e3 * a:.0f} | {a / r:.1f} |")
    return "\n".join(lines)


def version() -> str:
    """The code measured: git commit, and whether the front end's files had local changes."""
    import subprocess

    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "cvtinfer"], cwd=ROOT, capture_output=True,
                               text=True).stdout.split()
    except OSError:
        return "an unknown commit"
    mods = sorted({d for d in dirty if d.startswith("cvtinfer/")})
    return f"commit {head}" + (f" with local changes in {', '.join(mods)}" if mods else "")


def markdown(df: pd.DataFrame) -> str:
    """A DataFrame as a GitHub markdown table (no tabulate needed)."""
    def cell(v):
        if isinstance(v, (float, np.floating)):
            return "nan" if not np.isfinite(v) else f"{v:.4g}"
        return str(v).replace("|", "\\|")

    lines = ["| " + " | ".join(cell(c) for c in df.columns) + " |", "|" + "---|" * len(df.columns)]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in df.itertuples(index=False)]
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description="front-end accuracy on rendered images")
    ap.add_argument("--quick", action="store_true", help="a smaller grid (a minute)")
    ap.add_argument("--out", type=Path, default=OUT)
    ap.add_argument("--from-csv", action="store_true", help="redo the tables and plots from accuracy.csv")
    ap.add_argument("--resimulate", action="store_true", help="simulate the vertex-model tissues again")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    if args.from_csv:
        df = pd.read_csv(args.out / "accuracy.csv", dtype={"error": str}, keep_default_na=False,
                         na_values={c: [""] for c in ("meas_n_cells", "meas_mean_p", "meas_var_p", "meas_p6",
                                                       "meas_delta_cvt", "frac_4fold")})
        df["error"] = df["error"].fillna("")
    else:
        df = collect(args.quick, args.resimulate)
        df.to_csv(args.out / "accuracy.csv", index=False, float_format="%.6g")
    ba = before_after(df)
    ft = floor_table(df)
    full = df
    df = select(df, "after")
    tt = target_table(df)
    bd = breakdown(df)
    bt = by_tissue(df)
    floor = df[(df.tissue == "voronoi_cvt") & (df.kind != "raw")][["kind", "diameter_px", "true_delta_cvt", "meas_delta_cvt"]]
    failures = full[full.error != ""][["tissue", "kind", "variant", "diameter_px", "snr", "blur_px", "error"]]
    pd.set_option("display.width", 200)
    with open(args.out / "summary.md", "w") as f:
        f.write(f"# Front-end accuracy ({'quick' if args.quick else 'full'} grid, {len(df)} images, "
                f"{time.perf_counter() - t0:.0f} s)\n\n")
        f.write("Generated by `python benchmarks/bench_segmentation_accuracy.py"
                + (" --quick" if args.quick else "") + (f"` on {version()}.\n\n" if not args.from_csv else "`; tables recomputed from accuracy.csv "
                                           "(`--from-csv`).\n\n"))
        f.write("## Before / after, same images (front ends: `before` = lines through whole edges, the front end "
                "before this change; `labels-only` = curvature-aware edge fits, what `analyze` runs; `after` = "
                "that plus the image vertex fit for raw images)\n\n" + markdown(ba) + "\n\n")
        if len(ft):
            f.write("## Δ_CVT of near-CVT tilings from raw images (SNR >= 5, mean over blur), per variant\n\n"
                    + markdown(ft) + "\n\n")
        f.write("## Targets (front end `after`)\n\n")
        f.write(markdown(tt) + "\n\n## Mean |error| by kind and cell diameter "
                "(raw: SNR >= 5, all blurs)\n\n")
        f.write(markdown(bd) + "\n\n")
        f.write("## Mean errors by tissue (cells >= 20 px; raw: SNR >= 5, all blurs)\n\n" + markdown(bt) + "\n\n")
        if len(floor):
            f.write("## Δ_CVT floor on a near-CVT tiling (Lloyd 60)\n\n" + markdown(floor) + "\n\n")
        f.write(timing(df) + "\n\n")
        f.write(f"## Failed runs ({len(failures)})\n\n")
        f.write((markdown(failures) if len(failures) else "none") + "\n")
    plots(df, args.out)
    df = full
    print(ba.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    print()
    if len(ft):
        print(ft.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
        print()
    print(tt.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    print()
    print(bd.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    print()
    print(bt.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    if len(floor):
        print("\nDelta_CVT floor (near-CVT tiling):")
        print(floor.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    print(f"\n{len(failures)} failed runs; {time.perf_counter() - t0:.0f} s; results in {args.out}")


if __name__ == "__main__":
    main()
