"""The time-lapse figure: observables, inference and the T1 rate against the frame."""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["timelapse_figure"]


def timelapse_figure(movie: Any, *, width_in: float = 8.0):
    """Three panels over the frames: ⟨p⟩ and P(6); e and p0_eff with their 90 % intervals (when
    inferred); T1s per tracked cell per frame, with divisions marked.

    Parameters
    ----------
    movie : cvtinfer.timelapse.Movie
    width_in : float, default 8

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    f = movie.frames
    t = f["frame"].to_numpy()
    fig = Figure(figsize=(width_in, 0.85 * width_in), layout="constrained")
    FigureCanvasAgg(fig)
    ax1, ax2, ax3 = fig.subplots(3, 1, sharex=True)
    ax1.plot(t, f["mean_p"], "o-", color="tab:blue", label="⟨p⟩")
    ax1.axhline(3.81, color="0.5", ls="--", lw=0.8)
    ax1.set_ylabel("⟨p⟩", color="tab:blue")
    twin = ax1.twinx()
    twin.plot(t, f["p6"], "s-", color="tab:orange", label="P(6)")
    twin.set_ylabel("P(6)", color="tab:orange")
    if "e" in f:
        for key, color in (("e", "tab:green"), ("p0_eff", "tab:purple")):
            v = f[key].to_numpy(float)
            lo, hi = f[f"{key}_low"].to_numpy(float), f[f"{key}_high"].to_numpy(float)
            axis = ax2 if key == "e" else ax2.twinx()
            axis.fill_between(t, lo, hi, color=color, alpha=0.2, lw=0)
            axis.plot(t, v, "o-", color=color)
            axis.set_ylabel(f"{key} (90 %)", color=color)
            if key == "p0_eff":
                axis.axhline(3.81, color=color, ls="--", lw=0.8)
        bad = ~f["in_distribution"].astype(bool).to_numpy() if "in_distribution" in f else np.zeros(len(t), bool)
        if bad.any():
            ax2.plot(t[bad], f["e"].to_numpy(float)[bad], "x", color="red", ms=10, label="out of distribution")
            ax2.legend(loc="upper left", fontsize=8, frameon=False)
    else:
        ax2.text(0.5, 0.5, "no inference (--no-infer)", ha="center", va="center", transform=ax2.transAxes)
        ax2.set_yticks([])
    rate = f["t1_rate"].to_numpy(float)
    ax3.bar(t, np.nan_to_num(rate), color="tab:red", width=0.6)
    ax3.set_ylabel("T1s per cell\nper frame")
    div = f["n_divisions"].to_numpy()
    for ti, n in zip(t, div):
        if n:
            ax3.annotate(f"{int(n)} div.", (ti, 0), xytext=(0, 12), textcoords="offset points", ha="center",
                         fontsize=7)
    ax3.set_xlabel("frame")
    n_t1 = int(f["n_t1"].sum())
    fig.suptitle(f"{movie.input}: {movie.n_frames} frames, {n_t1} T1s, {int(div.sum())} divisions", fontsize=9)
    return fig
