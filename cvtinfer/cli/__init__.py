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

# Command modules; each defines ``register(app)``. A module that does not exist yet is skipped
# so that partially built trees still offer the commands they have.
_COMMANDS = ("analyze", "measure", "simulate", "calibrate")

for _name in _COMMANDS:
    try:
        _mod = importlib.import_module(f"cvtinfer.cli.{_name}")
    except ModuleNotFoundError as _exc:  # pragma: no cover - only while building the tree
        if _exc.name != f"cvtinfer.cli.{_name}":
            raise
        continue
    _mod.register(app)


def main() -> None:
    """Entry point of the ``cvtinfer`` console script."""
    app()
