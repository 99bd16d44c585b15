"""T1 detection on simulated movies whose T1s are known (``sim.trajectory``).

A motile fluid tissue is simulated and a frame kept every ``--every`` steps; each frame is
rendered to an exact label image (cells of ~24 px) and the movie analysed by
``cvtinfer.timelapse.analyze_movie``. Three counts are compared:

* ``sim``: T1 transitions the simulator performed (``meta["n_t1"]``; includes reversals,
  flips that undo themselves before the next frame);
* ``exact``: neighbour exchanges found by the same detector on the exact periodic networks
  with the simulator's cell identities (every cell eligible, no image);
* ``image``: exchanges found from the label images (tracked complete cells only);

and the *precision* of the image count: the fraction of image T1s that are exact T1s of the
same four cells within ±3 frames. Prints a table; writes ``benchmarks/results/timelapse/t1.json``.

    python benchmarks/timelapse_t1.py [--every 25] [--seeds 3]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def run(seed: int, every: int, p0: float = 3.95, n_cells: int = 144) -> dict:
    import sim
    from cvtinfer.front.render import render_network
    from cvtinfer.geometry.network import Network
    from cvtinfer.options import AnalyzeOptions
    from cvtinfer.timelapse import analyze_movie, neighbour_pairs, t1_events

    scene = sim.scenes.static(p0=p0, e=0.0, seed=seed, n_cells=n_cells, prep_motility_steps=1500,
                              prep_relax_steps=10, steps=10, ramp_steps=5)
    frames = sim.trajectory(scene, every=every)
    n_sim = int(frames[-1].meta["n_t1"] - frames[0].meta["n_t1"])
    nets = [Network.from_tissue(f) for f in frames]
    exact, pending, prev = [], {}, None
    for t, net in enumerate(nets):
        pairs = neighbour_pairs(net.edge_cells, np.arange(net.n_cells))
        if prev is not None:
            for ev in t1_events(prev, pairs, eligible=set(range(net.n_cells)), pending=pending):
                exact.append((t, frozenset(ev[0]) | frozenset(ev[1]), ev))
        prev = pairs
    rendered = [render_network(n, cell_diameter_px=24, seed=0) for n in nets]
    movie = analyze_movie([r.labels for r in rendered], opts=AnalyzeOptions(kind="labels", infer=False))
    tr = movie.tracks
    hits = 0
    image = movie.events[movie.events.event == "T1"]
    for _, ev in image.iterrows():
        t = int(ev.frame)
        src = np.asarray(rendered[t].network.meta["source_cell"])
        cells = set()
        for track in (ev.a, ev.b, ev.c, ev.d):
            lab = tr[(tr.frame == t) & (tr.track == track)].label
            cells.add(int(src[int(lab.iat[0]) - 1]))
        hits += any(abs(te - t) <= 3 and q == cells for te, q, _ in exact)
    return {"seed": seed, "every": every, "frames": len(frames), "sim": n_sim, "exact": len(exact),
            "image": int(len(image)), "image_true": int(hits),
            "tracked_cells": float(np.nanmean(movie.frames["n_tracked"])), "cells": n_cells}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--every", type=int, default=25)
    ap.add_argument("--seeds", type=int, default=3)
    args = ap.parse_args()
    rows = [run(s, args.every) for s in range(1, args.seeds + 1)]
    print(f"{'seed':>4} {'frames':>6} {'sim':>5} {'exact':>5} {'image':>5} {'true':>5} {'tracked':>8}")
    for r in rows:
        print(f"{r['seed']:>4} {r['frames']:>6} {r['sim']:>5} {r['exact']:>5} {r['image']:>5} {r['image_true']:>5} "
              f"{r['tracked_cells']:>8.1f}")
    tot = {k: sum(r[k] for r in rows) for k in ("sim", "exact", "image", "image_true")}
    prec = tot["image_true"] / tot["image"] if tot["image"] else float("nan")
    print(f"total: sim {tot['sim']}, exact {tot['exact']}, image {tot['image']} (precision {prec:.2f})")
    out = Path(__file__).resolve().parent / "results" / "timelapse" / "t1.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"rows": rows, "total": tot, "precision": prec}, indent=1) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
