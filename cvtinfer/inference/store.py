"""Fitted tree ensembles on disk, so that no process refits a library's model.

A *tree file* (``.trees.npz``, read with ``allow_pickle=False``) holds the arrays of every
:class:`~cvtinfer.inference.trees.TreeEnsemble` of one fitted model and a JSON header with the
format version, the model's *fingerprint* (a hash of the training table's content and of the
fit's settings) and a SHA-256 of the arrays. A file whose format, fingerprint or checksum does not
match is ignored (the model is refitted and the file rewritten), so a stale or corrupted file can
never give another model's answers.

Shipped libraries carry their tree file beside the CSV (``models/static.trees.npz``); a user's
library gets one beside its CSV when it is saved, and any other library one in the user cache
(:func:`tree_cache_dir`) the first time it is used.
"""

from __future__ import annotations

import hashlib
import json
import os
import zipfile
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from cvtinfer.errors import LibraryError
from cvtinfer.inference.trees import TreeEnsemble
from cvtinfer.io.atomic import atomic_path

__all__ = ["TREES_FORMAT", "fingerprint", "read_trees", "write_trees", "tree_cache_dir"]

#: Version of the tree-file layout; a file of another version is ignored.
TREES_FORMAT = 1
#: A tree file larger than this is not read (shipped ones are well under 1 MB).
MAX_TREE_FILE_BYTES = 256 << 20


def tree_cache_dir() -> Path:
    """Where tree files of libraries without their own are cached (beside the library cache)."""
    root = os.environ.get("CVTINFER_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "cvtinfer")
    return Path(root) / "trees"


def fingerprint(table, settings: Mapping[str, Any]) -> str:
    """Hash of a training table's content and of the fit settings (hex, 24 characters).

    Parameters
    ----------
    table : pandas.DataFrame
        The rows the model is fitted on.
    settings : mapping
        JSON-able fit settings (method, k, features, conditioning, seed ...).
    """
    import pandas as pd

    h = hashlib.sha256()
    h.update(json.dumps({"format": TREES_FORMAT, **settings}, sort_keys=True, default=str).encode())
    h.update(",".join(map(str, table.columns)).encode())
    h.update(pd.util.hash_pandas_object(table, index=False).to_numpy().tobytes())
    return h.hexdigest()[:24]


def _arrays_sha(arrays: Mapping[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(name.encode())
        h.update(str(a.dtype).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def write_trees(path: str | os.PathLike, trees: Mapping[str, TreeEnsemble], key: str) -> Path:
    """Write ``trees`` (name -> ensemble) with fingerprint ``key`` to ``path``, atomically."""
    arrays: dict[str, np.ndarray] = {}
    for name, tree in trees.items():
        arrays.update(tree.to_arrays(f"{name}."))
    header = {"format": TREES_FORMAT, "fingerprint": key, "names": sorted(trees), "sha256": _arrays_sha(arrays)}
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path, suffix=".npz") as tmp:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, header=np.array(json.dumps(header)), **arrays)
    return path


def read_trees(path: str | os.PathLike, key: str) -> dict[str, TreeEnsemble] | None:
    """The ensembles of a tree file if it is intact and belongs to fingerprint ``key``, else None.

    Read through the bounded reader (:func:`cvtinfer.io.untrusted.read_npz`): every member's
    declared size, dtype and shape are checked before it is decompressed.
    """
    from cvtinfer.errors import CvtinferError
    from cvtinfer.io.untrusted import ArraySpec, loads_json, read_npz

    path = Path(path)
    try:
        if not path.is_file() or path.stat().st_size > MAX_TREE_FILE_BYTES:
            return None
        arrays = read_npz(path, {"header": ArraySpec("U", (0,), 1, max_itemsize=4 << 20)},
                          other=ArraySpec("biuf", (1,), MAX_TREE_FILE_BYTES // 8), max_total=4 * MAX_TREE_FILE_BYTES,
                          what="tree file", error=LibraryError)
        header = loads_json(str(arrays.pop("header")), what="tree file header", error=LibraryError)
        if not isinstance(header, dict) or header.get("format") != TREES_FORMAT or header.get("fingerprint") != key:
            return None
        names = header.get("names")
        if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
            return None
        if _arrays_sha(arrays) != header.get("sha256"):
            return None
        return {n: TreeEnsemble.from_arrays(arrays, f"{n}.") for n in names}
    except (OSError, ValueError, KeyError, zipfile.BadZipFile, CvtinferError, EOFError):
        return None
