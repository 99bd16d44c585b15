"""Time-lapses: every frame analysed, cells tracked by label overlap, T1s and divisions counted.

::

    movie (TYX file, or one file per frame)
      └─ every frame: cvtinfer.pipeline.analyze  → labels, network, observables, inference
          └─ tracking.match_frames   → each cell's track across frames (overlap of labels)
              └─ events.t1_events / divisions → neighbour exchanges and cell divisions
                  └─ Movie.frames: observables, inference, T1 rate per cell per frame

The T1 rate is a direct readout of fluidity: a solid tissue (p0_eff below ≈ 3.81) exchanges
neighbours rarely, a fluid one often — a check on the inferred phase that needs no library.
"""

from __future__ import annotations

from cvtinfer.timelapse.events import divisions, neighbour_pairs, t1_events
from cvtinfer.timelapse.movie import Movie, analyze_movie
from cvtinfer.timelapse.tracking import match_frames, overlap_table

__all__ = ["Movie", "analyze_movie", "match_frames", "overlap_table", "t1_events", "divisions", "neighbour_pairs"]
