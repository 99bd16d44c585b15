"""napari plugin (``pip install 'cvtinfer[napari]'``): reader, analysis widget and sample data.

The npe2 manifest is ``napari.yaml`` beside this file. Everything that turns an analysis into
layers lives in :mod:`cvtinfer.napari.layers`, which does not import napari, so it is tested
without a display (or without napari at all).
"""

from __future__ import annotations

__all__ = ["layers"]
