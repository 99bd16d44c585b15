"""A time-lapse analysed frame by frame, with tracks, T1s and divisions."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from cvtinfer.timelapse.events import neighbour_pairs, t1_events
from cvtinfer.timelapse.tracking import match_frames

__all__ = ["Movie", "analyze_movie"]


@dataclass(frozen=True, eq=False)
class Movie:
    """Every frame of a time-lapse analysed, its cells tracked, its events counted.

    Attributes
    ----------
    input : str
        The file (or the first of the frame files).
    results : list of AnalysisResult
        One per frame (:func:`cvtinfer.pipeline.analyze`).
    frames : pandas.DataFrame
        One row per frame: ``frame, n_cells, n_segmented, mean_p, var_p, p6, delta_cvt``, the
        inference (``e, e_low, e_high, p0, p0_eff, p0_eff_low, p0_eff_high, phase, p_solid,
        in_distribution``, when inferred), ``n_tracked`` (complete cells tracked from the previous
        frame), ``n_t1``, ``t1_rate`` (T1s per tracked cell per frame; NaN in frame 0) and
        ``n_divisions``.
    tracks : pandas.DataFrame
        One row per cell and frame: ``frame, cell, label, track, parent, border`` and the cell's
        ``n_sides, area, shape_index, centroid_x, centroid_y``.
    events : pandas.DataFrame
        ``frame, event ("T1" | "division"), a, b, c, d``: for a T1 between ``frame - 1`` and
        ``frame`` the tracks whose edge was lost (a, b) and gained (c, d); for a division the
        mother (a) and daughters (c, d).
    info : dict
        How the movie was read (axes, channel, frame files, pixel size).
    """

    input: str
    results: list
    frames: Any
    tracks: Any
    events: Any
    info: dict = field(default_factory=dict)

    @property
    def n_frames(self) -> int:
        """Number of frames."""
        return len(self.results)

    def track_labels(self) -> np.ndarray:
        """(T, H, W) int: every frame's cells painted with their track ID + 1 (0 elsewhere)."""
        from cvtinfer.io.cell_labels import label_image

        out = []
        for t, res in enumerate(self.results):
            rows = self.tracks[self.tracks.frame == t].sort_values("cell")
            img = label_image(res, rows["track"].to_numpy(np.int64) + 1)
            out.append(np.zeros(res.image.shape, np.int64) if img is None else img)
        return np.stack(out)

    def summary(self) -> dict:
        """The numbers a batch table shows for the movie (medians over frames)."""
        f = self.frames
        rate = f["t1_rate"].to_numpy(float)
        return {
            "kind": "movie",
            "kind_reason": f"time-lapse of {self.n_frames} frames ({self.info.get('source', '')})",
            "n_frames": self.n_frames,
            "n_cells": float(np.median(f["n_cells"])),
            "mean_p": float(np.median(f["mean_p"])),
            "p6": float(np.median(f["p6"])),
            "delta_cvt": float(np.median(f["delta_cvt"])),
            "n_t1": int(f["n_t1"].sum()),
            "t1_rate": float(np.nanmean(rate)) if np.isfinite(rate).any() else None,
            "n_divisions": int(f["n_divisions"].sum()),
            "inference": None,
            "quality": None,
        }

    def plot(self, *, width_in: float = 8.0):
        """The time-series figure (:func:`cvtinfer.plots.timelapse.timelapse_figure`)."""
        from cvtinfer.plots.timelapse import timelapse_figure

        return timelapse_figure(self, width_in=width_in)


def _read(source: Any, opts: Any) -> tuple[list, dict]:
    """The frames of ``source`` as ImageInputs: a file with a T axis, several files, or arrays."""
    from cvtinfer.io.images import ImageInput, read_frames, read_image

    if isinstance(source, (str, os.PathLike)):
        frames = read_frames(source, kind=opts.kind, channel=opts.channel, project=opts.project, axes=opts.axes)
        return frames, {"source": f"{len(frames)} frames of {Path(source).name}"}
    items = list(source)
    if not items:
        from cvtinfer.errors import InputError

        raise InputError("a time-lapse needs at least one frame")
    out, kind, channel = [], opts.kind, opts.channel
    for item in items:
        if isinstance(item, np.ndarray):
            img = ImageInput.from_array(item, kind=kind)
        else:
            img = read_image(item, kind=kind, channel=channel, project=opts.project, axes=opts.axes)
        kind = img.kind  # the first frame decides for the others
        if channel is None and "channel" in img.info:
            channel = int(img.info["channel"])
        out.append(img)
    names = [Path(i).name for i in items if not isinstance(i, np.ndarray)]
    return out, {"source": f"{len(out)} frame files" if names else f"{len(out)} arrays", "frame_files": names}


def analyze_movie(source: Any, *, opts: Any = None, library: Any = None, pixel_size: float | None = None,
                  min_overlap: float = 0.5) -> Movie:
    """Analyse every frame of a time-lapse, track its cells and count T1s and divisions.

    Parameters
    ----------
    source : path, sequence of paths or sequence of 2-D arrays
        A file with a time axis (TYX, TZCYX …; see ``--axes``), or the frames in order.
    opts : cvtinfer.options.AnalyzeOptions, optional
        Reading, segmentation and inference options (default: ``AnalyzeOptions()``).
    library : Library, optional
        Used for the inference of every frame (default: the one ``opts`` names, if ``opts.infer``).
    pixel_size : float, optional
        µm per pixel (default: ``opts.pixel_size``).
    min_overlap : float, default 0.5
        Tracking threshold (:func:`~cvtinfer.timelapse.tracking.match_frames`).

    Returns
    -------
    Movie

    Examples
    --------
    >>> import numpy as np
    >>> from cvtinfer.options import AnalyzeOptions
    >>> from cvtinfer.front.render import render_network, voronoi_network
    >>> lab = render_network(voronoi_network(49, seed=3, lloyd=10), cell_diameter_px=20, seed=0).labels
    >>> movie = analyze_movie([lab, lab, lab], opts=AnalyzeOptions(kind="labels", infer=False))
    >>> movie.n_frames, int(movie.frames["n_t1"].sum()), movie.tracks.groupby("frame").track.nunique().tolist()[0] > 0
    (3, 0, True)
    """
    import pandas as pd

    import cvtinfer.pipeline as pipeline
    from cvtinfer.options import AnalyzeOptions, library_for

    opts = AnalyzeOptions() if opts is None else opts
    pixel_size = opts.pixel_size if pixel_size is None else pixel_size
    if opts.infer and library is None:
        library = library_for(opts)
    images, info = _read(source, opts)
    results = []
    for img in images:
        res = pipeline.analyze(img.data, kind=img.kind, pixel_size=pixel_size, cell_diameter=opts.cell_diameter,
                               reference_area=opts.reference_area, library=library,
                               infer=opts.infer and library is not None)
        results.append(res)
    shapes = {r.image.shape for r in results}
    if len(shapes) > 1:
        from cvtinfer.errors import InputError

        raise InputError(f"the frames differ in size ({sorted(shapes)}); a time-lapse needs one field of view")

    track_rows, event_rows, frame_rows = [], [], []
    next_track = 0
    prev = None  # (labels, label -> track, track -> used, pairs)
    pending: dict = {}  # lost edges waiting for their new edge (a T1 through a four-fold vertex)
    for t, res in enumerate(results):
        net = res.network
        labels_of_cell = np.asarray(net.meta.get("label", []), dtype=np.int64)
        used = res.cells["used"].to_numpy(bool)
        track = np.full(net.n_cells, -1, dtype=np.int64)
        parent = np.full(net.n_cells, -1, dtype=np.int64)
        n_div = 0
        if prev is None:
            track[:] = np.arange(net.n_cells)
            next_track = net.n_cells
        else:
            m = match_frames(prev["labels"], res.labels, min_overlap=min_overlap)
            cont = {c: prev["track_of_label"][p] for p, c in m["match"].items() if p in prev["track_of_label"]}
            daughters = {}
            for mother, (d1, d2) in m["divisions"].items():
                if mother in prev["track_of_label"]:
                    daughters[d1] = daughters[d2] = prev["track_of_label"][mother]
            for c, lab in enumerate(labels_of_cell):
                if int(lab) in cont:
                    track[c] = cont[int(lab)]
                else:
                    track[c] = next_track
                    next_track += 1
                    parent[c] = daughters.get(int(lab), -1)
            for mother, (d1, d2) in m["divisions"].items():
                if mother in prev["track_of_label"]:
                    n_div += 1
                    kids = [int(track[labels_of_cell == d][0]) for d in (d1, d2) if (labels_of_cell == d).any()]
                    event_rows.append({"frame": t, "event": "division", "a": prev["track_of_label"][mother], "b": -1,
                                       "c": kids[0] if kids else -1, "d": kids[1] if len(kids) > 1 else -1})
        pairs = neighbour_pairs(net.edge_cells, track)
        used_tracks = set(track[used].tolist())
        n_t1, n_tracked = 0, np.nan
        if prev is not None:
            eligible = used_tracks & prev["used_tracks"]
            n_tracked = len(eligible)
            for (a, b), (c, d) in t1_events(prev["pairs"], pairs, eligible=eligible, pending=pending):
                event_rows.append({"frame": t, "event": "T1", "a": a, "b": b, "c": c, "d": d})
                n_t1 += 1
        cells = res.cells
        for c in range(net.n_cells):
            track_rows.append({"frame": t, "cell": c, "label": int(labels_of_cell[c]) if labels_of_cell.size else -1,
                               "track": int(track[c]), "parent": int(parent[c]), "border": bool(cells["border"].iat[c]),
                               "n_sides": int(cells["n_sides"].iat[c]), "area": float(cells["area"].iat[c]),
                               "shape_index": float(cells["shape_index"].iat[c]),
                               "centroid_x": float(cells["centroid_x"].iat[c]),
                               "centroid_y": float(cells["centroid_y"].iat[c])})
        obs, inf = res.observables, res.inference or {}
        row = {"frame": t, "n_cells": obs.get("n_cells"), "n_segmented": int(net.n_cells),
               **{k: obs.get(k) for k in ("mean_p", "var_p", "p6", "delta_cvt")}}
        if inf:
            for key in ("e", "p0", "p0_eff"):
                q = inf.get(key) or {}
                row[key], row[f"{key}_low"], row[f"{key}_high"] = q.get("value"), q.get("low"), q.get("high")
            row.update(phase=inf.get("phase"), p_solid=inf.get("p_solid"), in_distribution=inf.get("in_distribution"))
        row.update(n_tracked=n_tracked, n_t1=n_t1,
                   t1_rate=(n_t1 / n_tracked) if prev is not None and n_tracked else np.nan, n_divisions=n_div)
        frame_rows.append(row)
        track_of_label = {int(lab): int(tr) for lab, tr in zip(labels_of_cell, track)}
        prev = {"labels": res.labels, "track_of_label": track_of_label, "used_tracks": used_tracks, "pairs": pairs}

    events = pd.DataFrame(event_rows, columns=["frame", "event", "a", "b", "c", "d"])
    first = images[0]
    info = {**info, "kind": results[0].kind, "axes": first.info.get("axes"), "channel": first.info.get("channel"),
            "pixel_size_um": pixel_size}
    name = os.fspath(source) if isinstance(source, (str, os.PathLike)) else (
        os.fspath(list(source)[0]) if not isinstance(list(source)[0], np.ndarray) else "<arrays>")
    return Movie(input=name, results=results, frames=pd.DataFrame(frame_rows), tracks=pd.DataFrame(track_rows),
                 events=events, info=info)
