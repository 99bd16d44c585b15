"""Cells followed from one frame to the next by the overlap of their labels."""

from __future__ import annotations

import numpy as np

__all__ = ["overlap_table", "match_frames"]


def overlap_table(prev: np.ndarray, curr: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pixel overlaps of the labels of two frames.

    Parameters
    ----------
    prev, curr : (H, W) ndarray of int
        Label images of the same field (0 = junction/background).

    Returns
    -------
    pairs : (K, 2) ndarray of int64
        ``(label in prev, label in curr)`` for every pair that shares pixels (both > 0).
    count : (K,) ndarray of int64
        Shared pixels of each pair.
    sizes : tuple of two ndarrays
        Pixel counts of every label of ``prev`` and of ``curr`` (index = label).

    Examples
    --------
    >>> a = np.array([[1, 1, 2, 2]]); b = np.array([[3, 3, 3, 4]])
    >>> pairs, count, _ = overlap_table(a, b)
    >>> pairs.tolist(), count.tolist()
    ([[1, 3], [2, 3], [2, 4]], [2, 1, 1])
    """
    prev = np.asarray(prev, dtype=np.int64)
    curr = np.asarray(curr, dtype=np.int64)
    if prev.shape != curr.shape:
        from cvtinfer.errors import InputError

        raise InputError(f"frames differ in size: {prev.shape} and {curr.shape}; a time-lapse needs one field of view")
    both = (prev > 0) & (curr > 0)
    a, b = prev[both], curr[both]
    nb = int(curr.max()) + 1
    key = a * nb + b
    uniq, count = np.unique(key, return_counts=True)
    pairs = np.stack([uniq // nb, uniq % nb], axis=1)
    sizes = (np.bincount(prev.ravel(), minlength=int(prev.max()) + 1),
             np.bincount(curr.ravel(), minlength=nb))
    return pairs, count.astype(np.int64), sizes  # type: ignore[return-value]


def match_frames(prev: np.ndarray, curr: np.ndarray, *, min_overlap: float = 0.5) -> dict:
    """Which cell of ``curr`` continues which cell of ``prev``, and which cells divided.

    A cell continues when the two share more than ``min_overlap`` of *each* one's area
    (a one-to-one match: a cell cannot continue two). A cell of ``prev`` divided when two
    unmatched-or-matched cells of ``curr`` lie mostly (> ``min_overlap`` of their area)
    inside it and together cover more than ``min_overlap`` of it.

    Parameters
    ----------
    prev, curr : (H, W) ndarray of int
        Label images (0 = junction/background).
    min_overlap : float, default 0.5

    Returns
    -------
    dict
        ``match``: {label in prev: label in curr}; ``divisions``: {label in prev:
        (daughter, daughter)} with the daughters' labels in ``curr``.

    Examples
    --------
    >>> a = np.array([[1, 1, 1, 1, 2, 2]]); b = np.array([[5, 5, 6, 6, 7, 7]])
    >>> m = match_frames(a, b)
    >>> m["match"], m["divisions"]
    ({2: 7}, {1: (5, 6)})
    """
    pairs, count, (size_p, size_c) = overlap_table(prev, curr)
    frac_p = count / np.maximum(size_p[pairs[:, 0]], 1)
    frac_c = count / np.maximum(size_c[pairs[:, 1]], 1)
    mutual = (frac_p > min_overlap) & (frac_c > min_overlap)
    match = {int(p): int(c) for p, c in pairs[mutual]}
    # daughters: curr cells lying mostly inside one prev cell
    inside = frac_c > min_overlap
    divisions: dict[int, tuple[int, int]] = {}
    for p in np.unique(pairs[inside, 0]):
        rows = np.flatnonzero(inside & (pairs[:, 0] == p))
        if rows.size < 2:
            continue
        best = rows[np.argsort(-count[rows])[:2]]
        if count[best].sum() > min_overlap * size_p[p] and all(frac_p[r] > 0.15 for r in best):
            divisions[int(p)] = (int(pairs[best[0], 1]), int(pairs[best[1], 1]))
            match.pop(int(p), None)
    return {"match": match, "divisions": divisions}
