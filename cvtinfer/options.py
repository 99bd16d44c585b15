"""The options of one analysis (``cvtinfer analyze``'s), and the library they name, once per process."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

__all__ = ["AnalyzeOptions", "library_for"]


@dataclass(frozen=True)
class AnalyzeOptions:
    """The options of ``cvtinfer analyze`` that shape an image's results (stored in its JSON)."""

    kind: str = "auto"
    scene: str = "static"
    library: str | None = None
    channel: int | None = None
    project: str = "max"
    axes: str | None = None
    pixel_size: float | None = None
    cell_diameter: float | None = None
    reference_area: float | None = None
    infer: bool = True
    plot: bool = True
    rois: bool = False
    timelapse: bool = False

    def params(self) -> dict:
        """The options as a plain dict (what ``--resume`` compares)."""
        return dataclasses.asdict(self)

    @property
    def library_source(self) -> str:
        """What the inference loads: the library file, else the scene."""
        return self.library if self.library is not None else self.scene


# one library per process and source (a worker analyses many images with one library)
_LIBRARIES: dict = {}


def library_for(opts: AnalyzeOptions) -> Any:
    """The library ``opts`` names, loaded and fitted once per process (a worker analyses many
    images with one library)."""
    key = (opts.library_source, opts.reference_area is not None)
    if key not in _LIBRARIES:
        from cvtinfer.pipeline import load_library

        lib = load_library(opts.library_source)
        if callable(getattr(lib, "model", None)):
            lib.model(condition_on_e=opts.reference_area is not None)
        _LIBRARIES[key] = lib
    return _LIBRARIES[key]
