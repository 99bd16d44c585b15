"""One image's output files as a set that is committed whole: never a mix of two runs.

An analysis writes six to eight files per image (``<stem>.json``, ``<stem>_cells.csv`` …) next
to each other in the output folder, where users and Fiji expect them. A rename is atomic for
one file only, so the set is committed like a small journal:

1. every file is written into a private, hidden staging folder
   ``<out>/.<stem>.<token>.cvtinfer-staging/`` (same file system, so the final moves are renames);
2. holding the output folder's lock (:func:`fcntl.flock` on the folder itself), a
   ``COMMIT`` file listing the set is written into the staging folder — from then on the set
   *will* be installed — and the files are renamed into place, the ``<stem>.json`` last;
   files of an earlier set of the same stem that the new set lacks are removed;
3. the staging folder is removed.

A process killed during step 2 leaves a staging folder with its ``COMMIT``: the next writer to
that folder (any ``cvtinfer analyze --out`` there, or :func:`recover`) finishes the renames
before it does anything else, so the set is completed, not mixed. A staging folder without
``COMMIT`` is an unfinished write; it is removed once its process is gone. Two runs writing
the same folder at once commit one after the other: the later set wins, whole.

The JSON lists the other files of its set with their SHA-256 (``outputs``), so
:func:`verify_set` can tell a complete set from a mixed or partial one (``--resume`` uses it).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import secrets
import shutil
import socket
from pathlib import Path
from typing import Iterable, Iterator

__all__ = ["STAGING_SUFFIX", "staging_folder", "commit_set", "recover", "verify_set", "folder_lock", "file_sha256"]

#: Ending of the hidden staging folders in an output folder.
STAGING_SUFFIX = ".cvtinfer-staging"
_COMMIT = "COMMIT"
_OWNER = "OWNER"


def file_sha256(path: str | os.PathLike) -> str:
    """SHA-256 of a file's bytes, as hex."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _staging_folders(out_dir: Path) -> list[Path]:
    return sorted(p for p in Path(out_dir).glob(f".*{STAGING_SUFFIX}") if p.is_dir())


@contextlib.contextmanager
def folder_lock(out_dir: str | os.PathLike, *, shared: bool = False) -> Iterator[None]:
    """Hold the output folder's lock (exclusive, or shared for readers) for the ``with`` block.

    Uses :func:`fcntl.flock` on the folder itself (no lock file is left behind); the lock goes
    with the process, so a killed writer never leaves the folder locked. Where ``fcntl`` is
    missing (Windows) this does nothing, and concurrent writers to one folder are not serialised.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    try:
        import fcntl
    except ImportError:  # pragma: no cover - Windows
        yield
        return
    fd = os.open(out_dir, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_SH if shared else fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)


@contextlib.contextmanager
def staging_folder(out_dir: str | os.PathLike, stem: str) -> Iterator[Path]:
    """A private folder to write one set into; removed on error (and after :func:`commit_set`)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    folder = out_dir / f".{stem}.{secrets.token_hex(6)}{STAGING_SUFFIX}"
    folder.mkdir()
    (folder / _OWNER).write_text(json.dumps({"pid": os.getpid(), "host": socket.gethostname()}))
    try:
        yield folder
    except BaseException:
        shutil.rmtree(folder, ignore_errors=True)
        raise
    shutil.rmtree(folder, ignore_errors=True)  # nothing left after a commit; anything else is garbage


def _between_renames() -> None:
    """Called between the renames of a commit (a hook for the kill tests; does nothing)."""


def commit_set(staged: Path, out_dir: str | os.PathLike, names: Iterable[str], *, stale: Iterable[str] = (),
               last: str | None = None) -> None:
    """Install the files ``names`` of ``staged`` into ``out_dir`` as one set.

    Parameters
    ----------
    staged : pathlib.Path
        A folder from :func:`staging_folder` holding every file of ``names``.
    out_dir : str or os.PathLike
    names : iterable of str
        File names of the set.
    stale : iterable of str
        Names of files an earlier set of this stem may have left that the new set lacks
        (removed, so that no file of another run stays beside the new set).
    last : str, optional
        The name renamed last (the set's JSON, which lists the others).
    """
    out_dir = Path(out_dir)
    names = list(names)
    order = [n for n in names if n != last] + ([last] if last in names else [])
    with folder_lock(out_dir):
        _recover_locked(out_dir)
        tmp = staged / f".{_COMMIT}.tmp"
        tmp.write_text(json.dumps({"files": order, "stale": sorted(set(stale) - set(names))}))
        os.replace(tmp, staged / _COMMIT)
        _install(staged, out_dir)


def _install(staged: Path, out_dir: Path) -> None:
    """Finish the renames a ``COMMIT`` lists (idempotent: a file already moved is skipped)."""
    plan = json.loads((staged / _COMMIT).read_text())
    files = plan["files"]
    for name in files[:-1]:
        src = staged / name
        if src.exists():
            os.replace(src, out_dir / name)
            _between_renames()
    for name in plan.get("stale", []):
        with contextlib.suppress(FileNotFoundError):
            (out_dir / name).unlink()
    if files and (staged / files[-1]).exists():
        os.replace(staged / files[-1], out_dir / files[-1])
    shutil.rmtree(staged, ignore_errors=True)


def recover(out_dir: str | os.PathLike) -> dict:
    """Complete the commits that a killed writer left half-done; drop abandoned staging folders.

    Returns
    -------
    dict
        ``completed`` and ``removed``: the staging folders finished and deleted.
    """
    out_dir = Path(out_dir)
    if not out_dir.is_dir() or not _staging_folders(out_dir):
        return {"completed": [], "removed": []}
    with folder_lock(out_dir):
        return _recover_locked(out_dir)


def _recover_locked(out_dir: Path) -> dict:
    done: dict = {"completed": [], "removed": []}
    for folder in _staging_folders(out_dir):
        if (folder / _COMMIT).exists():  # its writer held the lock we hold now: it is gone
            _install(folder, out_dir)
            done["completed"].append(folder.name)
        elif _abandoned(folder):
            shutil.rmtree(folder, ignore_errors=True)
            done["removed"].append(folder.name)
    return done


def _abandoned(folder: Path) -> bool:
    """True when the process that made a staging folder no longer runs (on this host)."""
    try:
        owner = json.loads((folder / _OWNER).read_text())
        pid, host = int(owner["pid"]), str(owner["host"])
    except (OSError, ValueError, KeyError, TypeError):
        return True
    if host != socket.gethostname():
        return False  # another machine's writer: leave it alone
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except PermissionError:
        return False
    return False


def verify_set(json_path: str | os.PathLike) -> tuple[bool, str]:
    """Whether the set a ``<stem>.json`` lists is complete and all from the same run.

    Returns
    -------
    ok : bool
    reason : str
        What is missing or differs, when not ok.
    """
    json_path = Path(json_path)
    try:
        doc = json.loads(json_path.read_text())
    except FileNotFoundError:
        return False, f"{json_path.name} is missing"
    except (OSError, ValueError) as exc:
        return False, f"{json_path.name} is unreadable ({type(exc).__name__})"
    outputs = doc.get("outputs") if isinstance(doc, dict) else None
    if not isinstance(outputs, dict):
        return False, f"{json_path.name} lists no output set (written by an older cvtinfer)"
    for key, entry in outputs.items():
        try:
            f = json_path.parent / entry["file"]
            if not f.is_file():
                return False, f"{entry['file']} is missing"
            if file_sha256(f) != entry["sha256"]:
                return False, f"{entry['file']} is not the one {json_path.name} was written with"
        except (KeyError, TypeError):
            return False, f"{json_path.name}: malformed entry {key!r} in outputs"
    return True, ""
