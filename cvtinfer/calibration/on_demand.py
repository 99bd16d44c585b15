"""Libraries for scene files, built on demand into the user cache."""

from __future__ import annotations

import os

from cvtinfer.calibration.build import calibrate
from cvtinfer.errors import LibraryError
from cvtinfer.inference.library import DEFAULT_GRID, Library, missing_scene_library, scene_cache_path

__all__ = ["library_for_scene"]


def library_for_scene(scene_path: str | os.PathLike, *, build: bool = False, progress: bool = True) -> Library:
    """The library of a scene TOML: a shipped one with the same protocol, else the cached build.

    Parameters
    ----------
    scene_path : str or os.PathLike
        The scene file.
    build : bool
        Build the library now on :data:`~cvtinfer.inference.library.DEFAULT_GRID` (minutes, with a
        progress bar) when none is cached, instead of raising.
    progress : bool
        Progress bar while building.

    Raises
    ------
    LibraryError
        No library built yet for this protocol and ``build`` is false (the message gives the
        command that builds it).
    """
    scene_path = os.fspath(scene_path)
    found = Library.find_for_scene(scene_path)
    if found is not None:
        return found
    if not build:
        raise LibraryError(missing_scene_library(scene_path), path=scene_path)
    from cvtinfer.calibration.jobs import load_scene

    target = scene_cache_path(load_scene(scene_path))
    calibrate(scene_path, target, p0=DEFAULT_GRID["p0"], e=DEFAULT_GRID["e"], seeds=DEFAULT_GRID["seeds"],
              progress=progress, resume=True)
    lib = Library.read(target)
    lib.finalize_card()
    lib.save(target)
    return lib
