"""How well is the shear modulus G predicted from what an image shows? And what does p0_eff < 3.81 say about G?

A small static-stretch library is built here (p0 3.7-5.0 step 0.1 x e 0-0.5 step 0.1 x 3
preparations; once homogeneous, once with a spread of target shape indices between cells,
``ShapeDispersion(0.08)``, and polydisperse areas, ``AreaPolydispersity(0.3)``). Every tissue gets
its rigidity columns (:func:`sim.rigidity.library_columns`) and is measured by cvtinfer as the
exact network and as a rendered, segmented raw image (24 px cells, SNR 10), as the calibration
does (:func:`cvtinfer.calibration.views.measure_views`).

Then, per view, trained on preparations 1-2 and tested on preparation 3 (tissues never seen):

* **direct**: extra trees (as cvtinfer's inference) from the observables to G;
* **through p0_eff**: the observables to p0_eff, then G as the training library's median G at
  that p0_eff (what a G read off the p0_eff label can do at best);
* **oracle p0_eff**: the true p0_eff through the same curve (no measurement error at all);
* **phase**: solid (G >= 1e-4 K_A A0) predicted by a classifier, by the rule p0_eff_hat < 3.81,
  and by the rule on the true p0_eff.

Run: ``python benchmarks/rigidity_inference.py [--quick] [--workers 2] [--fresh]``
(writes ``benchmarks/results/rigidity/``)
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

OUT = Path(__file__).resolve().parent / "results" / "rigidity"
FLUID_G = 1e-4
P_C = 3.81
SPREAD = 0.08
AREA_CV = 0.3


def points(quick: bool) -> list[dict]:
    if quick:
        p0s, es, seeds = (3.8, 4.2, 4.6), (0.0, 0.2, 0.4), (1, 2, 3)
    else:
        p0s = [round(3.7 + 0.1 * i, 6) for i in range(14)]
        es = [round(0.1 * i, 6) for i in range(6)]
        seeds = (1, 2, 3)
    return [{"p0": p, "e": e, "seed": s, "spread": sp, "quick": quick}
            for sp in (0.0, SPREAD) for p in p0s for e in es for s in seeds]


def run_point(pt: dict) -> list[dict]:
    import sim
    from sim.rigidity import library_columns

    from cvtinfer.calibration.views import View, measure_views
    from cvtinfer.geometry.network import Network

    c0 = time.process_time()
    kw = dict(n_cells=64, prep_motility_steps=1000, prep_relax_steps=1000) if pt["quick"] else {}
    scene = sim.scenes.static(p0=pt["p0"], e=pt["e"], seed=pt["seed"], **kw)
    if pt["spread"]:
        scene = scene.replace(tissue=(sim.ShapeDispersion(spread=pt["spread"]), sim.AreaPolydispersity(cv=AREA_CV)))
    base = {k: pt[k] for k in ("p0", "e", "seed", "spread")}
    base["p0_eff"] = scene.meaning().p0_eff
    try:
        t = sim.simulate(scene)
    except sim.SimulationError as exc:
        return [dict(base, status=f"SimulationError: {exc}")]
    c1 = time.process_time()
    rig = library_columns(t, scene)
    c2 = time.process_time()
    views = [View("exact"), View("img24", cell_diameter_px=24.0, snr=10.0, blur_px=1.0, junction_width_px=1.5)]
    try:
        obs = measure_views(Network.from_tissue(t), views, measure_seed=1000 * pt["seed"] + int(100 * pt["p0"]))
    except Exception as exc:  # noqa: BLE001 - recorded; the library goes on
        return [dict(base, status=f"measure failed: {type(exc).__name__}: {exc}")]
    c3 = time.process_time()
    out = []
    for o in obs:
        row = dict(base, status="ok", **rig, sim_cpu_s=c1 - c0, rigidity_cpu_s=c2 - c1, measure_cpu_s=c3 - c2)
        row.update({k: v for k, v in o.items() if isinstance(v, (int, float, str))})
        out.append(row)
    return out


def read(path: Path) -> list[dict]:
    if not path.exists():
        return []
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    for r in rows:
        for k, v in r.items():
            try:
                r[k] = float(v)
            except (TypeError, ValueError):
                pass
    return rows


def write(path: Path, rows: list[dict]) -> None:
    cols: list[str] = []
    for r in rows:
        cols += [k for k in r if k not in cols]
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + f".tmp{os.getpid()}")
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols, restval="")
        w.writeheader()
        w.writerows(rows)
    os.replace(tmp, path)


def key(r) -> tuple:
    return (round(float(r["p0"]), 6), round(float(r["e"]), 6), int(float(r["seed"])), round(float(r["spread"]), 6))


def build(quick: bool, workers: int, fresh: bool) -> list[dict]:
    path = OUT / f"library{'_quick' if quick else ''}.csv"
    rows = [] if fresh else read(path)
    done = {key(r) for r in rows}
    todo = [p for p in points(quick) if key(p) not in done]
    if todo:
        print(f"{path.name}: simulating {len(todo)} tissues ({workers} workers)", flush=True)
        with ProcessPoolExecutor(max(1, workers)) as pool:
            for i, out in enumerate(pool.map(run_point, todo)):
                rows += out
                if (i + 1) % 20 == 0 or i + 1 == len(todo):
                    write(path, rows)
                    print(f"  [{i + 1}/{len(todo)}]", flush=True)
    return rows


def g_of_p0_eff(train_pe, train_g):
    """Median G of the training tissues in p0_eff bins of 0.05: the best any function of p0_eff does."""
    edges = np.arange(2.0, 5.6, 0.05)
    idx = np.digitize(train_pe, edges)
    med = {i: float(np.median(train_g[idx == i])) for i in np.unique(idx)}
    known = np.array(sorted(med))

    def f(pe):
        j = np.digitize(pe, edges)
        near = known[np.abs(known[None, :] - j[:, None]).argmin(axis=1)]
        return np.array([med[k] for k in near])

    return f


def analyse(rows: list[dict], view: str) -> list[dict]:
    from sklearn.ensemble import ExtraTreesClassifier, ExtraTreesRegressor

    from cvtinfer.inference.features import select_features

    import pandas as pd

    tab = pd.DataFrame([r for r in rows if r.get("status") == "ok" and r.get("view") == view])
    tab = tab[np.isfinite(pd.to_numeric(tab["shear_modulus"], errors="coerce"))]
    if len(tab) < 20:
        return []
    train, test = tab[tab.seed < 3], tab[tab.seed == 3]
    feats = select_features(train.columns, table=train)
    X, Xt = train[feats].to_numpy(float), test[feats].to_numpy(float)
    ok_cols = np.all(np.isfinite(X), axis=0) & np.all(np.isfinite(Xt), axis=0)
    X, Xt = X[:, ok_cols], Xt[:, ok_cols]
    g, gt = train.shear_modulus.to_numpy(float), test.shear_modulus.to_numpy(float)
    pe, pet = train.p0_eff.to_numpy(float), test.p0_eff.to_numpy(float)
    reg = ExtraTreesRegressor(n_estimators=300, min_samples_leaf=2, max_features=0.5, random_state=0, n_jobs=1)
    g_direct = reg.fit(X, g).predict(Xt)
    pe_hat = ExtraTreesRegressor(n_estimators=300, min_samples_leaf=2, max_features=0.5, random_state=0,
                                 n_jobs=1).fit(X, pe).predict(Xt)
    f = g_of_p0_eff(pe, g)
    g_via = f(pe_hat)
    g_oracle = f(pet)
    clf = ExtraTreesClassifier(n_estimators=300, min_samples_leaf=2, max_features=0.5, random_state=0, n_jobs=1)
    solid_hat = clf.fit(X, g >= FLUID_G).predict(Xt)
    solid = gt >= FLUID_G
    out = []
    groups = {"all": np.ones(len(test), bool), "homogeneous": test.spread.to_numpy() == 0,
              "p0 spread 0.08 + area CV 0.3": test.spread.to_numpy() > 0}
    for gname, m in groups.items():
        if not m.any():
            continue
        for name, pred in (("direct (observables -> G)", g_direct), ("through p0_eff_hat", g_via),
                           ("oracle: true p0_eff", g_oracle)):
            err = pred[m] - gt[m]
            ss = np.sum((gt[m] - gt[m].mean()) ** 2)
            out.append({"view": view, "group": gname, "method": name, "mae_G": float(np.mean(np.abs(err))),
                        "r2_G": float(1 - np.sum(err ** 2) / ss) if ss > 0 else float("nan"),
                        "median_G": float(np.median(gt[m])), "n": int(m.sum())})
        for name, pred in (("classifier on observables", solid_hat), ("rule p0_eff_hat < 3.81", pe_hat < P_C),
                           ("rule true p0_eff < 3.81", pet < P_C)):
            out.append({"view": view, "group": gname, "method": f"phase: {name}", "accuracy": float(np.mean(pred[m] == solid[m])),
                        "n": int(m.sum())})
    return out


def label_vs_g(rows: list[dict]) -> list[dict]:
    """What the label p0_eff < 3.81 says about G (exact networks, all preparations)."""
    ex = [r for r in rows if r.get("status") == "ok" and r.get("view") == "exact" and math.isfinite(float(r["shear_modulus"]))]
    out = []
    for spread in sorted({r["spread"] for r in ex}):
        sel = [r for r in ex if r["spread"] == spread]
        pe = np.array([r["p0_eff"] for r in sel])
        g = np.array([r["shear_modulus"] for r in sel])
        for lo, hi in ((0, 3.5), (3.5, 3.7), (3.7, 3.81), (3.81, 3.9), (3.9, 4.0), (4.0, 4.2), (4.2, 9)):
            m = (pe >= lo) & (pe < hi)
            if m.any():
                out.append({"spread": spread, "p0_eff_lo": lo, "p0_eff_hi": hi, "n": int(m.sum()),
                            "frac_solid_G": float(np.mean(g[m] >= FLUID_G)), "G_median": float(np.median(g[m])),
                            "G_q10": float(np.percentile(g[m], 10)), "G_q90": float(np.percentile(g[m], 90))})
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--fresh", action="store_true")
    args = ap.parse_args(argv)
    q = "_quick" if args.quick else ""
    rows = build(args.quick, args.workers, args.fresh)
    res = analyse(rows, "exact") + analyse(rows, "img24")
    lab = label_vs_g(rows)
    write(OUT / f"summary{q}.csv", res)
    write(OUT / f"label_vs_G{q}.csv", lab)
    okr = [r for r in rows if r.get("status") == "ok" and r.get("view") == "exact"]
    cost = np.array([r["rigidity_cpu_s"] / r["sim_cpu_s"] for r in okr])
    print(f"tissues: {len(okr)} (failed: {sum(1 for r in rows if r.get('status') != 'ok')}); rigidity CPU / "
          f"simulation CPU: median {np.median(cost):.2f}, 90th percentile {np.percentile(cost, 90):.2f}")
    for r in res:
        if "mae_G" in r:
            print(f"  {r['view']:6s} {r['group']:30s} {r['method']:28s} MAE(G) {r['mae_G']:.4f}  R² {r['r2_G']:.3f}  "
                  f"(median G {r['median_G']:.3f}, n={r['n']})")
        else:
            print(f"  {r['view']:6s} {r['group']:30s} {r['method']:40s} accuracy {r['accuracy']:.3f} (n={r['n']})")
    for r in lab:
        print(f"  spread {r['spread']}: p0_eff in [{r['p0_eff_lo']}, {r['p0_eff_hi']}): solid by G {r['frac_solid_G']:.2f}, "
              f"G median {r['G_median']:.4f} [{r['G_q10']:.4f}, {r['G_q90']:.4f}] (n={r['n']})")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for spread, mk in ((0.0, "o"), (SPREAD, "^")):
        sel = [r for r in okr if r["spread"] == spread and math.isfinite(float(r["shear_modulus"]))]
        axes[0].scatter([r["p0_eff"] for r in sel], [max(r["shear_modulus"], 1e-6) for r in sel], s=8, marker=mk,
                        c=[r["e"] for r in sel], cmap="viridis", vmin=0, vmax=0.5,
                        label="homogeneous" if spread == 0 else f"p0 spread {spread}, area CV {AREA_CV}")
    axes[0].set_yscale("log")
    axes[0].axvline(P_C, color="b", ls="--", lw=0.8)
    axes[0].axhline(FLUID_G, color="gray", ls=":", lw=0.8)
    axes[0].set_xlabel("p0_eff = p0 / (1 + e)")
    axes[0].set_ylabel("G [K_A A0] (floor 1e-6)")
    axes[0].legend(fontsize=7)
    methods = ["direct (observables -> G)", "through p0_eff_hat", "oracle: true p0_eff"]
    for j, view in enumerate(("exact", "img24")):
        vals = [next((r["mae_G"] for r in res if r["view"] == view and r["group"] == "all" and r["method"] == m), np.nan)
                for m in methods]
        axes[1].bar(np.arange(3) + 0.38 * j, vals, width=0.36, label=view)
    axes[1].set_xticks(np.arange(3) + 0.19)
    axes[1].set_xticklabels(["observables → G", "→ p0_eff → G", "true p0_eff → G"], fontsize=8)
    axes[1].set_ylabel("MAE(G) on unseen preparations [K_A A0]")
    axes[1].legend(fontsize=7)
    fig.suptitle("Rigidity from observables: a small static-stretch library")
    fig.tight_layout()
    OUT.mkdir(parents=True, exist_ok=True)
    fig.savefig(OUT / f"rigidity_inference{q}.png", dpi=120)
    print(f"wrote {OUT / ('rigidity_inference' + q + '.png')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
