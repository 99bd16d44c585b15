"""Model cards: the JSON that travels with a library table (provenance, checksum, calibration)."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from cvtinfer.io.atomic import atomic_path

__all__ = ["card_path", "file_sha256", "write_card"]


def file_sha256(path: str | os.PathLike) -> str:
    """SHA-256 of a file's bytes (hex)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def card_path(library_csv: str | os.PathLike) -> Path:
    """The model card (JSON) that belongs to a library CSV."""
    p = Path(library_csv)
    return p.with_suffix(".json")


def write_card(path: str | os.PathLike, card: Mapping[str, Any]) -> Path:
    """Write a model card atomically (JSON, sorted keys, NaN/inf refused)."""
    with atomic_path(path) as tmp:
        Path(tmp).write_text(json.dumps(card, indent=1, sort_keys=True, allow_nan=False, default=_plain) + "\n")
    return Path(path)


def _plain(v):
    if isinstance(v, (np.floating, np.integer, np.bool_)):
        return v.item()
    return v
