"""Sample images shipped with cvtinfer (see README.md in this folder for provenance)."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

__all__ = ["path", "names"]


def path(name: str) -> Path:
    """Absolute path of the shipped sample file ``name``.

    Raises
    ------
    FileNotFoundError
        If no such sample is shipped; the message lists the ones that are.
    """
    p = Path(str(resources.files(__name__).joinpath(name)))
    if not p.is_file():
        raise FileNotFoundError(f"no sample named {name!r}; shipped samples: {', '.join(names())}")
    return p


def names() -> list[str]:
    """Names of the shipped sample files."""
    root = resources.files(__name__)
    return sorted(p.name for p in root.iterdir() if p.is_file() and not p.name.startswith(("_", ".")))
