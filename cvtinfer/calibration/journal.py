"""The journal of a library being built: one line per finished job, appended in one write,
so a killed run loses only the jobs in flight and ``--resume`` continues it."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any, Mapping

__all__ = ["JOURNAL_SUFFIX", "JOURNAL_FORMAT", "journal_path", "append_line", "read_journal", "drop_torn_tail"]

JOURNAL_SUFFIX = ".partial.jsonl"
JOURNAL_FORMAT = 1


def journal_path(out: str | os.PathLike) -> Path:
    """The journal that collects finished jobs of a library being built at ``out``."""
    out = Path(out)
    return out.with_name(out.name + JOURNAL_SUFFIX)


def _line_check(record: Mapping[str, Any]) -> str:
    """Checksum of a journal record, over the exact JSON text it is written as."""
    return hashlib.sha256(json.dumps(record, allow_nan=True).encode()).hexdigest()[:16]


def append_line(path: Path, record: Mapping[str, Any]) -> None:
    record = {**record, "check": _line_check(record)}  # a bit flip that still parses is caught
    line = (json.dumps(record, allow_nan=True) + "\n").encode()  # key order = column order
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        os.write(fd, line)  # one write of one line: a kill leaves it whole or absent
        os.fsync(fd)
    finally:
        os.close(fd)


def read_journal(path: str | os.PathLike) -> tuple[dict | None, dict[tuple, dict]]:
    """Header and finished jobs (by key) of a journal.

    A torn last line is ignored, and so is a line whose checksum does not match its content
    (its job is simply run again on resume). Lines without a checksum are accepted.
    """
    path = Path(path)
    header, done = None, {}
    if not path.exists():
        return header, done
    with open(path, "rb") as fh:
        for raw in fh:
            if not raw.endswith(b"\n"):
                break  # torn by a kill
            try:
                rec = json.loads(raw)
            except json.JSONDecodeError:
                continue
            if not isinstance(rec, dict):
                continue
            check = rec.pop("check", None)
            if check is not None and check != _line_check(rec):
                continue  # corrupted on disk: redo that job rather than trust it
            if "header" in rec:
                header = rec["header"]
            elif "key" in rec:
                done[tuple(rec["key"])] = rec
    return header, done


def drop_torn_tail(path: Path) -> None:
    """Cut a journal back to its last complete line (a kill may have torn the last write)."""
    if not path.exists():
        return
    data = path.read_bytes()
    end = data.rfind(b"\n") + 1
    if end < len(data):
        with open(path, "r+b") as fh:
            fh.truncate(end)
