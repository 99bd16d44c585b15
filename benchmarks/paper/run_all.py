"""Regenerate every paper figure and table under benchmarks/results/paper/.

Runs, in order: the analytic n-gon numbers, Fig. 1 + S1 (unstretched sweep), Fig. 2
(cyclic sweep), Fig. 3, Fig. S2 (needs the cyclic and unstretched networks), Fig. S3 (static
sweep), Fig. S4 (quench sweep) and the cyclic/static equivalence. Sweeps are cached as CSV,
so a second run only re-plots.

Run: ``python benchmarks/paper/run_all.py [--quick] [--workers 2] [--plot-only]``
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import analytic_ngon  # noqa: E402
import cyclic_static_equivalence  # noqa: E402
import fig1_unstretched  # noqa: E402
import fig2_cyclic  # noqa: E402
import fig3_disorder  # noqa: E402
import figS2_eq_steepness  # noqa: E402
import figS3_static  # noqa: E402
import figS4_quench  # noqa: E402

SCRIPTS = (fig1_unstretched, fig2_cyclic, fig3_disorder, figS2_eq_steepness, figS3_static,
           figS4_quench, cyclic_static_equivalence)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    status = analytic_ngon.main([])
    for module in SCRIPTS:
        print(f"\n=== {module.__name__} ===", flush=True)
        t0 = time.perf_counter()
        status |= module.main(list(argv))
        print(f"=== {module.__name__}: {time.perf_counter() - t0:.1f} s", flush=True)
    return status


if __name__ == "__main__":
    raise SystemExit(main())
