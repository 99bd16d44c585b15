"""Does the width of a label image's junction band change what the front end measures?

Held-out heterogeneous tissues of ``benchmarks/heldout_tissues.py`` (same scene, seed, microscope
and field of view) are rendered again with junction bands of 1, 1.5, 2.2 and 3 px, and each
render's exact label image is measured as a user's would be (``kind="labels"``). Before the
front end's wide-gap fix, the 2.5-3 px images of polydisperse tissues often failed ("no cell is
eligible for Δ_CVT"); this shows what they read now, against the exact network's values.

Run: ``python benchmarks/label_band_check.py [--tissues 10,37,39,41,5,6]``; writes
``benchmarks/results/realtissue/label_band_check.csv``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
WIDTHS = (1.0, 1.5, 2.2, 3.0)
KEYS = ("n_cells", "mean_p", "var_p", "delta_cvt", "p6")


def one(i: int) -> list[dict]:
    """The exact network's and every band width's label-image observables of heterogeneous tissue ``i``."""
    import heldout_tissues as h
    import sim

    from cvtinfer.calibration.views import field_window
    from cvtinfer.errors import CvtinferError
    from cvtinfer.front.measurement import measure_image
    from cvtinfer.front.render import render_network
    from cvtinfer.geometry.network import Network
    from cvtinfer.observables.summary import measure

    kind = "heterogeneous"
    rng = np.random.default_rng([h.SETS.index(kind), i, 20261215])  # the draws of heldout_tissues.one
    scene, truth = h._scene(kind, i, rng)
    net = Network.from_tissue(sim.simulate(scene))
    micro = h._microscope(rng)
    micro["field"] = float(rng.uniform(0.25, 1.0))
    window = field_window(net, micro["field"], int(rng.integers(2**31)))
    seed = int(rng.integers(2**31))
    exact = measure(net)
    base = {"i": i, "p0_eff": truth["p0_eff"], "sigma_area": truth["sigma_area"],
            "cell_diameter_px": micro["cell_diameter_px"]}
    rows = [{**base, "junction_width_px": 0.0, "source": "exact network", **{k: exact[k] for k in KEYS}}]
    for jw in WIDTHS:
        render = {k: v for k, v in micro.items() if k != "field"} | {"junction_width_px": jw}
        labels = render_network(net, **render, seed=seed, window=window).labels
        try:
            obs = measure_image(labels, kind="labels").observables
            rows.append({**base, "junction_width_px": jw, "source": "labels", **{k: obs[k] for k in KEYS}})
        except CvtinferError as exc:
            rows.append({**base, "junction_width_px": jw, "source": "labels", "error": str(exc)[:120]})
    return rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tissues", default="10,37,39,41,5,6")
    a = ap.parse_args(argv)
    df = pd.DataFrame([r for i in map(int, a.tissues.split(",")) for r in one(i)])
    out = HERE / "results" / "realtissue" / "label_band_check.csv"
    df.to_csv(out, index=False)
    pd.set_option("display.width", 200)
    print(df.round(4).to_string(index=False))
    lab = df[df["source"] == "labels"]
    spread = lab.groupby("i")[["mean_p", "delta_cvt"]].agg(lambda x: x.max() - x.min())
    print(f"\nacross band widths {WIDTHS}: range of <p> per tissue {spread['mean_p'].round(4).tolist()}, "
          f"of Δ_CVT {spread['delta_cvt'].round(4).tolist()}; failed: {int(lab.get('error', pd.Series()).notna().sum())}")


if __name__ == "__main__":
    main()
