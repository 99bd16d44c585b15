"""Regenerate the shipped synthetic sample images and their ground truth (deterministic).

    python benchmarks/make_sample_data.py [--out sample_data]

Writes, for each synthetic tissue ``<name>``:

* ``<name>_raw.tif``      rendered junction stain, uint16 (``400 + 3000 * image``, clipped)
* ``<name>_labels.tif``   exact label image, uint16 (0 = junction band)
* ``<name>_skeleton.png`` one-pixel junction skeleton, 0/255
* ``<name>_truth.npz``    the exact network drawn (pixel coordinates, border flags)
* ``<name>_truth.json``   scene, p0, e, seed, rendering parameters, exact observables

and for the default tissue also ``synthetic_raw.tif`` etc. (the README quick start). The MIT-
licensed MDCK composite is copied from ``../shared/data/real`` when it is there.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import shutil
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
REAL = ROOT / ".." / "shared" / "data" / "real"

#: Length of the simulation unit (sqrt of the target area A0 = 1) in µm, for the physical scale.
UNIT_UM = 10.0

#: name -> (scene, p0, e, seed, rendering keywords)
TISSUES = {
    "synthetic": ("static", 3.85, 0.15, 11, dict(cell_diameter_px=24.0, snr=8.0, blur_px=1.0, seed=101)),
    "synthetic_fluid": ("static", 4.25, 0.0, 12, dict(cell_diameter_px=20.0, snr=10.0, blur_px=1.2, seed=102)),
}


def to_uint16(image: np.ndarray) -> np.ndarray:
    """The camera-like encoding of a rendered image (offset 400, gain 3000, clipped)."""
    return np.clip(np.rint(400.0 + 3000.0 * image), 0, 65535).astype(np.uint16)


def make(name: str, out: Path) -> dict:
    import cv2
    import tifffile

    import sim
    from cvtinfer.geometry.network import Network
    from cvtinfer.observables.summary import measure
    from cvtinfer.front.render import render_network

    scene_name, p0, e, seed, kw = TISSUES[name]
    scene = sim.scenes.get(scene_name, p0=p0, e=e, seed=seed)
    tissue = sim.simulate(scene)
    net = Network.from_tissue(tissue)
    r = render_network(net, **kw)
    tifffile.imwrite(out / f"{name}_raw.tif", to_uint16(r.image), compression="zlib")
    tifffile.imwrite(out / f"{name}_labels.tif", r.labels.astype(np.uint16), compression="zlib")
    cv2.imwrite(str(out / f"{name}_skeleton.png"), r.skeleton.astype(np.uint8) * 255)
    r.network.save(out / f"{name}_truth.npz")
    truth = {
        "tissue": name,
        "scene": scene_name,
        "p0": p0,
        "e": e,
        "seed": seed,
        "n_cells_simulated": int(net.n_cells),
        "scene_hash": scene.hash(),
        "render": {k: v for k, v in r.meta.items() if k != "source"},
        # The simulation's length unit is the unstretched cell's sqrt(A0); calling it 10 µm gives
        # an unstretched (reference) cell area of 100 µm² and this pixel size:
        "pixel_size_um": UNIT_UM / r.scale,
        "reference_area_um2": UNIT_UM**2,
        "raw_encoding": "uint16 = round(400 + 3000 * rendered image), clipped to [0, 65535]",
        "observables_image": measure(r.network),
        "observables_periodic": measure(net),
        "files": [f"{name}_raw.tif", f"{name}_labels.tif", f"{name}_skeleton.png", f"{name}_truth.npz"],
    }
    (out / f"{name}_truth.json").write_text(json.dumps(truth, indent=2, sort_keys=False) + "\n")
    return truth


def copy_mdck(out: Path) -> bool:
    src = REAL / "armengol2023_mdck" / "scripts" / "Example" / "Image.tif"
    if not src.is_file():
        return False
    shutil.copyfile(src, out / "mdck_composite.tif")
    return True


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "sample_data")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    for name in TISSUES:
        t = make(name, args.out)
        o = t["observables_image"]
        print(f"{name}: p0={t['p0']} e={t['e']}  {o['n_cells']} cells  <p>={o['mean_p']:.4f}  "
              f"P(6)={o['p6']:.3f}  Delta_CVT={o['delta_cvt']:.4f}")
    print("mdck_composite.tif:", "copied" if copy_mdck(args.out) else "source not found, skipped")
    total = 0
    for f in sorted(args.out.iterdir()):
        if f.is_file() and not f.name.startswith(("_", ".")):
            total += f.stat().st_size
            print(f"  {f.name:32s} {f.stat().st_size / 1024:8.1f} KiB  sha256 {hashlib.sha256(f.read_bytes()).hexdigest()[:16]}")
    print(f"total {total / 1024 / 1024:.2f} MiB")


if __name__ == "__main__":
    main()
