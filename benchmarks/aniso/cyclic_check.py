"""The anisotropic cyclic stretch against its documented meaning, on the cyclic scene itself.

For a fluid (p0 = 4.5) cycled with peaks ``(1 + e)(1 + e_aniso)``, ``(1 + e)/(1 + e_aniso)``
(e = 0.2), the felt areal stretch is claimed to be the isotropic cyclic one, ``sqrt(1 + e)``: the
relaxed ⟨p⟩ should sit at ``p0 / sqrt(1 + e)`` whatever ``e_aniso``. For a solid the image, taken
unstretched, shows the cells' response to the felt anisotropy: elongated *across* the stretch
axis (axis near 90°). Prints one row per run and writes ``benchmarks/results/aniso/cyclic_check.csv``.

Run: ``python benchmarks/aniso/cyclic_check.py [--cycles 3000]`` (the cyclic scene's default duration).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import pandas as pd

import sim

OUT = Path(__file__).resolve().parents[2] / "benchmarks" / "results" / "aniso"


def main(argv=None) -> pd.DataFrame:
    from cvtinfer.observables.summary import measure

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=3000)
    args = ap.parse_args(argv)
    rows = []
    for p0, label in ((4.5, "fluid"), (3.65, "solid")):
        for a in (0.0, 0.1, 0.2):
            s = sim.scenes.aniso_cyclic(p0=p0, e=0.2, e_aniso=a, seed=11, cycles=args.cycles)
            o = measure(sim.simulate(s), extended=False)
            rows.append({"tissue": label, "p0": p0, "e": 0.2, "e_aniso": a, "cycles": args.cycles,
                         "mean_p": o["mean_p"], "felt_prediction": p0 / math.sqrt(1.2), "e_eff": s.meaning().e_eff,
                         "elong_order": o["elong_order"], "elong_axis_deg": o["elong_axis_deg"],
                         "shape_log_ratio": o["shape_log_ratio"]})
            print({k: round(v, 4) if isinstance(v, float) else v for k, v in rows[-1].items()}, flush=True)
    df = pd.DataFrame(rows)
    OUT.mkdir(parents=True, exist_ok=True)
    df.to_csv(OUT / "cyclic_check.csv", index=False)
    return df


if __name__ == "__main__":
    main()
