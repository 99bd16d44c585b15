"""Held-out tissues for the real-tissue benchmark (issue 11): made the way no library is.

Every set is simulated with seeds and preparations a library never uses, rendered with random
microscope settings, segmented and measured exactly like a user's image (and, from the same
rendering, its exact label image, as a hand segmentation would give), and cached as a table of
observables with the truth (``benchmarks/results/realtissue/heldout_<set>.csv``, column ``input``):

``homogeneous``
    the paper's world: static stretch, honeycomb start, uniform cells (the 0.1 benchmark's kind);
``heterogeneous``
    per-cell target areas (CV 0.15–0.45) and per-cell p0 (spread 0–6 %), honeycomb or random
    start, a preparation by thermal noise instead of motility for half of them, blur up to 2.2 px,
    a field of view of 25-100 % of the tissue;
``mixed_types``
    out of the model: two cell populations of very different size (target areas 1 : 4, each half
    the cells) — a bimodal tissue no vertex model with one cell type makes;
``anisotropic``
    out of the model: a tissue stretched 1.35 x 0.8 along the image axes (an affine map of the
    final periodic network before rendering);
``noise``
    out of the model: images that are not tissue (pure noise, smooth noise, random blobs);
``histories``
    the heterogeneous set's variability and microscopes, prepared by histories that no library
    draws, not even one whose prior has thermal-noise preparations: active junction-tension
    fluctuations alone (σ 0.3-0.5, no crawling), thermal noise hotter than any library's
    (T 0.015-0.03), or no preparation at all (a short relaxation of the start);
``deformed``
    the heterogeneous set's variability and microscopes, prepared as the libraries prepare, then
    deformed in a way no library's tissue ever was before its stretch: sheared by γ 0.3-0.8 and
    sheared back (plastic rearrangements in a fluid, residual stress in a solid), or prepared at
    a target shape index 0.2-0.6 higher and quenched to its own (``sim.Quench``, as a tissue
    maturing from a fluid state). Truth: the stretch e, the final p0 and the scene's p0_eff.

Run: ``python benchmarks/heldout_tissues.py [--sets homogeneous,heterogeneous,...] [--n 120]``

``--rigidity`` adds the true rigidity to the cached in-model sets among ``--sets``: each
tissue is simulated again (same seed, same scene) and its shear modulus measured as a library's
is (:func:`sim.rigidity.library_columns`), in column ``shear_modulus`` (NaN where the relaxation
failed, with ``rigidity_error``). It is the truth of the phase by rigidity.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

import sim
from sim.effects.base import Effect, check_number

OUT = Path(__file__).resolve().parent / "results" / "realtissue"
SETS = ("homogeneous", "heterogeneous", "mixed_types", "anisotropic", "noise", "histories", "deformed")


@sim.effects.register
@dataclass(frozen=True)
class TwoCellTypes(Effect):
    """Held-out only: half the cells (at random) have a target area ``ratio`` times the others'."""

    ratio: float = 4.0
    kind = "heldout_two_cell_types"
    scope = "tissue"

    def __post_init__(self):
        check_number("TwoCellTypes", "ratio", self.ratio, lo=1.0)

    def initial_targets(self, ctx) -> None:
        rng = ctx.substream(self.kind)
        big = rng.permutation(ctx.n_cells) < ctx.n_cells // 2
        w = np.where(big, self.ratio, 1.0)
        ctx.a0[:] = ctx.a0 * w / w.mean()


def _microscope(rng, blur_hi=2.2) -> dict:
    return {"cell_diameter_px": float(np.exp(rng.uniform(np.log(16), np.log(40)))),
            "blur_px": float(rng.uniform(0.8, blur_hi)), "junction_width_px": float(rng.uniform(1.2, 3.0)),
            "snr": float(np.exp(rng.uniform(np.log(4), np.log(20)))), "illumination": float(rng.uniform(0, 0.4)),
            "background": float(rng.uniform(0.05, 0.3)), "intensity_cv": float(rng.uniform(0.1, 0.45))}


def _scene(kind: str, i: int, rng) -> tuple[sim.Scene, dict]:
    p0 = float(rng.uniform(3.7, 4.8))
    e = float(rng.uniform(0.0, 0.5))
    seed = 10_000_019 + 7919 * i + 104_729 * SETS.index(kind)
    truth = {"p0": p0, "e": e, "seed": seed, "sigma_area": 0.0, "sigma_p0": 0.0, "start": "honeycomb",
             "prep": "motility"}
    s = sim.scenes.static(p0=p0, e=e, seed=seed)
    if kind == "deformed" and i % 2 == 1:  # prepared as a softer tissue, quenched to its own p0 below
        s = sim.scenes.static(p0=p0 + float(rng.uniform(0.2, 0.6)), e=e, seed=seed)
    if kind in ("heterogeneous", "mixed_types", "histories", "deformed"):
        start = "voronoi" if rng.random() < 0.5 else "honeycomb"
        sa = float(rng.uniform(0.15, 0.45))
        sp = float(rng.uniform(0.0, 0.06))
        tissue = (TwoCellTypes(4.0), sim.ShapeDispersion(sp)) if kind == "mixed_types" else (
            sim.AreaPolydispersity(sa), sim.ShapeDispersion(sp))
        s = s.replace(start=start, tissue=tissue)
        truth.update(sigma_area=sa if kind != "mixed_types" else math.nan, sigma_p0=sp, start=start)
        if kind == "histories":
            which = ("tension", "hot_noise", "none")[i % 3]
            if which == "tension":  # myosin-like pulses of junction tension, no crawling
                prep = (sim.Phase("prep_tension", 5000, 1.0,
                                  (sim.TensionFluctuations(float(rng.uniform(0.3, 0.5)), float(rng.uniform(1.0, 3.0))),)),
                        sim.Phase("prep_relax", 2000, 1.0))
            elif which == "hot_noise":
                prep = (sim.Phase("prep_noise", 3000, 1.0, (sim.Noise(float(rng.uniform(0.015, 0.03))),)),
                        sim.Phase("prep_relax", 3000, 1.0))
            else:  # the start, barely relaxed
                prep = (sim.Phase("prep_relax", 500, 1.0),)
            s = s.replace(phases=prep + s.phases[2:])
            truth["prep"] = which
        elif kind == "deformed":
            if i % 2 == 0:  # sheared and sheared back
                g = float(rng.uniform(0.3, 0.8))
                past = (sim.Phase("shear", 2000, 1.0, (sim.SimpleShear(g, 1500),)),
                        sim.Phase("unshear", 2000, 1.0, (sim.SimpleShear(-g, 1500),)))
                truth["prep"] = "sheared"
            else:  # matured: the target shape index lowered to the tissue's own
                past = (sim.Phase("quench", 3000, 1.0, (sim.Quench(p0, 2000),)),)
                truth["prep"] = "quenched"
            s = s.replace(phases=s.phases[:2] + past + s.phases[2:])
        elif rng.random() < 0.5:  # a preparation the libraries never used before 0.3: thermal noise, no motility
            prep = (sim.Phase("prep_noise", 4000, 1.0, (sim.Noise(0.003),)), sim.Phase("prep_relax", 2000, 1.0))
            s = s.replace(phases=prep + s.phases[2:])
            truth["prep"] = "noise"
    m = s.meaning()
    # e_eff against the tissue's final p0 (a quench moves the scene's nominal p0 away from it)
    truth.update(e_eff=p0 / m.p0_eff - 1.0, p0_eff=m.p0_eff)
    return s, truth


def _noise_image(i: int, rng) -> np.ndarray:
    from scipy import ndimage as ndi

    shape = (int(rng.integers(300, 700)), int(rng.integers(300, 700)))
    kind = i % 3
    img = rng.normal(size=shape)
    if kind == 1:
        img = ndi.gaussian_filter(img, rng.uniform(2, 8))
    elif kind == 2:
        img = (ndi.gaussian_filter(rng.random(shape), 6) > 0.5).astype(float) + 0.3 * rng.normal(size=shape)
    return (img * float(10 ** rng.uniform(-2, 4))).astype(np.float32)


def one(args) -> list[dict]:
    """Simulate (or make), render and measure held-out tissue ``i`` of set ``kind``.

    Two rows per tissue: the raw micrograph segmented (``input = "raw"``) and its exact label
    image (``input = "labels"``, as a hand segmentation would give); noise images only raw.
    """
    kind, i = args
    from cvtinfer.errors import CvtinferError
    from cvtinfer.front.measurement import measure_image
    from cvtinfer.front.plausibility import assess
    from cvtinfer.front.render import render_network
    from cvtinfer.geometry.network import Network

    rng = np.random.default_rng([SETS.index(kind), i, 20261215])
    t0 = time.process_time()
    try:
        if kind == "noise":
            truth = {"p0": math.nan, "e": math.nan, "seed": i, "p0_eff": math.nan, "e_eff": math.nan}
            images = {"raw": _noise_image(i, rng)}
            micro = {}
        else:
            scene, truth = _scene(kind, i, rng)
            net = Network.from_tissue(sim.simulate(scene))
            if kind == "anisotropic":
                net = _stretched(net, 1.35, 0.8)
            micro = _microscope(rng)
            window = None
            if kind in ("heterogeneous", "histories", "deformed"):  # a field of view of 25-100 % of the tissue
                from cvtinfer.calibration.views import field_window

                micro["field"] = float(rng.uniform(0.25, 1.0))
                window = field_window(net, micro["field"], int(rng.integers(2**31)))
            rendered = render_network(net, **{k: v for k, v in micro.items() if k != "field"},
                                      seed=int(rng.integers(2**31)), window=window)
            images = {"raw": rendered.image, "labels": rendered.labels}
    except (CvtinferError, sim.SimulationError, ValueError) as exc:
        return [{"set": kind, "i": i, "error": f"{type(exc).__name__}: {exc}"[:300]}]
    rows = []
    for input_kind, image in images.items():
        try:
            m = measure_image(image, kind=input_kind)
            quality = assess(m.network, m.observables, image=m.image if input_kind == "raw" else None,
                             labels=m.labels)
        except (CvtinferError, ValueError) as exc:
            rows.append({"set": kind, "i": i, "input": input_kind, "error": f"{type(exc).__name__}: {exc}"[:300]})
            continue
        rows.append({"set": kind, "i": i, "input": input_kind, **truth,
                     **{f"render_{k}": v for k, v in micro.items()}, **m.observables,
                     "plausible": bool(quality["plausible"]), "cpu_s": time.process_time() - t0})
    return rows


def rigidity_truth(args) -> dict:
    """The shear modulus of held-out tissue ``i`` of set ``kind`` (simulated again from its seed)."""
    kind, i = args
    from sim.rigidity import library_columns

    rng = np.random.default_rng([SETS.index(kind), i, 20261215])
    scene, _ = _scene(kind, i, rng)  # the same draws as one(): _scene consumes the rng first
    cols = library_columns(sim.simulate(scene), scene)
    return {"set": kind, "i": i, "shear_modulus": cols["shear_modulus"], "rigidity_error": cols["rigidity_error"]}


def add_rigidity(kind: str, workers: int) -> pd.DataFrame:
    """Add ``shear_modulus`` (and ``rigidity_error``) to the cached set ``kind``, in place."""
    path = OUT / f"heldout_{kind}.csv"
    df = pd.read_csv(path)
    df = df.drop(columns=[c for c in ("shear_modulus", "rigidity_error") if c in df])
    with ProcessPoolExecutor(workers) as pool:
        g = pd.DataFrame(list(pool.map(rigidity_truth, [(kind, int(i)) for i in sorted(df["i"].unique())])))
    df = df.merge(g, on=["set", "i"], how="left")
    from cvtinfer.io.atomic import atomic_path

    with atomic_path(path, suffix=".csv") as tmp:
        df.to_csv(tmp, index=False)
    return df


def _stretched(net, sx: float, sy: float):
    """The periodic network stretched by ``sx`` along x and ``sy`` along y (vertices and box)."""
    from cvtinfer.geometry.network import Network

    f = np.array([sx, sy])
    return Network(net.vertices * f, net.cell_vertices, net.cell_offsets, box=np.asarray(net.box)[:2] * f)


def make(kind: str, n: int, workers: int) -> pd.DataFrame:
    path = OUT / f"heldout_{kind}.csv"
    if path.exists():
        old = pd.read_csv(path)
        if "input" in old and old["i"].nunique() >= n:
            return old
    with ProcessPoolExecutor(workers) as pool:
        rows = [row for rows in pool.map(one, [(kind, i) for i in range(n)]) for row in rows]
    df = pd.DataFrame(rows)
    OUT.mkdir(parents=True, exist_ok=True)
    df.to_csv(path, index=False)
    return df


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sets", default=",".join(SETS))
    ap.add_argument("--n", type=int, default=120)
    ap.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--rigidity", action="store_true",
                    help="add the true shear modulus to the cached in-model sets (homogeneous, heterogeneous, histories, deformed)")
    args = ap.parse_args(argv)
    if args.rigidity:
        for kind in args.sets.split(","):
            if kind not in ("homogeneous", "heterogeneous", "histories", "deformed") or not (OUT / f"heldout_{kind}.csv").exists():
                continue
            t0 = time.time()
            df = add_rigidity(kind, args.workers)
            g = df.groupby("i")["shear_modulus"].first()
            print(f"{kind:14s} G measured for {int(g.notna().sum())} of {len(g)} tissues in {time.time() - t0:.0f} s",
                  flush=True)
        return
    for kind in args.sets.split(","):
        t0 = time.time()
        df = make(kind, args.n if kind != "noise" else min(args.n, 60), args.workers)
        n_err = int(df["error"].notna().sum()) if "error" in df else 0
        print(f"{kind:14s} {len(df)} tissues ({n_err} not measurable) in {time.time() - t0:.0f} s", flush=True)


if __name__ == "__main__":
    main()
