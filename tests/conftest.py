"""Test-session settings shared by the whole suite."""

import os

# One thread per native pool: the suite runs on 2 shared cores, and OpenMP pools (scikit-learn's
# histogram gradient boosting, numba's parallel mode, BLAS) spin-wait badly when oversubscribed.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
os.environ.setdefault("MPLBACKEND", "Agg")
