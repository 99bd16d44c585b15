"""napari sample data: the shipped synthetic micrograph and the MDCK composite."""

from __future__ import annotations

__all__ = ["sample_raw", "sample_mdck"]


def _image(name: str, layer_name: str) -> list[tuple]:
    import tifffile

    import cvtinfer.sample_data as samples

    data = tifffile.imread(samples.path(name))
    if data.ndim == 3 and data.shape[-1] in (3, 4):
        return [(data, {"name": layer_name, "rgb": True}, "image")]
    return [(data, {"name": layer_name, "colormap": "gray"}, "image")]


def sample_raw() -> list[tuple]:
    """The synthetic junction micrograph (vertex model, p0 = 3.85, e = 0.15)."""
    return _image("synthetic_raw.tif", "synthetic_raw")


def sample_mdck() -> list[tuple]:
    """The MDCK monolayer composite (© 2023 Julia Eckert, MIT; junctions in green)."""
    return _image("mdck_composite.tif", "mdck_composite")
