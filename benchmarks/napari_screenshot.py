"""Make the README's napari screenshot, headless: the widget run on the shipped synthetic image.

Needs ``cvtinfer[napari]`` and an X server with OpenGL (software Mesa is enough), e.g.::

    xvfb-run -a python benchmarks/napari_screenshot.py docs/images/napari_widget.png

(QT_QPA_PLATFORM=offscreen has no OpenGL context, which napari's canvas needs.)
"""

from __future__ import annotations

import sys
import warnings


def main(out: str) -> None:
    warnings.simplefilter("ignore")  # napari's own deprecation chatter
    import napari

    from cvtinfer.napari.sample import sample_raw
    from cvtinfer.napari.widget import analyze_widget

    viewer = napari.Viewer(show=False)
    (data, kw, _), = sample_raw()
    layer = viewer.add_image(data, **kw)
    widget = analyze_widget()
    viewer.window.add_dock_widget(widget, name="cvtinfer analyze")
    widget(viewer=viewer, image=layer)
    viewer.layers["synthetic_raw: junction network"].visible = False
    viewer.layers["synthetic_raw labels"].visible = False
    viewer.layers.selection.active = viewer.layers["synthetic_raw (p)"]
    viewer.window._qt_window.resize(1400, 900)
    viewer.reset_view()
    viewer.screenshot(out, canvas_only=False, flash=False)
    viewer.close()
    print(f"wrote {out}")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "docs/images/napari_widget.png")
