"""The napari widget: ``cvtinfer analyze`` on the selected image layer.

:func:`run_analysis` does the work without napari (tested headless); :func:`analyze_widget`
wraps it in a magicgui form with the command line's options and adds the layers to the viewer.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["run_analysis", "analyze_widget", "text_overlay"]


def run_analysis(image: np.ndarray, *, kind: str = "auto", scene: str = "static", channel: int | None = None,
                 pixel_size: float | None = None, cell_diameter: float | None = None,
                 reference_area: float | None = None, infer: bool = True, name: str = "image"):
    """Analyse an image layer's data; return the layers to add and the inference text.

    Parameters
    ----------
    image : ndarray
        A 2-D plane, an RGB(A) image (``channel`` picks the junction colour, default: detected)
        or a stack with a leading channel axis.
    kind, scene, pixel_size, cell_diameter, reference_area, infer
        As for ``cvtinfer analyze``.
    name : str
        Base name of the new layers.

    Returns
    -------
    layers : list of (data, kwargs, layer_type)
    text : str
    result : AnalysisResult
    """
    import cvtinfer.pipeline as pipeline
    from cvtinfer.io.images import ImageInput, _pick_channel
    from cvtinfer.napari.layers import inference_text, result_layers

    arr = np.asarray(image)
    if arr.ndim == 3:  # RGB(A) (last axis) or channels first
        axes = "YXS" if arr.shape[-1] in (3, 4) else "CYX"
        plane, _, info = _pick_channel(arr, axes, axes.replace("Y", "").replace("X", ""), channel, "max", {},
                                       name, kind)
        arr = np.asarray(plane)
    img = ImageInput.from_array(arr, kind=kind if kind != "network" else "auto", path=name)
    lib = pipeline.load_library(scene) if infer else None
    res = pipeline.analyze(img.data, kind=img.kind, pixel_size=pixel_size, cell_diameter=cell_diameter,
                           reference_area=reference_area, library=lib, infer=infer)
    import dataclasses

    res = dataclasses.replace(res, input=name)
    return result_layers(res, name=name), inference_text(res), res


def text_overlay(viewer: Any) -> Any:
    """The viewer's text overlay (``viewer.canvas.overlays["text"]`` from napari 0.9 on)."""
    canvas = getattr(viewer, "canvas", None)
    overlays = getattr(canvas, "overlays", None)
    if overlays is not None and "text" in overlays:
        return overlays["text"]
    return viewer.text_overlay  # napari < 0.9


def analyze_widget():
    """The magicgui widget (npe2 ``widgets`` contribution)."""
    from magicgui import magic_factory

    import napari

    @magic_factory(
        call_button="analyze",
        kind={"choices": ["auto", "raw", "labels", "skeleton"]},
        scene={"choices": ["static", "cyclic", "quench"]},
        channel={"min": -1, "max": 16, "tooltip": "-1: detect the junction channel"},
        pixel_size={"min": 0.0, "step": 0.01, "tooltip": "µm per pixel (0: unknown)"},
        cell_diameter={"min": 0.0, "tooltip": "px (0: estimate)"},
        reference_area={"min": 0.0, "tooltip": "µm² of the unstretched control (0: none)"},
    )
    def cvtinfer_analyze(viewer: napari.Viewer, image: napari.layers.Image, kind: str = "auto",
                         scene: str = "static", channel: int = -1, pixel_size: float = 0.0,
                         cell_diameter: float = 0.0, reference_area: float = 0.0, infer: bool = True) -> None:
        if image is None:
            return
        layers, text, _ = run_analysis(image.data, kind=kind, scene=scene, channel=None if channel < 0 else channel,
                                       pixel_size=pixel_size or None, cell_diameter=cell_diameter or None,
                                       reference_area=reference_area or None, infer=infer, name=image.name)
        for data, kw, layer_type in layers:
            viewer.add_layer(napari.layers.Layer.create(data, kw, layer_type))
        overlay = text_overlay(viewer)
        overlay.text = text
        overlay.visible = True
        for attr, value in (("position", "top_left"), ("font_size", 9)):
            if hasattr(overlay, attr):
                setattr(overlay, attr, value)

    return cvtinfer_analyze()
