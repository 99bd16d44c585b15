"""Time-lapse mode: tracking by label overlap, T1s and divisions on movies whose events are known."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
import tifffile
from typer.testing import CliRunner

from cvtinfer.batch import AnalyzeOptions
from cvtinfer.cli import app
from cvtinfer.timelapse import analyze_movie, match_frames, t1_events
from realdata_path import real_root

SHAPE = (170, 170)
CENTRE = np.array([85.0, 85.0])
H = 9.0  # half-distance of the pair (C, D) that the T1 brings together


def _voronoi_labels(seeds: np.ndarray) -> np.ndarray:
    """Nearest-seed labels 1..N on a pixel grid (every pixel a cell, as EpiTools writes them)."""
    rr, cc = np.mgrid[0 : SHAPE[0], 0 : SHAPE[1]]
    d = (cc[..., None] - seeds[:, 0]) ** 2 + (rr[..., None] - seeds[:, 1]) ** 2
    return (np.argmin(d, axis=-1) + 1).astype(np.int32)


def _background_seeds() -> np.ndarray:
    rng = np.random.default_rng(5)
    pts = []
    for ring, (radius, n) in enumerate(((30.0, 10), (52.0, 16), (75.0, 22), (98.0, 28))):
        ang = np.linspace(0, 2 * np.pi, n, endpoint=False) + 0.3 * ring
        pts += [CENTRE + radius * np.array([np.cos(a), np.sin(a)]) + rng.normal(0, 1.0, 2) for a in ang]
    return np.array(pts)


def _movie(half_widths, divide_last=False):
    """Frames where A, B (horizontal, half-distance d) and C, D (vertical, half-distance H) sit at
    the centre: A-B share an edge while d < H, C-D once d > H — one T1."""
    bg = _background_seeds()
    frames = []
    for k, d in enumerate(half_widths):
        quad = CENTRE + np.array([[-d, 0.0], [d, 0.0], [0.0, -H], [0.0, H]])
        seeds = np.vstack([quad, bg])
        if divide_last and k == len(half_widths) - 1:
            s = 4 + 12  # a cell of the second ring: split it in two
            pair = seeds[s] + np.array([[-4.0, 0.0], [4.0, 0.0]])
            seeds = np.vstack([np.delete(seeds, s, axis=0), pair])
        frames.append(_voronoi_labels(seeds))
    return frames


def test_match_frames_follows_shifted_cells_and_finds_a_division():
    a = np.zeros((20, 40), int)
    a[:, :20], a[:, 20:] = 1, 2
    b = np.zeros_like(a)
    b[:, 2:22], b[:, 22:31], b[:, 31:] = 5, 6, 7  # 1 moved right by 2 px; 2 split into 6 and 7
    m = match_frames(a, b)
    assert m["match"] == {1: 5}
    assert m["divisions"] == {2: (6, 7)}


def test_t1_needs_the_four_cells_tracked_and_complete():
    ring = {(0, 2), (1, 2), (0, 3), (1, 3)}
    before, after = ring | {(0, 1)}, ring | {(2, 3)}
    assert t1_events(before, after, eligible={0, 1, 2, 3}) == [((0, 1), (2, 3))]
    assert t1_events(before, after, eligible={0, 1, 2}) == []  # cell 3 entered the field or left it
    assert t1_events(before, before, eligible={0, 1, 2, 3}) == []
    # an edge lost without the opposite one gained (a four-fold vertex) is not a T1
    assert t1_events(before, ring, eligible={0, 1, 2, 3}) == []


def test_hand_made_t1_and_division_are_counted_once():
    frames = _movie([5.0, 7.0, 11.0, 13.0, 13.0], divide_last=True)
    movie = analyze_movie(frames, opts=AnalyzeOptions(kind="labels", infer=False))
    f = movie.frames
    assert f["n_t1"].tolist() == [0, 0, 1, 0, 0]
    assert f["n_divisions"].tolist() == [0, 0, 0, 0, 1]
    assert np.isnan(f["t1_rate"].iat[0]) and f["t1_rate"].iat[2] == pytest.approx(1 / f["n_tracked"].iat[2])
    t1 = movie.events[movie.events.event == "T1"].iloc[0]
    tr = movie.tracks
    track_of = lambda frame, label: int(tr[(tr.frame == frame) & (tr.label == label)].track.iat[0])  # noqa: E731
    # labels 1..4 are A, B, C, D in every frame: the lost edge is A-B, the gained one C-D
    assert {t1.a, t1.b} == {track_of(1, 1), track_of(1, 2)}
    assert {t1.c, t1.d} == {track_of(2, 3), track_of(2, 4)}
    # every cell but the divided one keeps its track through the movie
    first = set(tr[tr.frame == 0].track)
    last = set(tr[tr.frame == 4].track)
    div = movie.events[movie.events.event == "division"].iloc[0]
    assert first - last == {div.a}
    daughters = tr[(tr.frame == 4) & (tr.parent == div.a)]
    assert len(daughters) == 2 and set(daughters.track) == {div.c, div.d}
    stack = movie.track_labels()
    assert stack.shape == (5,) + SHAPE and stack.max() == tr.track.max() + 1


def test_cli_time_lapse_from_a_tyx_stack_and_from_frame_files(tmp_path):
    frames = _movie([5.0, 7.0, 11.0, 13.0])
    movie_tif = tmp_path / "movie.tif"
    tifffile.imwrite(movie_tif, np.stack(frames).astype(np.uint16), imagej=True, metadata={"axes": "TYX"})
    runner = CliRunner()
    res = runner.invoke(app, ["analyze", str(movie_tif), "--no-infer", "--out", str(tmp_path / "out")])
    assert res.exit_code == 0, res.output
    out = tmp_path / "out"
    f = pd.read_csv(out / "movie_frames.csv")
    assert f["n_t1"].sum() == 1 and len(f) == 4
    doc = json.loads((out / "movie_timelapse.json").read_text())
    assert doc["n_frames"] == 4 and doc["summary"]["n_t1"] == 1
    assert set(doc["outputs"]) == {"frames", "tracks", "events", "track_labels", "plot"}
    with tifffile.TiffFile(out / "movie_tracks.tif") as tf:
        assert tf.is_imagej and tf.series[0].axes == "TYX"
    assert "T1" in res.stdout and "frame" in res.stdout
    # the same frames as one file each, in order
    for k, fr in enumerate(frames):
        tifffile.imwrite(tmp_path / f"f_{k}.tif", fr.astype(np.uint16))
    res = runner.invoke(app, ["analyze", *[str(tmp_path / f"f_{k}.tif") for k in range(4)], "--timelapse",
                              "--no-infer", "--no-plot", "--out", str(tmp_path / "out2")])
    assert res.exit_code == 0, res.output
    assert pd.read_csv(tmp_path / "out2" / "f_frames.csv")["n_t1"].sum() == 1
    # resuming redoes nothing
    res = runner.invoke(app, ["analyze", str(movie_tif), "--no-infer", "--out", str(out), "--resume"])
    assert res.exit_code == 0 and "skipped" in res.stderr


def test_unnamed_stack_needs_axes_and_time_axis_says_so(tmp_path):
    frames = _movie([5.0, 13.0])
    pages = tmp_path / "pages.tif"
    tifffile.imwrite(pages, np.stack(frames).astype(np.uint16))
    runner = CliRunner()
    res = runner.invoke(app, ["analyze", str(pages), "--no-infer"])
    assert res.exit_code == 2 and "--axes" in res.stderr and "Traceback" not in res.output
    res = runner.invoke(app, ["analyze", str(pages), "--no-infer", "--axes", "TYX", "--out", str(tmp_path / "o")])
    assert res.exit_code == 0, res.output
    assert pd.read_csv(tmp_path / "o" / "pages_frames.csv")["n_t1"].sum() == 1


@pytest.mark.realdata
@pytest.mark.skipif(real_root() is None, reason="real data folder (../shared/data/real) not present")
def test_skeletor_two_segmentations_of_one_frame_track_and_set_the_t1_noise_floor():
    """Skeletor's raw and cleaned skeletons of frame 1 are one time point: nearly every cell must
    continue, and the "T1s" found are the noise floor that segmentation differences put under a
    T1 rate (measured: 517 of 523 cells continue, 2 exchanges among 450 complete tracked cells).
    Frames 1 and 4 of the movie are too far apart for overlap tracking: the histoblasts spread
    over the field in between (measured: 32 of 523 cells continue)."""
    root = real_root() / "skeletor_pupal_abdomen"
    files = [root / "Raw_Skeleton" / "RS_Frame_1.tif", root / "Final_Skeleton" / "Final_Skeleton_Frame_1.tif"]
    movie = analyze_movie(files, opts=AnalyzeOptions(infer=False))
    tr = movie.tracks
    kept = set(tr[tr.frame == 0].track) & set(tr[tr.frame == 1].track)
    assert movie.results[0].kind == "skeleton"
    assert len(kept) >= 0.95 * (tr.frame == 1).sum()
    assert movie.frames["n_tracked"].iat[1] >= 400
    assert movie.frames["n_t1"].iat[1] <= 0.01 * movie.frames["n_tracked"].iat[1]


@pytest.mark.slow
def test_simulated_movie_t1s_are_real_t1s():
    """On a simulated motile tissue (sim.trajectory), every T1 the images show is a T1 of the same
    four cells in the exact networks (precision), and about as many are found as the complete
    tracked cells allow (benchmarks/timelapse_t1.py: 52 of 162 exact T1s over 3 seeds, all true)."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "timelapse_t1.py"
    spec = importlib.util.spec_from_file_location("timelapse_t1", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    r = mod.run(seed=1, every=25)
    assert r["sim"] >= r["exact"] > 20  # the simulator's count includes flips that undo themselves
    assert r["image"] >= 0.2 * r["exact"]
    assert r["image_true"] >= 0.9 * r["image"]
