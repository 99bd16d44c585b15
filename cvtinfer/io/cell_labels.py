"""Which label each cell has: the user's own label IDs for a label image, cvtinfer's otherwise."""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["cell_labels", "label_image", "cells_with_labels"]


def cell_labels(result: Any) -> np.ndarray:
    """The ``label`` of every cell of ``result.network``: the user's own label ID for a label image.

    For a label image this is the value the cell has in the input file (joinable to the
    user's own tables); for a raw image or skeleton, the cell's value in the label image
    cvtinfer made (written as ``<stem>_labels.tif``); for a network file, the labels its
    ``meta`` records, or ``-1``.

    Returns
    -------
    (C,) ndarray of int64
    """
    net = result.network
    meta = net.meta if isinstance(net.meta, dict) else {}
    ids = meta.get("input_label", meta.get("label"))
    if ids is None or len(ids) != net.n_cells:
        return np.full(net.n_cells, -1, dtype=np.int64)
    ids = np.asarray(ids, dtype=np.int64)
    if result.kind == "labels" and result.labels is not None and result.image is not None:
        ours, theirs = np.asarray(result.labels), np.asarray(result.image)
        if ours.shape == theirs.shape and theirs.dtype.kind in "iu":
            # each of our regions lies inside one of the input's labels (segmentation keeps a
            # label's largest piece and renumbers): read the input's value under it
            lut = np.zeros(int(ours.max()) + 1, dtype=np.int64)
            where = ours > 0
            lut[ours[where]] = theirs[where]
            return lut[np.clip(ids, 0, lut.size - 1)]
    return ids


def label_image(result: Any, labels: np.ndarray | None = None) -> np.ndarray | None:
    """The label image of the cells in the network, pixel values = :func:`cell_labels` (0 elsewhere).

    Returns ``None`` for network input (no image).
    """
    if result.labels is None:
        return None
    ours = np.asarray(result.labels)
    meta = result.network.meta if isinstance(result.network.meta, dict) else {}
    ids = meta.get("label")
    if ids is None or len(ids) != result.network.n_cells:
        return None
    theirs = cell_labels(result) if labels is None else np.asarray(labels)
    lut = np.zeros(int(ours.max()) + 1, dtype=np.int64)
    lut[np.asarray(ids, dtype=np.int64)] = theirs  # regions that are not cells of the network stay 0
    return lut[ours]


def cells_with_labels(result: Any) -> Any:
    """``result.cells`` with the ``label`` column (second, after ``cell``) when it lacks one."""
    cells = result.cells.copy()
    if "label" not in cells.columns:
        cells.insert(1, "label", cell_labels(result))
    return cells
