"""The cell-diameter estimate's autocorrelation FFT, unpadded (before) against padded to a fast size (now).

    python benchmarks/bench_diameter_fft.py [--n 160]

Renders ``--n`` vertex-model tissues with random microscopes (cell diameter 10-40 px, blur,
junction width, SNR), and on each image runs the estimate both ways side by side: the FFT of
numpy at the padded size ``(h + rmax, w + rmax)`` (the code before commit b744c50) and
:func:`cvtinfer.front.segmentation.estimate_cell_diameter` (``scipy.fft`` at the next fast size).
Prints how many diameters agree and the CPU-time ratio of the whole estimate (ridge filter
included); writes ``benchmarks/results/speed/diameter_fft.md``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

OUT = Path(__file__).resolve().parent / "results" / "speed" / "diameter_fft.md"


def before(image: np.ndarray) -> float:
    """The estimate as it was: numpy's FFT at the padded size, otherwise the same code."""
    from cvtinfer.front import segmentation as S

    x = S._normalise(np.asarray(image, dtype=np.float32))
    h, w = x.shape
    rmax = int(min(256, min(h, w) // 2))
    ridge = S._ridge(x, 1.5)
    r = ridge - ridge.mean()
    shape = (h + rmax, w + rmax)
    ac = np.fft.irfft2(np.abs(np.fft.rfft2(r, s=shape)) ** 2, s=shape)
    win = np.concatenate([ac[: rmax + 1], ac[-rmax:]], axis=0)
    win = np.fft.fftshift(np.concatenate([win[:, : rmax + 1], win[:, -rmax:]], axis=1), axes=(0, 1))
    yy, xx = np.ogrid[-rmax:rmax + 1, -rmax:rmax + 1]
    rad = np.sqrt(yy * yy + xx * xx)
    sel = rad < rmax
    ri = np.round(rad[sel]).astype(np.int64)
    prof = np.bincount(ri, win[sel], rmax + 1) / np.maximum(np.bincount(ri, minlength=rmax + 1), 1)
    if not prof[0] > 0:
        return float(np.clip(min(h, w) / 8, 4, min(h, w) / 2))
    prof = np.convolve(prof / prof[0], np.ones(3) / 3.0, mode="same")
    d = np.diff(prof[1:])
    mins = np.flatnonzero((d[:-1] < 0) & (d[1:] >= 0)) + 2
    if mins.size == 0:
        return float(np.clip(min(h, w) / 8, 4, min(h, w) / 2))
    m0 = int(mins[0])
    return float(np.clip(m0 + int(np.argmax(prof[m0:min(rmax, 4 * m0 + 1)])), 4, min(h, w) / 2))


def main(argv=None) -> None:
    import sim
    from cvtinfer.front.render import render_network
    from cvtinfer.front.segmentation import estimate_cell_diameter
    from cvtinfer.geometry.network import Network

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=160)
    n = ap.parse_args(argv).n
    rng = np.random.default_rng(0)
    nets = [Network.from_tissue(sim.simulate(sim.scenes.get("static", p0, 0.2, s)))
            for p0, s in ((3.7, 1), (4.0, 2), (4.6, 3), (5.5, 4))]
    same, t_before, t_now = 0, 0.0, 0.0
    for k in range(n):
        im = render_network(nets[k % 4], cell_diameter_px=float(rng.uniform(10, 40)),
                            blur_px=float(rng.uniform(0.7, 2.5)), junction_width_px=float(rng.uniform(1, 3)),
                            snr=float(rng.uniform(3, 20)), seed=k).image
        t0 = time.process_time()
        a = before(im)
        t1 = time.process_time()
        b = estimate_cell_diameter(im)
        t2 = time.process_time()
        t_before += t1 - t0
        t_now += t2 - t1
        same += a == b
    lines = ["# Cell-diameter estimate: numpy FFT at the padded size vs scipy.fft at the next fast size", "",
             f"`python benchmarks/bench_diameter_fft.py --n {n}` (side by side on each image, CPU time).", "",
             f"* the same diameter on {same} of {n} rendered images;",
             f"* CPU per image: {1e3 * t_before / n:.1f} ms before, {1e3 * t_now / n:.1f} ms now "
             f"(ratio {t_now / t_before:.2f}, ridge filter included).", ""]
    OUT.write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
