"""Test-session settings shared by the whole suite."""

import os

# One thread per native pool: the suite runs on 2 shared cores, and OpenMP pools (scikit-learn's
# histogram gradient boosting, numba's parallel mode, BLAS) spin-wait badly when oversubscribed.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
os.environ.setdefault("MPLBACKEND", "Agg")

try:  # Hypothesis: no per-example deadline (2 shared cores make timings noisy) and a fixed
    # example sequence, so a CI run is reproducible; explore more with HYPOTHESIS_PROFILE=explore.
    from hypothesis import settings

    settings.register_profile("cvtinfer", deadline=None, derandomize=True)
    settings.register_profile("explore", deadline=None, max_examples=1000)
    settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "cvtinfer"))
except ImportError:  # pragma: no cover - hypothesis is a test extra
    pass
