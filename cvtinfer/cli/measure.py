"""``cvtinfer measure``: the tissue observables of a network file, as JSON on stdout."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import typer

from cvtinfer.cli._common import friendly_errors


def register(app: typer.Typer) -> None:
    """Add the ``measure`` command to ``app``."""

    @app.command("measure")
    @friendly_errors
    def measure_cmd(
        network: Path = typer.Argument(..., help="Network .npz (vertices, cell_vertices, cell_offsets[, box, border, meta])."),
        extended: bool = typer.Option(
            True, "--extended/--fast", help="Include the Monte-Carlo eq_steepness (--fast leaves it out)."
        ),
        cells: Optional[Path] = typer.Option(None, "--cells", help="Also write the per-cell table to this CSV."),
        indent: int = typer.Option(1, "--indent", help="JSON indentation (0: one line)."),
    ) -> None:
        """Print the observables of NETWORK (keys of cvtinfer.observables.summary.OBSERVABLES) as JSON."""
        from cvtinfer.io.atomic import atomic_path
        from cvtinfer.geometry.network import load_network
        from cvtinfer.observables.summary import cell_table, measure

        net = load_network(network)
        obs = measure(net, extended=extended)
        if cells is not None:
            with atomic_path(cells) as tmp:
                cell_table(net).to_csv(tmp, index=False)
        typer.echo(json.dumps(obs, indent=indent or None))
