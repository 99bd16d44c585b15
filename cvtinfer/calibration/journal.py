"""The journal of a library being built: one line per finished job, appended in one write,
so a killed run loses only the jobs in flight and ``--resume`` continues it.

A journal belongs to one *run*: a scene's protocol (:meth:`sim.Scene.protocol_hash`), its name,
the grid (or the design's hash), the measurement views and the software versions, written as the
header on the first line. The run's identity (a hash of that header) is written into every line, and every line
carries a checksum of its own text. On resume a journal is used only if it proves that it
belongs to this run:

* its first line is an intact header equal to this run's header; otherwise the whole journal is
  refused (:class:`~cvtinfer.errors.LibraryError`), never partly used -- one flipped bit in a
  header once let the rows of a ``quench`` run into a ``static`` library;
* an intact job line (checksum matches) of another run, of a grid point this run does not
  have, or holding rows of another protocol or view refuses the whole journal too;
* a damaged job line (torn, not JSON, checksum wrong or missing) proves nothing and is not
  used: its job is run again, so the resumed table is still byte-identical.

The journal is created when the first job finishes (a run that fails to start, e.g. on a bad
``--scheduler``, leaves none), as a temporary file renamed into place.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any, Iterable, Mapping

from cvtinfer.errors import CvtinferError, LibraryError
from cvtinfer.io.atomic import atomic_path
from cvtinfer.io.untrusted import limit, loads_json

__all__ = ["JOURNAL_SUFFIX", "JOURNAL_FORMAT", "Journal", "journal_path", "journal_header", "read_journal", "run_identity"]

JOURNAL_SUFFIX = ".partial.jsonl"
JOURNAL_FORMAT = 2  # 2: run identity in every line, header required


def journal_path(out: str | os.PathLike) -> Path:
    """The journal that collects finished jobs of a library being built at ``out``."""
    out = Path(out)
    return out.with_name(out.name + JOURNAL_SUFFIX)


def run_identity(header: Mapping[str, Any]) -> str:
    """The identity of a run: a hash of its header (protocol, scene, grid, views, versions)."""
    return hashlib.sha256(json.dumps(header, sort_keys=True, allow_nan=False).encode()).hexdigest()[:16]


def _identity_or_none(header: Mapping[str, Any]) -> str | None:
    try:
        return run_identity(header)
    except (TypeError, ValueError):  # NaN or odd values: not a header this code wrote
        return None


def _line_check(record: Mapping[str, Any]) -> str:
    """Checksum of a journal record, over the exact JSON text it is written as."""
    return hashlib.sha256(json.dumps(record, allow_nan=True).encode()).hexdigest()[:16]


def _encode(record: Mapping[str, Any]) -> bytes:
    record = {**record, "check": _line_check(record)}  # a bit flip that still parses is caught
    return (json.dumps(record, allow_nan=True) + "\n").encode()  # key order = column order


def _decode(raw: bytes) -> dict | None:
    """An intact record (its checksum matches), or None for a damaged line."""
    if not raw:
        return None
    try:
        rec = loads_json(raw, what="journal line")
    except CvtinferError:
        return None
    if not isinstance(rec, dict):
        return None
    check = rec.pop("check", None)
    return rec if check is not None and check == _line_check(rec) else None


class Journal:
    """The journal of one run of :func:`~cvtinfer.calibration.build.calibrate`.

    Parameters
    ----------
    path : str or os.PathLike
        The journal file (:func:`journal_path` of the library).
    header : mapping
        What identifies the run: ``format``, ``scene``, ``protocol_hash``, ``p0``, ``e``,
        ``seeds``, ``views`` (a list of view dicts) and the versions.
    """

    def __init__(self, path: str | os.PathLike, header: Mapping[str, Any]):
        self.path = Path(path)
        self.header = json.loads(json.dumps(dict(header)))  # as it reads back (tuples -> lists)
        self.run = run_identity(self.header)
        self.damaged = 0  # damaged job lines skipped by the last resume()

    def exists(self) -> bool:
        """True when a journal file is there."""
        return self.path.exists()

    def start(self) -> None:
        """Begin a fresh journal holding only this run's header (replacing any journal there)."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(self.path) as tmp:
            Path(tmp).write_bytes(_encode({"header": self.header, "run": self.run}))

    def append(self, result: Mapping[str, Any]) -> None:
        """Add one finished job (``{"key": [p0, e, seed], "rows": [...], ...}``), tied to this run."""
        line = _encode({"run": self.run, **result})
        fd = os.open(self.path, os.O_WRONLY | os.O_APPEND)
        try:
            os.write(fd, line)  # one write of one line: a kill leaves it whole or absent
            os.fsync(fd)
        finally:
            os.close(fd)

    def resume(self, jobs: Mapping[tuple, Iterable[str]]) -> dict[tuple, dict]:
        """The finished jobs recorded for this run, by key.

        Parameters
        ----------
        jobs : mapping
            The job keys of this run (grid or design) -> the names of the views that job measures.

        Raises
        ------
        LibraryError
            If the journal cannot prove it belongs to this run (see the module docstring).
        """
        views_of = {tuple(k): set(v) for k, v in jobs.items()}
        where = self.path
        lines = self._lines()
        head = _decode(next(lines, b""))
        header = head.get("header") if head is not None else None
        if not isinstance(header, dict) or head.get("run") != _identity_or_none(header):
            raise LibraryError("its first line is not an intact journal header, so it cannot be tied to this "
                               "run; rerun without --resume to start over", path=where)
        if header != self.header:
            diff = sorted(str(k) for k in set(header) | set(self.header) if header.get(k) != self.header.get(k))
            raise LibraryError(f"journal is from a different grid, scene or software (it differs in "
                               f"{', '.join(diff)}); rerun without --resume to start over", path=where)
        done: dict[tuple, dict] = {}
        self.damaged = 0
        for n, raw in enumerate(lines, start=2):
            rec = _decode(raw)
            if rec is None:
                self.damaged += 1
                continue
            problem = self._foreign(rec, views_of)
            if problem:
                raise LibraryError(f"line {n} {problem}; the journal mixes runs and is not used; "
                                   "rerun without --resume to start over", path=where)
            done[tuple(rec["key"])] = rec
        if self._end < self.path.stat().st_size:  # taken over: cut a line torn by a kill, appends start clean
            with open(self.path, "r+b") as fh:
                fh.truncate(self._end)
        return done

    def _lines(self):
        """The journal's complete lines, streamed; each at most CVTINFER_MAX_JSON bytes read.

        A longer line is skipped (yielded as ``b""``, a damaged line); a last line without its
        newline (torn by a kill) is not yielded. ``self._end`` is then the offset after the last
        complete line.
        """
        bound = limit("CVTINFER_MAX_JSON")
        self._end = 0
        with open(self.path, "rb") as fh:
            while True:
                raw = fh.readline(bound + 1)
                if raw.endswith(b"\n"):
                    self._end = fh.tell()
                    yield raw
                    continue
                if len(raw) <= bound:
                    return  # end of file, or a torn last line
                while raw and not raw.endswith(b"\n"):  # an overlong line: skip to its end
                    raw = fh.readline(1 << 20)
                if not raw:
                    return
                self._end = fh.tell()
                yield b""

    def _foreign(self, rec: dict, views_of: Mapping[tuple, set]) -> str | None:
        """Why an intact record does not belong to this run (None when it does)."""
        if rec.get("run") != self.run:
            return f"belongs to another run ({str(rec.get('run'))[:16]!r}, this run is {self.run!r})"
        key = rec.get("key")
        if not isinstance(key, list) or tuple(key) not in views_of:
            return f"is tissue {key!r}, which this run's grid or design does not have"
        rows = rec.get("rows")
        if not isinstance(rows, list):
            return "holds no list of rows"
        views = views_of[tuple(key)]
        for row in rows:
            if not isinstance(row, dict) or row.get("protocol_hash") != self.header["protocol_hash"] \
                    or row.get("view") not in views:
                return "holds a row of another protocol or view"
        return None


def journal_header(path: str | os.PathLike) -> dict | None:
    """The header of a journal (its first line), without reading its records; None when the
    journal is absent or its first line is not an intact header."""
    path = Path(path)
    if not path.exists():
        return None
    head = _decode(next(Journal(path, {})._lines(), b""))
    header = head.get("header") if head is not None else None
    return header if isinstance(header, dict) else None


def read_journal(path: str | os.PathLike) -> tuple[dict | None, dict[tuple, dict]]:
    """Header and intact job records (by key) of a journal, without checking which run they belong to.

    For inspection and tests; :meth:`Journal.resume` is what ``--resume`` uses.
    """
    path = Path(path)
    if not path.exists():
        return None, {}
    header, done = None, {}
    for raw in Journal(path, {})._lines():
        rec = _decode(raw)
        if rec is None:
            continue
        if "header" in rec:
            header = rec["header"]
        elif "key" in rec:
            done[tuple(rec["key"])] = rec
    return header, done
