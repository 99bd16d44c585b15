"""Test-session settings shared by the whole suite."""

import json
import os
from pathlib import Path

import pytest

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


@pytest.fixture(scope="session")
def small_library(tmp_path_factory):
    """The first 300 image-view rows of the tracked static library (kNN model), with a card whose
    checksum matches them: a small real library for reader and card tests."""
    import pandas as pd

    from cvtinfer.inference.card import file_sha256

    src = Path(__file__).resolve().parents[1] / "models" / "static.csv"
    assert src.exists(), "the tracked shipped library models/static.csv is missing"
    p = tmp_path_factory.mktemp("lib") / "lib.csv"
    t = pd.read_csv(src)
    t[t["view"] != "exact"].head(300).to_csv(p, index=False)
    card = json.loads(src.with_suffix(".json").read_text())
    card["inference"]["method"] = "knn"
    card["csv_sha256"] = file_sha256(p)
    p.with_suffix(".json").write_text(json.dumps(card))
    return p
