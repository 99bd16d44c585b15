"""napari reader: a cvtinfer network ``.npz`` or an analysis ``<stem>.json`` (with its set)."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Callable

__all__ = ["get_reader", "read_layers"]


def get_reader(path: Any) -> Callable | None:
    """The reader for ``path``, or None when it is not a cvtinfer file (napari's reader protocol)."""
    if isinstance(path, list):
        path = path[0] if len(path) == 1 else None
    if path is None:
        return None
    p = Path(os.fspath(path))
    if p.suffix == ".npz" and p.is_file():
        return read_layers
    if p.suffix == ".json" and p.is_file():
        try:
            doc = json.loads(p.read_text())
        except (OSError, ValueError):
            return None
        if isinstance(doc, dict) and "observables" in doc and "kind" in doc:
            return read_layers
    return None


def read_layers(path: Any) -> list[tuple]:
    """Layers of a network file (shapes), or of an analysis (labels, shapes, from its set's files)."""
    import numpy as np

    from cvtinfer.geometry.network import load_network
    from cvtinfer.napari.layers import network_layers

    p = Path(os.fspath(path[0] if isinstance(path, list) else path))
    if p.suffix == ".npz":
        return network_layers(load_network(p), name=p.stem)
    import pandas as pd
    import tifffile

    doc = json.loads(p.read_text())
    stem = p.stem
    net = load_network(p.with_name(f"{stem}_network.npz"))
    layers: list[tuple] = []
    cells_csv = p.with_name(f"{stem}_cells.csv")
    feats = None
    if cells_csv.is_file():
        cells = pd.read_csv(cells_csv)
        from cvtinfer.napari.layers import cell_elongation

        feats = pd.DataFrame({"label": cells.get("label", pd.Series(np.arange(len(cells)))),
                              "p": cells["shape_index"], "n_sides": cells["n_sides"],
                              "elongation": cell_elongation(net), "border": cells["border"].astype(bool)})
    lab_tif = p.with_name(f"{stem}_labels.tif")
    if lab_tif.is_file():
        kw: dict[str, Any] = {"name": f"{stem} labels", "opacity": 0.35, "metadata": {"cvtinfer": doc}}
        if feats is not None:
            kw["features"] = feats.rename(columns={"label": "index"})
        layers.append((tifffile.imread(lab_tif).astype(np.int64), kw, "labels"))
    layers += network_layers(net, feats, name=stem)
    return layers
