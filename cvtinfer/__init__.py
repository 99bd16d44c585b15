"""cvtinfer: infer epithelial stretch and rigidity from the geometry of junction networks.

The public API is imported lazily so that ``import cvtinfer`` (and ``cvtinfer --help``)
does not pay for numba compilation or image libraries it does not need::

    import cvtinfer
    result = cvtinfer.analyze("cells.tif", kind="auto", scene="static")
    net = cvtinfer.load_network("tissue.npz"); cvtinfer.measure(net)
    lib = cvtinfer.Library.load("static"); lib.infer(result.observables)
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

# public name -> module that defines it
_LAZY = {
    "Network": "cvtinfer.geometry.network",
    "load_network": "cvtinfer.geometry.network",
    "measure": "cvtinfer.observables.summary",
    "cell_table": "cvtinfer.observables.summary",
    "analyze": "cvtinfer.pipeline",
    "AnalysisResult": "cvtinfer.pipeline",
    "Library": "cvtinfer.inference.library",
    "render_network": "cvtinfer.front.render",
    "read_image": "cvtinfer.io.images",
    "segment": "cvtinfer.front.segmentation",
    "network_from_labels": "cvtinfer.front.labels",
    "InputError": "cvtinfer.errors",
    "CvtinferError": "cvtinfer.errors",
}

__all__ = sorted(_LAZY) + ["__version__"]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'cvtinfer' has no attribute {name!r}")


def __dir__() -> list[str]:
    return __all__
