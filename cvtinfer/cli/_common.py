"""Shared CLI plumbing: turning expected errors into one line and exit status 2."""

from __future__ import annotations

import functools
from typing import Callable, TypeVar

import typer

from cvtinfer.errors import CvtinferError, error_line, one_line
from sim.errors import SceneError, SimulationError

F = TypeVar("F", bound=Callable)

__all__ = ["friendly_errors", "fail"]


def fail(message: str, code: int = 2) -> None:
    """Print ``error: message`` on stderr, as one line (:func:`cvtinfer.errors.one_line`), and exit."""
    typer.echo(f"error: {one_line(message)}", err=True)
    raise typer.Exit(code)


def friendly_errors(func: F) -> F:
    """Decorate a command so that cvtinfer's own errors (and unreadable files) exit 2 in one line."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        try:
            return func(*args, **kwargs)
        except CvtinferError as exc:
            fail(str(exc))
        except (SceneError, SimulationError) as exc:
            fail(str(exc))
        except (FileNotFoundError, IsADirectoryError, NotADirectoryError, PermissionError) as exc:
            fail(error_line(exc))
        except KeyboardInterrupt:
            typer.echo("interrupted", err=True)
            raise typer.Exit(130) from None

    return wrapper  # type: ignore[return-value]
