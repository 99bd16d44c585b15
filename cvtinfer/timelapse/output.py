"""Writing a time-lapse's results as one output set (see :mod:`cvtinfer.io.outputset`).

========================  ==================================================================
``<stem>_timelapse.json``  summary, per-frame observables and inference, ``outputs``, ``params``
``<stem>_frames.csv``      :attr:`Movie.frames` (one row per frame, T1 rate included)
``<stem>_tracks.csv``      :attr:`Movie.tracks` (one row per cell and frame)
``<stem>_events.csv``      :attr:`Movie.events` (T1s and divisions)
``<stem>_tracks.tif``      ImageJ TYX stack: each frame's cells painted with track ID + 1
``<stem>_timelapse.png``   the time-series figure (with ``plot``)
========================  ==================================================================
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Mapping

import numpy as np

__all__ = ["MOVIE_SUFFIXES", "save_movie", "movie_set_is_complete"]

MOVIE_SUFFIXES = {
    "json": "_timelapse.json",
    "frames": "_frames.csv",
    "tracks": "_tracks.csv",
    "events": "_events.csv",
    "track_labels": "_tracks.tif",
    "plot": "_timelapse.png",
}


def save_movie(movie: Any, out_dir: str | os.PathLike, *, stem: str, params: Mapping[str, Any] | None = None,
               plot: bool = True, dpi: int = 130) -> dict[str, Path]:
    """Write a :class:`~cvtinfer.timelapse.Movie`'s files as one set, all or nothing.

    Returns
    -------
    dict of str to pathlib.Path
        The files written, keyed as in :data:`MOVIE_SUFFIXES`.
    """
    import tifffile

    from cvtinfer import __version__
    from cvtinfer.io.outputset import commit_set, file_sha256, staging_folder
    from cvtinfer.io.results import to_jsonable

    out_dir = Path(out_dir)
    keys = [k for k in MOVIE_SUFFIXES if plot or k != "plot"]
    paths = {k: out_dir / f"{stem}{MOVIE_SUFFIXES[k]}" for k in keys}
    with staging_folder(out_dir, stem) as stage:
        tmp = {k: stage / p.name for k, p in paths.items()}
        movie.frames.to_csv(tmp["frames"], index=False)
        movie.tracks.to_csv(tmp["tracks"], index=False)
        movie.events.to_csv(tmp["events"], index=False)
        stack = movie.track_labels()
        dtype = np.uint16 if stack.max() <= np.iinfo(np.uint16).max else np.float32
        px = movie.info.get("pixel_size_um")
        tifffile.imwrite(tmp["track_labels"], stack.astype(dtype), imagej=True, compression="zlib",
                         metadata={"axes": "TYX", **({"unit": "um"} if px else {})},
                         **({"resolution": (1 / px, 1 / px)} if px else {}))
        if plot:
            movie.plot().savefig(tmp["plot"], dpi=dpi, format="png", bbox_inches="tight")
        doc = {
            "input": movie.input,
            "kind": "timelapse",
            "n_frames": movie.n_frames,
            "summary": movie.summary(),
            "info": movie.info,
            "frames": movie.frames.to_dict(orient="records"),
            "version": __version__,
            "outputs": {k: {"file": p.name, "sha256": file_sha256(p)} for k, p in tmp.items() if k != "json"},
        }
        if params is not None:
            doc["params"] = dict(params)
        tmp["json"].write_text(json.dumps(to_jsonable(doc), indent=2, allow_nan=False) + "\n")
        commit_set(stage, out_dir, [p.name for p in paths.values()],
                   stale=[f"{stem}{s}" for k, s in MOVIE_SUFFIXES.items() if k not in paths], last=paths["json"].name)
    return paths


def movie_set_is_complete(out_dir: str | os.PathLike, stem: str,
                          params: Mapping[str, Any] | None = None) -> tuple[bool, str]:
    """Whether ``out_dir`` holds a complete time-lapse set for ``stem`` (made with ``params``)."""
    from cvtinfer.io.outputset import verify_set
    from cvtinfer.io.results import to_jsonable

    path = Path(out_dir) / f"{stem}{MOVIE_SUFFIXES['json']}"
    ok, why = verify_set(path)
    if ok and params is not None:
        if json.loads(path.read_text()).get("params") != to_jsonable(dict(params)):
            return False, "made with other options"
    return ok, why
