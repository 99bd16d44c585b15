"""``cvtinfer analyze``: images (or network files) to observables, inference and output files."""

from __future__ import annotations

import glob
import os
from pathlib import Path
from typing import List, Optional

import typer

from cvtinfer.cli._common import fail

__all__ = ["register", "expand_inputs"]

#: File suffixes picked up when a folder is given.
IMAGE_SUFFIXES = (".tif", ".tiff", ".png", ".jpg", ".jpeg", ".bmp", ".npy", ".npz")
_OUTPUT_ENDINGS = ("_overlay.png", "_network.npz", "_cells.csv", "_vertices.csv", "_edges.csv", "_rois.zip",
                   "_map.png", "_frames.csv", "_tracks.csv", "_events.csv", "_timelapse.png", "_tracks.tif")
#: Output endings that a user's own file may also have: skipped only beside their ``<stem>.json``.
_OUTPUT_IF_JSON = ("_labels.tif",)
_TA_NAMES = ("handCorrection.tif", "handCorrection.tiff", "handCorrection.png")


def expand_inputs(items: List[str]) -> List[Path]:
    """Files to analyse, in order: folders list their image files, globs expand.

    A Tissue Analyzer folder (with ``handCorrection.tif|png`` inside) counts as one input;
    files that look like cvtinfer's own outputs (``*_overlay.png``, ``*_network.npz``) are
    skipped in folders. A path that does not exist is kept, so that it is reported.
    """
    out: list[Path] = []
    for item in items:
        p = Path(item)
        if p.is_dir():
            if any((p / n).is_file() for n in _TA_NAMES):
                out.append(p)
                continue
            for f in sorted(p.iterdir()):
                if (
                    f.is_file()
                    and not f.name.startswith(".")
                    and f.suffix.lower() in IMAGE_SUFFIXES
                    and not f.name.endswith(_OUTPUT_ENDINGS)
                    and not _is_our_output(f)
                ):
                    out.append(f)
        elif not p.exists() and any(ch in item for ch in "*?["):
            out.extend(Path(m) for m in sorted(glob.glob(item)))
        else:
            out.append(p)
    seen: set = set()
    unique = []
    for f in out:
        key = os.path.abspath(f)
        if key not in seen:
            seen.add(key)
            unique.append(f)
    return unique


def _is_our_output(f: Path) -> bool:
    for end in _OUTPUT_IF_JSON:
        if f.name.endswith(end) and f.with_name(f.name[: -len(end)] + ".json").is_file():
            return True
    return False


def _stems(files: List[Path]) -> List[str]:
    """Output stems, unique across the batch: the parent folder is prefixed where two inputs share
    a stem, and the file suffix appended where that is not enough (``a.tif`` and ``a.png``)."""
    base = [f.name if f.is_dir() else f.stem for f in files]
    dup = {s for s in base if base.count(s) > 1}
    stems = [f"{f.parent.name}_{s}" if s in dup and f.parent.name else s for f, s in zip(files, base)]
    stems = [f"{s}_{f.suffix.lstrip('.')}" if stems.count(s) > 1 and f.suffix else s for f, s in zip(files, stems)]
    seen: dict[str, int] = {}
    unique = []
    for s in stems:  # anything still equal (x/sub/a.tif, y/sub/a.tif) gets a counter
        seen[s] = seen.get(s, 0) + 1
        unique.append(s if seen[s] == 1 else f"{s}_{seen[s]}")
    return unique


def _fmt(v, nd=3) -> str:
    try:
        v = float(v)
    except (TypeError, ValueError):
        return "–"
    return f"{v:.{nd}f}" if v == v and abs(v) != float("inf") else "–"


def _common_stem(files: List[Path]) -> str:
    """Output stem of a movie given as one file per frame: the frames' common name."""
    names = [f.stem for f in files]
    prefix = os.path.commonprefix(names).rstrip("_-. 0123456789")
    return prefix or "timelapse"


def register(app: typer.Typer) -> None:
    """Add the ``analyze`` command to ``app``."""

    @app.command("analyze")
    def analyze_cmd(
        inputs: List[str] = typer.Argument(..., metavar="IMAGE_OR_DIR...", help="Images, folders or globs."),
        kind: str = typer.Option("auto", "--kind", help="auto | raw | labels | skeleton | network."),
        scene: str = typer.Option("static", "--scene", help="Calibration scene: a shipped name or a scene file."),
        library: Optional[str] = typer.Option(None, "--library", help="A calibration library file (overrides --scene)."),
        out: Optional[Path] = typer.Option(None, "--out", help="Folder for the output files (none written without it)."),
        channel: Optional[int] = typer.Option(None, "--channel", help="Junction channel of multi-channel images."),
        project: str = typer.Option("max", "--project", help="z-stack projection: max | mean | none."),
        axes: Optional[str] = typer.Option(
            None, "--axes", help="Axes of stacks whose files do not name them, e.g. TYX (time-lapse) or ZCYX."),
        timelapse: bool = typer.Option(
            False, "--timelapse", help="Analyse every frame, track cells, count T1s; several files are frames in order."),
        pixel_size: Optional[float] = typer.Option(
            None, "--pixel-size", help="µm per pixel (default: from the file's OME/ImageJ metadata, if credible)."),
        cell_diameter: Optional[float] = typer.Option(None, "--cell-diameter", help="Typical cell diameter in pixels."),
        reference_area: Optional[float] = typer.Option(
            None, "--reference-area", help="Mean unstretched cell area in µm² (needs a pixel size)."
        ),
        no_infer: bool = typer.Option(False, "--no-infer", help="Measure only; no inference."),
        no_plot: bool = typer.Option(False, "--no-plot", help="Do not write the overlay PNG."),
        rois: bool = typer.Option(False, "--rois", help="Also write an ImageJ ROI set (<stem>_rois.zip; cvtinfer[fiji])."),
        workers: int = typer.Option(1, "--workers", help="Local worker processes for a batch."),
        scheduler: Optional[str] = typer.Option(None, "--scheduler", help="Dask scheduler address (tcp://host:port)."),
        resume: bool = typer.Option(False, "--resume", help="Skip images whose complete output set is already in --out."),
    ) -> None:
        """Segment junction images, measure their networks and infer stretch and phase.

        Writes <stem>.json, <stem>_cells.csv, <stem>_vertices.csv, <stem>_edges.csv,
        <stem>_network.npz, <stem>_labels.tif and <stem>_overlay.png per image into --out,
        as one set (never a mix of two runs). A file with a time axis is analysed frame by
        frame (time-lapse mode). Exit status 2 if any input failed (the others are still analysed).
        """
        from cvtinfer.batch import AnalyzeOptions

        opts = AnalyzeOptions(kind=kind, scene=scene, library=library, channel=channel, project=project, axes=axes,
                              pixel_size=pixel_size, cell_diameter=cell_diameter, reference_area=reference_area,
                              infer=not no_infer, plot=not no_plot, rois=rois, timelapse=timelapse)
        _check_options(opts, workers=workers, resume=resume, out=out)
        files = expand_inputs(inputs)
        if not files:
            fail(f"no image files in {', '.join(inputs)}")
        lib = _library_for(opts) if opts.infer else None
        tasks, shown = _tasks(files, opts, out=out, resume=resume)
        _run_and_report(tasks, shown, opts, lib=lib, out=out, workers=workers, scheduler=scheduler)


def _check_options(opts, *, workers: int, resume: bool, out: Optional[Path]) -> None:
    """Refuse bad option values in one line (exit 2) before any file is read."""
    from cvtinfer.errors import CvtinferError

    if opts.kind not in ("auto", "raw", "labels", "skeleton", "network"):
        fail(f"--kind must be one of auto, raw, labels, skeleton, network; got {opts.kind!r}")
    if opts.project not in ("max", "mean", "none"):
        fail(f"--project must be one of max, mean, none; got {opts.project!r}")
    if workers < 1:
        fail(f"--workers must be at least 1, got {workers}")
    if resume and out is None:
        fail("--resume needs --out (the folder whose complete output sets are skipped)")
    for name, value in (("--pixel-size", opts.pixel_size), ("--cell-diameter", opts.cell_diameter),
                        ("--reference-area", opts.reference_area)):
        if value is not None and not (value > 0 and value != float("inf")):
            fail(f"{name} must be a positive number, got {value}")
    if opts.axes is not None:
        from cvtinfer.io.images import _user_axes

        try:  # the letters only; the shape is checked per file
            _user_axes(opts.axes, (2,) * len(opts.axes.strip()), "--axes")
        except CvtinferError as exc:
            fail(exc.message)


def _library_for(opts):
    """The library the images will use, with its model loaded: one that cannot be loaded or
    fitted is one error (exit 2), not one per image."""
    from cvtinfer.errors import CvtinferError
    from cvtinfer.inference.library import Library

    where = opts.library if opts.library is not None else opts.scene
    try:
        lib = Library.load(where)
        if callable(getattr(lib, "model", None)):
            lib.model(condition_on_e=opts.reference_area is not None)
        return lib
    except CvtinferError as exc:
        fail(str(exc) if exc.path else f"library {where}: {exc}")
    except (FileNotFoundError, PermissionError) as exc:
        fail(f"{exc.filename}: {exc.strerror}")


def _tasks(files: List[Path], opts, *, out: Optional[Path], resume: bool) -> tuple[list[dict], list[str]]:
    """One task per input (or one movie of frame files), and the names the tables show."""
    if opts.timelapse and len(files) > 1:  # one movie, one file per frame
        tasks = [{"path": [os.fspath(f) for f in files], "stem": _common_stem(files), "out": out, "resume": resume}]
        return tasks, [tasks[0]["stem"]]
    stems = _stems(files)
    tasks = [{"path": os.fspath(f), "stem": s, "out": None if out is None else os.fspath(out), "resume": resume}
             for f, s in zip(files, stems)]
    return tasks, stems  # unique, and the names of the outputs (the table shortens them)


def _run_and_report(tasks, shown, opts, *, lib, out, workers: int, scheduler) -> None:
    """Run the tasks (with a progress bar for a batch), print each file's line and the tables,
    and exit 2 if any input failed."""
    import sys

    from rich.console import Console

    from cvtinfer.errors import CvtinferError

    err = Console(stderr=True, highlight=False, soft_wrap=True)
    # the batch table is made to fit 80 columns; piped output (logs, CliRunner) gets 80 for it,
    # and wide lines for the single-image tables (whose reasons should not fold)
    con = Console(highlight=False, width=None if sys.stdout.isatty() else 80)
    wide = Console(highlight=False, soft_wrap=True, width=None if sys.stdout.isatty() else 160)
    if out is not None:
        from cvtinfer.io.outputset import recover

        fixed = recover(out)  # finish what a killed run left half-committed
        if fixed["completed"]:
            err.print(f"{out}: finished {len(fixed['completed'])} output set(s) a killed run left half-written",
                      markup=False)
    summaries: dict[int, dict] = {}
    try:
        _run_all(tasks, opts, lib=lib, workers=workers, scheduler=scheduler, err=err, summaries=summaries)
    except KeyboardInterrupt:
        done = sum(1 for s in summaries.values() if s["status"] != "failed")
        err.print(f"interrupted after {done} of {len(tasks)} inputs"
                  + ("; rerun the same command with --resume to skip the images already done" if out else ""),
                  markup=False)
        raise typer.Exit(130) from None
    except CvtinferError as exc:  # the batch as a whole cannot run (e.g. no Dask scheduler)
        fail(str(exc))
    failures = sum(1 for s in summaries.values() if s["status"] == "failed")
    if len(tasks) == 1:
        s = summaries[0]
        if s["status"] == "failed":
            raise typer.Exit(2)
        if s["status"] == "ok":
            if "result" in s and hasattr(s["result"], "observables"):
                _print_single(wide, s["result"], s["written"], s)
            elif "result" in s and hasattr(s["result"], "frames"):
                _print_movie(con, s["result"], s["written"])
            else:
                _print_summary(con, [(shown[0], s)])
    else:
        _print_summary(con, [(shown[i], summaries[i]) for i in range(len(tasks))])
    n_ok = sum(1 for s in summaries.values() if s["status"] == "ok")
    n_skip = sum(1 for s in summaries.values() if s["status"] == "skipped")
    if out is None:
        err.print("no --out given: nothing written", markup=False)
    else:
        extra = f", {n_skip} already done" if n_skip else ""
        err.print(f"results in {out}/ ({n_ok} of {len(tasks)} inputs{extra})", markup=False)
    if failures:
        err.print(f"{failures} of {len(tasks)} inputs failed", markup=False)
        raise typer.Exit(2)


def _run_all(tasks, opts, *, lib, workers: int, scheduler, err, summaries: dict) -> None:
    """Analyse every task, filling ``summaries`` (by task index) and printing one line per input."""
    from cvtinfer.batch import analyze_task, run_tasks

    def report(s: dict) -> None:
        if s["status"] == "failed":
            err.print(f"error: {s['error']}", markup=False)
        elif s["status"] == "skipped":
            err.print(f"{s['path']}: skipped ({s['note']})", markup=False)
        else:
            msg = f"{s['path']}: kind {s['kind']}" + (f" ({s['kind_reason']})" if s.get("kind_reason") else "")
            err.print(msg, markup=False)
            if s.get("pixel_size_note") and opts.pixel_size is None:
                err.print(f"  pixel size: {s['pixel_size_note']}", markup=False)

    if len(tasks) == 1:
        summaries[0] = analyze_task(tasks[0], opts, library=lib, keep_result=True)
        report(summaries[0])
        return
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    by_stem = {t["stem"]: i for i, t in enumerate(tasks)}
    with Progress(TextColumn("[progress.description]{task.description}"), BarColumn(), MofNCompleteColumn(),
                  TimeRemainingColumn(), console=err, transient=True) as bar:
        task = bar.add_task(f"analysing ({workers if scheduler is None else 'dask'} worker"
                            f"{'s' if workers > 1 or scheduler else ''})", total=len(tasks))
        for s in run_tasks(tasks, opts, workers=workers, scheduler=scheduler, library=lib):
            summaries[by_stem[s["stem"]]] = s
            report(s)
            bar.advance(task)


#: Width of the file column of the batch table (longer names are shortened in the middle).
FILE_WIDTH = 13
#: Marks of the batch table's ``check`` column, explained under the table.
CHECK_LEGEND = {
    "OOD": "out of distribution: unlike every library tissue, do not trust it",
    "model": "the model cannot back its answer (adequacy check failed)",
    "seg": "the segmentation is not a plausible epithelium",
    "?": "not identified: the image does not determine this quantity",
    "done": "skipped: its complete output set is already there (--resume)",
}


def short_name(name: str, width: int = FILE_WIDTH) -> str:
    """``name`` cut in the middle to ``width`` characters (the end, with the suffix, is kept)."""
    if len(name) <= width:
        return name
    tail = width // 2
    return name[: width - 1 - tail] + "…" + name[-tail:]


def _interval(q, nd: int = 2, strip: bool = False) -> str:
    """``value low–high`` of a ``{value, low, high}`` dict (``strip``: bounds without the leading 0)."""
    if not isinstance(q, dict):
        return "–"

    def f(v):
        t = _fmt(v, nd)
        return t[1:] if strip and t.startswith("0.") else t

    return f"{_fmt(q.get('value'), nd)} {f(q.get('low'))}–{f(q.get('high'))}"


def check_marks(s: dict) -> list[str]:
    """The verdicts of one summary that the batch table shows (keys of :data:`CHECK_LEGEND`)."""
    marks = []
    inf = s.get("inference") or {}
    if inf and inf.get("in_distribution") is False:
        marks.append("OOD")
    adequacy = inf.get("adequacy") if isinstance(inf.get("adequacy"), dict) else None
    if (adequacy is not None and adequacy.get("ok") is False) or inf.get("confident") is False:
        marks.append("model")
    quality = s.get("quality") if isinstance(s.get("quality"), dict) else None
    if quality is not None and quality.get("plausible") is False:
        marks.append("seg")
    if s.get("status") == "skipped":
        marks.append("done")
    return marks


def summary_row(name: str, s: dict) -> tuple[list[str], str | None]:
    """The cells of one batch-table row, and its style (red: out of distribution or failed)."""
    if s.get("status") == "failed":
        return [short_name(name), "", "", "", "", "", "failed"], "bold red"
    inf = s.get("inference") or {}
    ident = inf.get("identifiable") if isinstance(inf.get("identifiable"), dict) else {}

    def mark(key, text):
        return text + ("?" if ident.get(key) is False and text != "–" else "")

    marks = check_marks(s)
    check = " ".join(marks) if marks else "ok"
    if len(check) > 9:
        check = "+".join(m[0].upper() for m in marks)
    cells = s.get("n_cells")
    row = [
        short_name(name),
        "–" if cells is None else str(int(cells)),
        _fmt(s.get("mean_p"), 3),
        mark("e", _interval(inf.get("e"), strip=True)) if inf else "–",
        mark("p0_eff", _interval(inf.get("p0_eff"))) if inf else "–",
        mark("phase", str(inf.get("phase", "–"))) if inf else "–",
        check,
    ]
    style = "bold red" if "OOD" in marks else ("yellow" if set(marks) - {"done"} else None)
    return row, style


def _print_summary(con, named_summaries) -> None:
    """The batch table: one row per input, at most 80 columns wide, and a legend of the marks used."""
    from rich import box
    from rich.table import Table

    # one space of padding right of each column plus the box's separator: 2 characters between columns
    t = Table(title="cvtinfer analyze", title_justify="left", box=box.SIMPLE_HEAD, pad_edge=False,
              padding=(0, 1, 0, 0), show_edge=False)
    for name, just in (("file", "left"), ("cells", "right"), ("⟨p⟩", "right"), ("e (90 %)", "left"),
                       ("p0_eff (90 %)", "left"), ("phase", "left"), ("check", "left")):
        t.add_column(name, justify=just, no_wrap=True, overflow="ellipsis")
    used: set[str] = set()
    for name, s in named_summaries:
        row, style = summary_row(name, s)
        t.add_row(*row, style=style)
        used.update(check_marks(s))
        if any("?" in c for c in row[3:6]):
            used.add("?")
    con.print(t)
    for key in CHECK_LEGEND:
        if key in used:
            con.print(f"  {key}: {CHECK_LEGEND[key]}", markup=False, highlight=False)


def _print_single(con, res, written, summary) -> None:
    from rich.table import Table

    obs = res.observables
    t = Table(title=f"{res.input}: observables ({res.kind})", title_justify="left")
    t.add_column("observable")
    t.add_column("value", justify="right")
    for key, label, nd in (("n_cells", "cells measured", 0), ("mean_p", "⟨p⟩", 4), ("var_p", "var(p)", 5),
                           ("p6", "P(6)", 4), ("delta_cvt", "Δ_CVT", 5), ("eq", "E_q", 5)):
        if key in obs:
            t.add_row(label, str(int(obs[key])) if nd == 0 and obs[key] is not None else _fmt(obs[key], nd))
    if summary.get("n_left_out") is not None:
        # the overlay's "left out" count: segmented cells that are not in the statistics
        t.add_row("cells left out (border, degenerate)", str(summary["n_left_out"]))
    con.print(t)
    for warning in (res.info.get("segmentation") or {}).get("warnings", []):
        con.print(f"segmentation: {warning}", markup=False, style="yellow")
    quality = summary.get("quality")
    if isinstance(quality, dict) and quality.get("plausible") is False:
        con.print("segmentation: NOT a plausible epithelium (" + "; ".join(map(str, quality.get("reasons", []))) + ")",
                  markup=False, style="bold red")
    inf = res.inference
    if inf:
        ident = inf.get("identifiable") if isinstance(inf.get("identifiable"), dict) else {}
        ti = Table(title=f"inference (scene {inf.get('scene', '?')}, library {inf.get('library', '?')})",
                   title_justify="left")
        ti.add_column("quantity")
        ti.add_column("value", justify="right")
        ti.add_column("90 % interval", justify="right")
        ti.add_column("identified", justify="center")

        def yes(key):
            v = ident.get(key)
            return "–" if v is None else ("yes" if v else "no")

        # optional rows when the library has them: variability, shear modulus, the stretch tensor
        for key in ("e", "p0", "p0_eff", "sigma_area", "sigma_p0", "shear_modulus", "e1", "e2", "e_aniso", "theta_deg"):
            q = inf.get(key)
            if isinstance(q, dict):
                ti.add_row(key, _fmt(q.get("value")), f"[{_fmt(q.get('low'))}, {_fmt(q.get('high'))}]", yes(key))
        by = " (rigid: G ≥ 1e-4)" if str(inf.get("phase_definition", "")).startswith("rigid") else ""
        ti.add_row("phase", str(inf.get("phase", "–")) + by, f"P(solid) = {_fmt(inf.get('p_solid'), 2)}", yes("phase"))
        ind = inf.get("in_distribution")
        if ind is not None:
            ti.add_row("in distribution", "yes" if ind else "NO", str(inf.get("why_out_of_distribution") or ""), "")
        adequacy = inf.get("adequacy")
        if isinstance(adequacy, dict):
            ti.add_row("model adequate", "yes" if adequacy.get("ok") else "NO", str(adequacy.get("verdict") or ""), "")
        if inf.get("confident") is not None:
            ti.add_row("confident", "yes" if inf["confident"] else "NO", "", "")
        con.print(ti)
        if ident.get("note"):
            con.print(f"note: {ident['note']}", markup=False)
    for k, p in written.items():
        con.print(f"wrote {p}", markup=False, highlight=False)


def _print_movie(con, movie, written) -> None:
    """The per-frame table of a time-lapse: observables, inference, T1s and divisions."""
    import math

    from rich import box
    from rich.table import Table

    f = movie.frames
    t = Table(title=f"{movie.input}: time-lapse, {movie.n_frames} frames ({movie.results[0].kind})",
              title_justify="left", box=box.SIMPLE_HEAD, pad_edge=False, padding=(0, 1, 0, 0), show_edge=False)
    inferred = "e" in f
    cols = ["frame", "cells", "⟨p⟩", "P(6)"] + (["e (90 %)", "p0_eff", "phase"] if inferred else []) + [
        "T1s", "T1/cell", "div."]
    for c in cols:
        t.add_column(c, justify="left" if c in ("e (90 %)", "phase") else "right", no_wrap=True)
    for _, r in f.iterrows():
        row = [str(int(r["frame"])), str(int(r["n_cells"])), _fmt(r["mean_p"], 3), _fmt(r["p6"], 3)]
        if inferred:
            row += [_interval({"value": r["e"], "low": r["e_low"], "high": r["e_high"]}, strip=True),
                    _fmt(r["p0_eff"], 2), str(r["phase"]) + ("" if r.get("in_distribution", True) else " OOD")]
        rate = r["t1_rate"]
        row += [str(int(r["n_t1"])), "–" if rate is None or math.isnan(rate) else f"{rate:.3f}", str(int(r["n_divisions"]))]
        t.add_row(*row, style="bold red" if inferred and r.get("in_distribution") is False else None)
    con.print(t)
    summ = movie.summary()
    rate = summ["t1_rate"]
    con.print(f"{summ['n_t1']} T1s (neighbour exchanges of complete tracked cells) over {movie.n_frames} frames, "
              f"{'–' if rate is None else f'{rate:.4f}'} per cell per frame; {summ['n_divisions']} divisions",
              markup=False, highlight=False)
    for k, p in written.items():
        con.print(f"wrote {p}", markup=False, highlight=False)
