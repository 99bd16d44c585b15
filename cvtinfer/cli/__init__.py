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

def _no_type_on_flags() -> None:
    """Show no ``<bool>`` type next to plain flags in ``--help`` (typer >= 0.25 prints one for
    every option; a flag takes no value, so the type only misleads)."""
    try:
        from typer.core import TyperOption
    except ImportError:  # pragma: no cover - older typer: nothing to fix
        return
    original = getattr(TyperOption, "display_type_rich", None)
    if original is None or getattr(original, "_cvtinfer", False):
        return

    def display_type_rich(self, ctx):
        if getattr(self, "is_flag", False) and not getattr(self, "count", False):
            return None
        return original(self, ctx)

    display_type_rich._cvtinfer = True  # type: ignore[attr-defined]
    TyperOption.display_type_rich = display_type_rich


_no_type_on_flags()

# Each command module defines ``register(app)``; importing them is cheap (their heavy imports
# happen inside the commands).
for _name in ("analyze", "measure", "simulate", "calibrate"):
    importlib.import_module(f"cvtinfer.cli.{_name}").register(app)


def main() -> None:
    """Entry point of the ``cvtinfer`` console script."""
    app()
