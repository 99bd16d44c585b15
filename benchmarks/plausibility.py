"""Calibrate and check :mod:`cvtinfer.front.plausibility` on real, rendered and hostile images.

Three sets go through the front end (:func:`cvtinfer.front.measurement.measure_image`) and
:func:`cvtinfer.front.plausibility.assess`:

* **real**: every TIFF under ``shared/data/real`` (raw stacks, label images, skeletons), read
  with default settings; all should be plausible (numbers only are written, no image data),
  except the raw frames of the Drosophila pupal abdomen (:data:`TWO_SIZES`): histoblasts among
  larval cells, which one cell diameter cannot segment, should be flagged;
* **rendered**: library-like tissues -- the static scene at 5 p0 x 3 e, rendered in the three
  image views of the shipped libraries -- and Voronoi tissues at cell diameters 12/20/30 px and
  SNR 3/5/20, as raw images, labels and skeletons; all should be plausible;
* **hostile**: white, uniform, Poisson, log-normal and blurred noise (σ 0.5-8 px) at 96-512 px,
  float noise of amplitude 10³⁰ and 10³⁰⁰, speckle, grids, checkerboards, gradients, an inverted
  junction image ...; all should be flagged (or refused by the front end).

Writes ``benchmarks/results/plausibility/plausibility.csv`` (one row per image, every metric)
and ``summary.md`` (pass/flag rates per set, the range of each metric per set, the thresholds).

Run: ``python benchmarks/plausibility.py [--root ../shared/data/real]`` (about 2 min on 2 cores).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np
from scipy import ndimage as ndi

from cvtinfer.errors import InputError
from cvtinfer.front.measurement import measure_image
from cvtinfer.front.plausibility import THRESHOLDS, assess, segmentation_support
from cvtinfer.front.render import render_network, voronoi_network

HERE = Path(__file__).resolve().parent
OUT = HERE / "results" / "plausibility"
#: Real raw images of two very different cell sizes, segmented with one cell diameter: flagged.
TWO_SIZES = ("skeletor_pupal_abdomen/Images/",)
METRICS = ("junction_contrast", "dark_boundaries", "crossed_cells", "frac_3_sided", "frac_4fold", "mean_sides", "area_cv",
           "border_fraction", "n_cells")


def _root(arg: str | None) -> Path | None:
    for cand in [arg, os.environ.get("CVTINFER_REAL_DATA"), HERE.parent / ".." / "shared" / "data" / "real",
                 Path("/work/shared/data/real")]:
        if cand and Path(cand).is_dir():
            return Path(cand).resolve()
    return None


def one(set_name: str, name: str, src, **kw) -> dict:
    t = time.perf_counter()
    row = {"set": set_name, "name": name}
    try:
        c = time.process_time()
        m = measure_image(src, **kw)
        row["measure_cpu_s"] = time.process_time() - c
    except InputError as exc:
        row.update(kind="", outcome="refused", reasons=str(exc).split(": ", 1)[-1][:120])
        return row
    if m.kind == "raw":  # what the stain-support check adds to measuring a raw image
        c = time.process_time()
        segmentation_support(m.image, m.labels)
        row["support_cpu_s"] = time.process_time() - c
    q = assess(m.network, m.observables, image=m.image if m.kind == "raw" else None, labels=m.labels)
    row.update(kind=m.kind, outcome="plausible" if q["plausible"] else "flagged", reasons=" | ".join(q["reasons"]))
    row.update({k: q["metrics"].get(k) for k in METRICS})
    row["seconds"] = round(time.perf_counter() - t, 2)
    return row


def real_set(root: Path | None):
    if root is None:
        print("real data not found: the real set is skipped", file=sys.stderr)
        return
    for f in sorted(root.rglob("*.tif")):
        yield one("real", str(f.relative_to(root)), f)


def rendered_set():
    import sim

    from cvtinfer.calibration.views import DEFAULT_VIEWS
    from cvtinfer.geometry.network import Network

    k = 0
    for p0 in (3.7, 3.9, 4.2, 4.6, 5.2):
        for e in (0.0, 0.25, 0.5):
            net = Network.from_tissue(sim.simulate(sim.scenes.static(p0=p0, e=e, seed=k)))
            for v in DEFAULT_VIEWS:
                if v.exact:
                    continue
                r = render_network(net, cell_diameter_px=v.cell_diameter_px, junction_width_px=v.junction_width_px,
                                   blur_px=v.blur_px, snr=v.snr, seed=k)
                yield one("rendered", f"static p0={p0} e={e} {v.name}", r.image, kind="raw")
                k += 1
    for d in (12, 20, 30):
        for snr in (3, 5, 20):
            r = render_network(voronoi_network(150, seed=d + snr, lloyd=5), cell_diameter_px=d, snr=snr, seed=1)
            yield one("rendered", f"voronoi d={d} snr={snr} raw", r.image, kind="raw")
            yield one("rendered", f"voronoi d={d} snr={snr} labels", r.labels, kind="labels")
            yield one("rendered", f"voronoi d={d} snr={snr} skeleton", r.skeleton, kind="skeleton")


def hostile_set():
    rng = np.random.default_rng(0)
    for size in (96, 256, 512):
        shape = (size, size)
        cases = {
            "gaussian noise": rng.normal(size=shape).astype(np.float32),
            "uniform noise uint8": rng.integers(0, 256, shape).astype(np.uint8),
            "uniform noise uint16": rng.integers(0, 65536, shape).astype(np.uint16),
            "poisson noise": rng.poisson(5, shape).astype(np.uint16),
            "log-normal noise": np.exp(2 * rng.normal(size=shape)),
            "float noise x 1e30": rng.normal(size=shape) * 1e30,
            "float noise x 1e300": rng.normal(size=shape) * 1e300,
            "speckle 0/255": (rng.random(shape) < 0.5).astype(np.uint8) * 255,
            "gradient + noise": np.add.outer(np.arange(size), np.arange(size)) / size + 0.1 * rng.normal(size=shape),
            "anisotropic blurred noise": ndi.gaussian_filter(rng.normal(size=shape), (0.5, 3)),
            "blurred + white noise": ndi.gaussian_filter(rng.normal(size=shape), 1) + 0.3 * rng.normal(size=shape),
        }
        for sigma in (0.5, 0.8, 1.0, 1.2, 1.5, 2.0, 4.0, 8.0):
            for seed in range(3):  # the hardest hostile case (σ ≈ 1 px): a few draws of each
                cases[f"blurred noise sigma={sigma} #{seed}"] = ndi.gaussian_filter(rng.normal(size=shape), sigma)
        for name, img in cases.items():
            yield one("hostile", f"{name} {size}px", img)
    h = 96
    yield one("hostile", "grid lines", (((np.arange(h) % 12 == 0)[:, None] | (np.arange(h) % 12 == 0)[None, :])
                                        * 255).astype(np.uint8))
    yield one("hostile", "checkerboard", ((np.indices((h, h)) // 8).sum(0) % 2 * 255).astype(np.uint8))
    yield one("hostile", "square lattice labels", (np.arange(144).reshape(12, 12).repeat(8, 0).repeat(8, 1) + 1)
              .astype(np.uint16), kind="labels")
    yield one("hostile", "negative floats", -rng.random((h, h)) * 1e6)
    r = render_network(voronoi_network(100, seed=5, lloyd=5), cell_diameter_px=20, snr=10, seed=2)
    yield one("hostile", "inverted junction image (dark junctions)", r.image.max() - r.image, kind="raw")
    yield one("hostile", "junction image, pixels shuffled", rng.permutation(r.image.ravel()).reshape(r.image.shape),
              kind="raw")
    yield one("hostile", "rendered SNR 1", render_network(voronoi_network(100, seed=6, lloyd=5), cell_diameter_px=20,
                                                          snr=1.0, seed=3).image, kind="raw")


def summarise(rows: list[dict]) -> str:
    lines = ["# Plausibility of segmentations: real, rendered and hostile images", "",
             "`python benchmarks/plausibility.py`; thresholds in `cvtinfer/front/plausibility.py`.", "",
             "| set | images | plausible | flagged | refused by the front end |", "|---|---|---|---|---|"]
    for s in ("real", "rendered", "hostile"):
        rs = [r for r in rows if r["set"] == s]
        if not rs:
            continue
        c = {o: sum(r["outcome"] == o for r in rs) for o in ("plausible", "flagged", "refused")}
        lines.append(f"| {s} | {len(rs)} | {c['plausible']} | {c['flagged']} | {c['refused']} |")
    lines += ["", "Range of each metric per set (images that reached the check):", "",
              "| metric | threshold | " + " | ".join(("real", "rendered", "hostile")) + " |", "|---|---|---|---|---|"]
    for m in METRICS[:-1]:
        op, t = THRESHOLDS[m]
        cells = []
        for s in ("real", "rendered", "hostile"):
            v = [r[m] for r in rows if r["set"] == s and r.get(m) is not None]
            cells.append(f"{min(v):.3g} – {max(v):.3g}" if v else "–")
        lines.append(f"| {m} | {op} {t:g} | " + " | ".join(cells) + " |")
    def should_flag(r):
        return r["set"] == "hostile" or (r["set"] == "real" and any(t in r["name"] for t in TWO_SIZES))

    wrong = [r for r in rows if (not should_flag(r) and r["outcome"] != "plausible")
             or (should_flag(r) and r["outcome"] == "plausible")]
    raw = [r for r in rows if r["set"] != "hostile" and r.get("support_cpu_s") is not None and r.get("measure_cpu_s")]
    if raw:
        share = np.median([r["support_cpu_s"] / r["measure_cpu_s"] for r in raw])
        lines += ["", f"Cost of the stain-support check (`segmentation_support`) on the {len(raw)} real and rendered "
                  "raw images: median "
                  f"{np.median([r['support_cpu_s'] for r in raw]):.3f} CPU-s, {share:.2f}x the CPU of measuring the "
                  "image (`measure_image`), each timed in the same process."]
    lines += ["", "Expected: real and rendered plausible, except the real raw frames of two cell sizes "
              f"({', '.join(TWO_SIZES)}), which should be flagged like the hostile inputs.", "",
              f"Misjudged: {len(wrong)}" + (":" if wrong else "."), ""]
    for r in wrong:
        lines.append(f"- {r['set']} `{r['name']}`: {r['outcome']} {r.get('reasons', '')}")
    return "\n".join(lines) + "\n"


def main() -> None:
    import pandas as pd

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--root", help="real data folder (default ../shared/data/real)")
    args = ap.parse_args()
    rows = []
    for gen in (real_set(_root(args.root)), rendered_set(), hostile_set()):
        for row in gen:
            print(row["set"], row["name"], row["outcome"], row.get("junction_contrast"), flush=True)
            rows.append(row)
    OUT.mkdir(parents=True, exist_ok=True)
    pd.DataFrame(rows).to_csv(OUT / "plausibility.csv", index=False)
    text = summarise(rows)
    (OUT / "summary.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
