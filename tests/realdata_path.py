"""Where the shared real micrographs are (``$CVTINFER_REAL_DATA`` or ``../shared/data/real``), or None."""

from __future__ import annotations

import os
from pathlib import Path


def real_root() -> Path | None:
    """The real-data folder, or None when it is absent (tests that need it skip)."""
    env = os.environ.get("CVTINFER_REAL_DATA")
    cands = [Path(env)] if env else []
    here = Path(__file__).resolve()
    cands += [here.parents[k] / ".." / "shared" / "data" / "real" for k in (1, 2)]
    for c in cands:
        if c.is_dir():
            return c.resolve()
    return None
