"""``cvtinfer calibrate``: build a calibration library for one scene."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from cvtinfer.cli._common import fail, friendly_errors
from cvtinfer.errors import LibraryError


def register(app: typer.Typer) -> None:
    """Add the ``calibrate`` command to ``app``."""

    @app.command("calibrate")
    @friendly_errors
    def calibrate_cmd(
        out: Path = typer.Option(..., "--out", help="Library CSV to write (its model card goes beside it, .json)."),
        scene: str = typer.Option("static", "--scene", help="Built-in scene name or a scene TOML file."),
        p0: str = typer.Option("3.7:4.5:0.05", "--p0", help="p0 grid START:STOP:STEP (both ends included) or one value."),
        e: str = typer.Option("0:0.5:0.05", "--e", help="Stretch grid START:STOP:STEP (both ends included) or one value."),
        seeds: int = typer.Option(2, "--seeds", help="Replicate tissues per grid point."),
        tissues: Optional[int] = typer.Option(None, "--tissues", help="Instead of a grid: this many tissues on a "
                                              "Sobol design over the --p0 and --e ranges (START:STOP) and the "
                                              "default nuisance prior (preparation, variability, microscope), as "
                                              "the shipped libraries are built (a power of two keeps it balanced)."),
        design_seed: int = typer.Option(0, "--design-seed", help="Scrambling seed of the --tissues design."),
        workers: Optional[int] = typer.Option(None, "--workers", help="Local worker processes (default: every CPU available)."),
        scheduler: Optional[str] = typer.Option(None, "--scheduler", help="Dask scheduler address (tcp://host:port)."),
        resume: bool = typer.Option(False, "--resume", help="Finish an interrupted run of the same grid."),
        cells: Optional[int] = typer.Option(None, "--cells", help="Cells per tissue (built-in scenes; default 256)."),
        rigidity: bool = typer.Option(False, "--rigidity", help="Also measure every tissue's shear modulus and T1 rate "
                                      "(about 2x the simulation's CPU time); the model then infers shear_modulus."),
        branch: Optional[bool] = typer.Option(None, "--branch/--no-branch", help="Grids: prepare each (p0, seed) "
                                              "once and branch into every e (default where the scene allows it)."),
        fit: bool = typer.Option(True, "--fit/--no-fit", help="Cross-validate and calibrate the model into the card."),
        progress: bool = typer.Option(True, "--progress/--no-progress", help="Progress bar with ETA on stderr."),
    ) -> None:
        """Simulate a (p0, e) grid x seeds for one scene, measure every tissue like an image, write the library."""
        from cvtinfer.calibration.build import calibrate
        from cvtinfer.inference.library import Library

        if workers is not None and workers < 1:
            fail(f"--workers must be at least 1, got {workers}")
        if tissues is not None and tissues < 1:
            fail(f"--tissues must be at least 1, got {tissues}")
        if fit and tissues is None and seeds < 2:
            # Say so before simulating: the model card's cross-validation is grouped by seed.
            fail(f"--seeds {seeds}: fitting the model (its cross-validation is grouped by seed) needs at least 2 "
                 "seeds; pass --seeds 2 or more, or --no-fit to only write the table")
        overrides = {"n_cells": cells} if cells is not None else None
        design = info = views = None
        if tissues is not None:
            design, info, views = _sobol(tissues, p0, e, design_seed)
        try:
            path = calibrate(scene, out, p0=p0, e=e, seeds=seeds, workers=workers, scheduler=scheduler,
                             resume=resume, progress=progress, overrides=overrides, rigidity=rigidity,
                             branch=branch, design=design, design_info=info, **({"views": views} if views else {}))
        except KeyboardInterrupt:
            from cvtinfer.calibration.journal import journal_path

            journal = journal_path(out)
            hint = (f"the finished jobs are kept in {journal}; " if journal.exists() else "")
            typer.echo(f"interrupted: {hint}run the same command again with --resume to go on from there",
                       err=True)
            raise typer.Exit(130) from None
        lib = Library.read(path)
        if fit:
            try:
                lib.finalize_card()
            except LibraryError as exc:
                fail(f"{path}: the table is written, but no model could be fitted: {exc.message} "
                     "(a larger grid, or --no-fit to keep the table alone)")
            lib.save(path)
        cv = lib.card.get("inference", {}).get("cv", {}).get("all")
        msg = f"wrote {path} ({len(lib.table)} rows, {lib.card.get('n_tissues')} tissues)"
        if cv:
            msg += f"; CV MAE(e) {cv['mae_e']:.3f}, MAE(p0_eff) {cv['mae_p0_eff']:.3f}, phase {100 * cv['phase_acc']:.1f} %"
        typer.echo(msg)


def _range(text: str, name: str) -> tuple[float, float]:
    """``LO:HI`` (or a grid's ``START:STOP:STEP``, whose step is ignored) as a range."""
    parts = text.split(":")
    try:
        lo, hi = float(parts[0]), float(parts[1] if len(parts) > 1 else parts[0])
    except ValueError:
        fail(f"{name}: expected LO:HI for a --tissues design, got {text!r}")
    return lo, hi


def _sobol(n: int, p0: str, e: str, seed: int):
    """The design, its description and views of ``--tissues N`` (see the option's help)."""
    from cvtinfer.calibration.design import sobol_design, sobol_info
    from cvtinfer.calibration.nuisance import DEFAULT_PRIOR
    from cvtinfer.calibration.views import View

    how = dict(p0=_range(p0, "--p0"), e=_range(e, "--e"), prior=DEFAULT_PRIOR, seed=seed)
    return sobol_design(n, **how), sobol_info(**how), [View("exact")]  # the prior draws each tissue's views
