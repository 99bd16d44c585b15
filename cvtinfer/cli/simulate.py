"""``cvtinfer simulate``: run one vertex-model scene and write its network file."""

from __future__ import annotations

from enum import Enum
from pathlib import Path
from typing import Optional

import typer

from cvtinfer.cli._common import fail, friendly_errors
from cvtinfer.errors import display_path, one_line

#: Estimated CPU seconds above which a progress bar is shown, and above which the estimate is printed.
PROGRESS_S = 2.0
LONG_RUN_S = 10.0


class Protocol(str, Enum):
    none = "none"
    static = "static"
    cyclic = "cyclic"
    quench = "quench"
    static_surrogate = "static_surrogate"


def _progress_bar(total: int, enabled: bool):
    """A rich progress bar on stderr, or a no-op callback."""
    if not enabled:
        return None, None
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    bar = Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
                   TimeRemainingColumn(), console=Console(stderr=True), transient=True)
    task = bar.add_task("simulating", total=total)

    def update(done: int, total_: int, phase: str) -> None:
        bar.update(task, completed=done, description=phase)

    return bar, update


def register(app: typer.Typer) -> None:
    """Add the ``simulate`` command to ``app``."""

    @app.command("simulate")
    @friendly_errors
    def simulate_cmd(
        ctx: typer.Context,
        out: Path = typer.Option(..., "--out", help="Network .npz file to write."),
        p0: Optional[float] = typer.Option(None, "--p0", help="Target shape index (required unless --scene is given)."),
        e: float = typer.Option(0.0, "--e", help="Stretch (static/cyclic) or quench depth: p0 -> p0/(1+e)."),
        protocol: Protocol = typer.Option(Protocol.static, "--protocol", help="Built-in scene."),
        scene_file: Optional[Path] = typer.Option(None, "--scene", help="Scene TOML file (instead of --protocol); --p0/--e/--cells/--seed/--start given explicitly override its values (stretch and quench effects follow --p0/--e)."),
        cells: int = typer.Option(256, "--cells", help="Number of cells."),
        seed: int = typer.Option(0, "--seed", help="Random seed (same seed, same file)."),
        start: Optional[str] = typer.Option(None, "--start", help="Initial network: honeycomb (default) or voronoi."),
        render: Optional[Path] = typer.Option(None, "--render", help="Also render a synthetic junction image (TIFF)."),
        quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bar."),
    ) -> None:
        """Simulate a vertex-model tissue (preparation + protocol) and write it to OUT."""
        import sim

        from cvtinfer.io.untrusted import read_scene
        from cvtinfer.calibration.workload import check_scene, format_duration

        try:
            if scene_file is not None:
                scene = read_scene(scene_file)
                scene = scene.retarget(
                    p0=p0 if _given(ctx, "p0") else None,
                    e=e if _given(ctx, "e") else None,
                    seed=seed if _given(ctx, "seed") else None,
                )
                changes = {}
                if _given(ctx, "cells"):
                    changes["n_cells"] = cells
                if start is not None:
                    changes["start"] = start
                scene = scene.replace(**changes)
            else:
                if p0 is None:
                    fail("--p0 is required (or give a scene file with --scene)")
                kw = {"n_cells": cells}
                if start is not None:
                    kw["start"] = start
                scene = sim.scenes.get(protocol.value, p0=p0, e=e, seed=seed, **kw)
            for target in (out, render):  # refuse before simulating, not after
                if target is not None and target.is_dir():
                    fail(f"{display_path(target)}: is a directory; give a file name")
            if render is not None and render.suffix.lower() not in (".tif", ".tiff"):
                fail(f"--render {display_path(render)}: the rendered image is written as TIFF; give a .tif or "
                     ".tiff name")
            # absurd sizes, lengths and steps are refused before anything is built
            seconds = check_scene(scene, path=scene_file)
            if seconds >= LONG_RUN_S and not quiet:
                typer.echo(f"simulating {scene.n_cells} cells x {scene.total_steps} steps: about "
                           f"{format_duration(seconds)} of CPU (estimate)", err=True)
            bar, update = _progress_bar(scene.total_steps, not quiet and seconds >= PROGRESS_S)
            if bar is not None:
                with bar:
                    tissue = sim.simulate(scene, progress=update)
            else:
                tissue = sim.simulate(scene)
        except (sim.SceneError, sim.SimulationError) as exc:
            fail(str(exc))
        tissue.save(out)
        typer.echo(f"wrote {display_path(out)}: {tissue.n_cells} cells, scene {one_line(scene.name)}, "
                   f"p0={scene.p0}, e={scene.e}, "
                   f"T1s {tissue.meta['n_t1']}, crossing repairs {tissue.meta['n_crossing_repairs']}",
                   err=True)
        if render is not None:
            _render(out, render)


def _given(ctx, param: str) -> bool:
    """True when the option was given on the command line (not its default)."""
    source = ctx.get_parameter_source(param)
    return source is not None and source.name == "COMMANDLINE"


def _render(network_path: Path, image_path: Path) -> None:
    import tifffile

    from cvtinfer.io.atomic import atomic_path
    from cvtinfer.geometry.network import load_network
    from cvtinfer.front.render import render_network

    net = load_network(network_path)
    rendered = render_network(net)
    with atomic_path(image_path) as tmp:
        tifffile.imwrite(tmp, rendered.image)
    typer.echo(f"wrote {display_path(image_path)}: {rendered.image.shape[1]}x{rendered.image.shape[0]} px",
               err=True)


