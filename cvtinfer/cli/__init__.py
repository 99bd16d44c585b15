"""The ``cvtinfer`` command line: a thin veneer over the Python API.

Each command lives in its own module and registers itself on :data:`app`; heavy
imports happen inside the commands so that ``cvtinfer --help`` stays fast.
"""

from __future__ import annotations

import importlib

import typer

app = typer.Typer(
    name="cvtinfer",
    help="Infer epithelial stretch and rigidity from junction images (vertex model + CVT geometry).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

# Each command module defines ``register(app)``; importing them is cheap (their heavy imports
# happen inside the commands).
for _name in ("analyze", "measure", "simulate", "calibrate"):
    importlib.import_module(f"cvtinfer.cli.{_name}").register(app)


def main() -> None:
    """Entry point of the ``cvtinfer`` console script."""
    app()
