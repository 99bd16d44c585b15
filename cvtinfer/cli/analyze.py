"""``cvtinfer analyze``: images (or network files) to observables, inference and output files."""

from __future__ import annotations

import glob
import os
from pathlib import Path
from typing import List, Optional

import typer

__all__ = ["register", "expand_inputs"]

#: File suffixes picked up when a folder is given.
IMAGE_SUFFIXES = (".tif", ".tiff", ".png", ".jpg", ".jpeg", ".bmp", ".npy", ".npz")
_OUTPUT_ENDINGS = ("_overlay.png", "_network.npz", "_cells.csv", "_vertices.csv", "_edges.csv")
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
        pixel_size: Optional[float] = typer.Option(None, "--pixel-size", help="µm per pixel."),
        cell_diameter: Optional[float] = typer.Option(None, "--cell-diameter", help="Typical cell diameter in pixels."),
        reference_area: Optional[float] = typer.Option(
            None, "--reference-area", help="Mean unstretched cell area in µm² (needs --pixel-size)."
        ),
        no_infer: bool = typer.Option(False, "--no-infer", help="Measure only; no inference."),
        no_plot: bool = typer.Option(False, "--no-plot", help="Do not write the overlay PNG."),
    ) -> None:
        """Segment junction images, measure their networks and infer stretch and phase.

        Writes <stem>.json, <stem>_cells.csv, <stem>_vertices.csv, <stem>_edges.csv,
        <stem>_network.npz and <stem>_overlay.png per image into --out. Exit status 2 if
        any input failed (the others are still analysed).
        """
        from rich.console import Console

        from cvtinfer.cli._common import fail
        from cvtinfer.errors import CvtinferError

        import sys

        # Piped output (logs, CliRunner) gets wide tables rather than folded file names.
        err = Console(stderr=True, highlight=False, soft_wrap=True)
        con = Console(highlight=False, soft_wrap=True, width=None if sys.stdout.isatty() else 160)
        if kind not in ("auto", "raw", "labels", "skeleton", "network"):
            fail(f"--kind must be one of auto, raw, labels, skeleton, network; got {kind!r}")
        if project not in ("max", "mean", "none"):
            fail(f"--project must be one of max, mean, none; got {project!r}")
        if reference_area is not None and pixel_size is None:
            fail("--reference-area is in µm² and needs --pixel-size (µm per pixel) to compare with the image")
        files = expand_inputs(inputs)
        if not files:
            fail(f"no image files in {', '.join(inputs)}")

        lib = None
        if not no_infer:
            try:
                from cvtinfer.inference.library import Library

                lib = Library.load(library if library is not None else scene)
                if callable(getattr(lib, "model", None)):
                    # fit now (the model the images will use): a library that cannot be fitted is
                    # one error, not one per image
                    lib.model(condition_on_e=reference_area is not None)
            except CvtinferError as exc:
                where = library if library is not None else scene
                fail(str(exc) if exc.path else f"library {where}: {exc}")
            except (FileNotFoundError, PermissionError) as exc:
                fail(f"{exc.filename}: {exc.strerror}")

        from cvtinfer.pipeline import analyze

        stems = _stems(files)
        rows, failures, results = [], 0, []
        single = len(files) == 1

        def run_one(path: Path, stem: str):
            res = analyze(
                path, kind=kind, channel=channel, project=project, pixel_size=pixel_size,
                cell_diameter=cell_diameter, reference_area=reference_area, library=lib, infer=lib is not None,
            )
            written = res.save(out, stem=stem, plot=not no_plot) if out is not None else {}
            return res, written

        def one_line_error(path: Path, exc: BaseException) -> str:
            if isinstance(exc, CvtinferError):
                msg = str(exc)
                return msg if msg.startswith(os.fspath(path)) else f"{path}: {msg}"
            if isinstance(exc, OSError):
                return f"{exc.filename or path}: {exc.strerror or exc}"
            return f"{path}: unexpected {type(exc).__name__}: {exc} (please report this)"

        names = {id(f): (f.name if len({g.name for g in files}) == len(files) else os.fspath(f)) for f in files}

        def process(path: Path, stem: str) -> None:
            nonlocal failures
            try:
                res, written = run_one(path, stem)
            except KeyboardInterrupt:
                raise
            except Exception as exc:  # noqa: BLE001 - a batch goes on past any bad file
                if os.environ.get("CVTINFER_DEBUG"):
                    raise
                failures += 1
                err.print(f"error: {one_line_error(path, exc)}", markup=False)
                rows.append((names[id(path)], "", "", "", "", "", "", "", "failed"))
                return
            results.append((res, written))
            obs, inf = res.observables, res.inference or {}
            msg = f"{path}: kind {res.kind}" + (f" ({res.kind_reason})" if res.kind_reason else "")
            err.print(msg, markup=False)
            e = (inf.get("e") or {}).get("value") if inf else None
            rows.append((
                names[id(path)], res.kind, str(obs.get("n_cells", "")), _fmt(obs.get("mean_p")), _fmt(obs.get("p6")),
                _fmt(obs.get("delta_cvt"), 4), _fmt(e, 2), str(inf.get("phase", "–")) if inf else "–", "ok",
            ))

        def run_all() -> None:
            if single:
                process(files[0], stems[0])
                return
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

            with Progress(
                TextColumn("[progress.description]{task.description}"), BarColumn(), MofNCompleteColumn(),
                TimeRemainingColumn(), console=err, transient=True,
            ) as bar:
                task = bar.add_task("analysing", total=len(files))
                for f, s in zip(files, stems):
                    bar.update(task, description=f"analysing {f.name}")
                    process(f, s)
                    bar.advance(task)

        try:
            run_all()
        except KeyboardInterrupt:
            err.print(f"interrupted after {len(results)} of {len(files)} inputs", markup=False)
            raise typer.Exit(130) from None

        if single and failures:
            raise typer.Exit(2)
        if single:
            _print_single(con, *results[0])
        else:
            _print_summary(con, rows)
        if out is None:
            err.print("no --out given: nothing written", markup=False)
        else:
            err.print(f"results in {out}/ ({len(results)} of {len(files)} inputs)", markup=False)
        if failures:
            err.print(f"{failures} of {len(files)} inputs failed", markup=False)
            raise typer.Exit(2)


def _print_summary(con, rows) -> None:
    from rich.table import Table

    t = Table(title="cvtinfer analyze", title_justify="left")
    for name, just in (("file", "left"), ("kind", "left"), ("cells", "right"), ("⟨p⟩", "right"), ("P(6)", "right"),
                       ("Δ_CVT", "right"), ("e", "right"), ("phase", "left"), ("status", "left")):
        t.add_column(name, justify=just, overflow="fold")
    for r in rows:
        t.add_row(*r, style="red" if r[-1] != "ok" else None)
    con.print(t)


def _print_single(con, res, written) -> None:
    from rich.table import Table

    obs = res.observables
    t = Table(title=f"{res.input}: observables ({res.kind})", title_justify="left")
    t.add_column("observable")
    t.add_column("value", justify="right")
    for key, label, nd in (("n_cells", "cells measured", 0), ("mean_p", "⟨p⟩", 4), ("var_p", "var(p)", 5),
                           ("p6", "P(6)", 4), ("delta_cvt", "Δ_CVT", 5), ("eq", "E_q", 5)):
        if key in obs:
            t.add_row(label, str(int(obs[key])) if nd == 0 and obs[key] is not None else _fmt(obs[key], nd))
    t.add_row("cells left out (border)", str(int(res.network.border.sum())))
    con.print(t)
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

        for key in ("e", "p0", "p0_eff"):
            q = inf.get(key)
            if isinstance(q, dict):
                ti.add_row(key, _fmt(q.get("value")), f"[{_fmt(q.get('low'))}, {_fmt(q.get('high'))}]", yes(key))
        ti.add_row("phase", str(inf.get("phase", "–")), f"P(solid) = {_fmt(inf.get('p_solid'), 2)}", yes("phase"))
        ind = inf.get("in_distribution")
        if ind is not None:
            ti.add_row("in distribution", "yes" if ind else "NO", str(inf.get("why_out_of_distribution") or ""), "")
        con.print(ti)
        if ident.get("note"):
            con.print(f"note: {ident['note']}", markup=False)
    for k, p in written.items():
        con.print(f"wrote {p}", markup=False, highlight=False)
