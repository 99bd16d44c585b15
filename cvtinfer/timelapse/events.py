"""T1 transitions (neighbour exchanges) and divisions between consecutive tracked frames."""

from __future__ import annotations

from typing import Iterable

import numpy as np

__all__ = ["neighbour_pairs", "t1_events", "divisions"]


def neighbour_pairs(edge_cells: np.ndarray, track_of_cell: np.ndarray) -> set[tuple[int, int]]:
    """The pairs of tracks whose cells share an edge in one frame.

    Parameters
    ----------
    edge_cells : (E, 2) ndarray of int
        The cells on either side of every edge (``-1``: none), as ``Network.edge_cells``.
    track_of_cell : (C,) ndarray of int
        The track of every cell of the frame.

    Returns
    -------
    set of (int, int)
        ``(a, b)`` with ``a < b``.
    """
    ec = np.asarray(edge_cells, dtype=np.int64)
    ok = (ec[:, 0] >= 0) & (ec[:, 1] >= 0) & (ec[:, 0] != ec[:, 1])
    t = np.asarray(track_of_cell, dtype=np.int64)[ec[ok]]
    return {(int(min(a, b)), int(max(a, b))) for a, b in t}


def _neighbours(pairs: Iterable[tuple[int, int]]) -> dict[int, set[int]]:
    nb: dict[int, set[int]] = {}
    for a, b in pairs:
        nb.setdefault(a, set()).add(b)
        nb.setdefault(b, set()).add(a)
    return nb


def t1_events(before: set[tuple[int, int]], after: set[tuple[int, int]], *, eligible: set[int],
              pending: dict | None = None, max_wait: int = 3) -> list[tuple]:
    """Neighbour exchanges between two frames: the lost pair (a, b), the gained pair (c, d).

    A T1 is an edge between ``a`` and ``b`` that disappears while an edge between ``c`` and
    ``d`` appears, where ``c`` and ``d`` were common neighbours of ``a`` and ``b`` before and
    ``a`` and ``b`` are common neighbours of ``c`` and ``d`` after. All four cells must be in
    ``eligible`` (tracked in both frames, away from the image edge), so that cells entering the
    field of view or a segmentation slip at the border do not count.

    In an image a T1 often passes through a four-fold vertex: the old edge is gone one frame
    before the new one is long enough to be seen. With a ``pending`` dict (kept by the caller
    from frame to frame), a lost edge with no new one waits up to ``max_wait`` frames for it; if
    the old edge comes back first it was no T1 (a reversal).

    Parameters
    ----------
    before, after : set of (int, int)
        :func:`neighbour_pairs` of the two frames (track IDs).
    eligible : set of int
        Tracks that may take part.
    pending : dict, optional
        Lost edges still waiting for their new edge; updated in place.
    max_wait : int, default 3
        Frames a lost edge waits.

    Returns
    -------
    list of ((a, b), (c, d))
        One entry per T1.

    Examples
    --------
    Four cells around a vertical edge 0-1 (2 above, 3 below) exchange it for 2-3:

    >>> ring = {(0, 2), (1, 2), (0, 3), (1, 3)}
    >>> t1_events(ring | {(0, 1)}, ring | {(2, 3)}, eligible={0, 1, 2, 3})
    [((0, 1), (2, 3))]

    and through a four-fold vertex (no edge between either pair in the middle frame):

    >>> wait = {}
    >>> t1_events(ring | {(0, 1)}, ring, eligible={0, 1, 2, 3}, pending=wait)
    []
    >>> t1_events(ring, ring | {(2, 3)}, eligible={0, 1, 2, 3}, pending=wait)
    [((0, 1), (2, 3))]
    """
    pending = {} if pending is None else pending
    nb_before, nb_after = _neighbours(before), _neighbours(after)
    for pair in list(pending):  # an old edge back, or waited too long: no T1
        common, age = pending[pair]
        if pair in after or age >= max_wait or not set(pair) <= eligible:
            del pending[pair]
        else:
            pending[pair] = (common, age + 1)
    for a, b in sorted(before - after):
        if a in eligible and b in eligible:
            pending[(a, b)] = (nb_before.get(a, set()) & nb_before.get(b, set()), 0)
    gained = sorted(p for p in after - before if p[0] in eligible and p[1] in eligible)
    events = []
    for c, d in gained:
        for (a, b), (common, _) in sorted(pending.items()):
            if {c, d} <= common and {a, b} <= nb_after.get(c, set()) & nb_after.get(d, set()):
                events.append(((a, b), (c, d)))
                del pending[(a, b)]
                break
    return events


def divisions(match: dict) -> list[tuple[int, int, int]]:
    """``(mother, daughter, daughter)`` label triples of a :func:`~cvtinfer.timelapse.tracking.match_frames` result."""
    return [(m, d1, d2) for m, (d1, d2) in sorted(match["divisions"].items())]
