"""Regenerate every paper figure and table under benchmarks/results/paper/.

Runs, in order: the analytic n-gon numbers, Fig. 1 + S1 (unstretched sweep), Fig. 2
(cyclic sweep), Fig. 3, Fig. S2 (needs the cyclic and unstretched networks), Fig. S3 (static
sweep), Fig. S4 (quench sweep), the cyclic/static equivalence, then the checks of issue 16 with
8 preparations per point: the shear modulus G(p0) (``rigidity_curve``), claims (a)-(g)
(``claim_*``) and the re-check of this page's claims (``recheck``). Sweeps are cached as CSV,
so a second run only re-plots. ``--only NAME[,NAME]`` runs some scripts (module names).

Run: ``python benchmarks/paper/run_all.py [--quick] [--workers 2] [--plot-only]``
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import analytic_ngon  # noqa: E402
import claim_a_stretch_stiffens  # noqa: E402
import claim_b_eq_tracks_evm  # noqa: E402
import claim_c_quench_rate  # noqa: E402
import claim_d_p6_threshold  # noqa: E402
import claim_e_var_p_full_range  # noqa: E402
import claim_f_quench_depth  # noqa: E402
import claim_g_mean_field  # noqa: E402
import cyclic_static_equivalence  # noqa: E402
import fig1_unstretched  # noqa: E402
import fig2_cyclic  # noqa: E402
import fig3_disorder  # noqa: E402
import figS2_eq_steepness  # noqa: E402
import figS3_static  # noqa: E402
import figS4_quench  # noqa: E402
import recheck  # noqa: E402
import rigidity_curve  # noqa: E402

SCRIPTS = (fig1_unstretched, fig2_cyclic, fig3_disorder, figS2_eq_steepness, figS3_static,
           figS4_quench, cyclic_static_equivalence,
           rigidity_curve, claim_a_stretch_stiffens, claim_b_eq_tracks_evm, claim_c_quench_rate,
           claim_d_p6_threshold, claim_e_var_p_full_range, claim_f_quench_depth, claim_g_mean_field, recheck)


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    only = None
    if "--only" in argv:
        i = argv.index("--only")
        only = set(argv[i + 1].split(","))
        del argv[i:i + 2]
        unknown = only - {m.__name__ for m in SCRIPTS} - {"analytic_ngon"}
        if unknown:
            print(f"run_all: unknown script(s) {', '.join(sorted(unknown))}; valid: "
                  f"{', '.join(['analytic_ngon'] + [m.__name__ for m in SCRIPTS])}", file=sys.stderr)
            return 2
    status = analytic_ngon.main([]) if only is None or "analytic_ngon" in only else 0
    for module in SCRIPTS:
        if only is not None and module.__name__ not in only:
            continue
        print(f"\n=== {module.__name__} ===", flush=True)
        t0 = time.perf_counter()
        status |= module.main(list(argv))
        print(f"=== {module.__name__}: {time.perf_counter() - t0:.1f} s", flush=True)
    return status


if __name__ == "__main__":
    raise SystemExit(main())
