"""Exceptions raised by :mod:`sim`.

They subclass built-ins, so ``except ValueError`` / ``except RuntimeError`` keep working.
"""

from __future__ import annotations

__all__ = ["SceneError", "SimulationError"]


class SceneError(ValueError):
    """A scene is malformed: unknown name, unknown or invalid parameter, bad TOML file."""


class SimulationError(RuntimeError):
    """A simulation became unstable (non-finite values, inverted or tangled cells, blow-up).

    Parameters
    ----------
    message : str
        What went wrong and what to try.
    step : int, optional
        Step number within the phase.
    phase : str, optional
        Name of the phase.
    scene : str, optional
        Name of the scene.
    """

    def __init__(self, message: str, *, step: int | None = None, phase: str | None = None,
                 scene: str | None = None):
        self.step = step
        self.phase = phase
        self.scene = scene
        where = []
        if scene is not None:
            where.append(f"scene {scene!r}")
        if phase is not None:
            where.append(f"phase {phase!r}")
        if step is not None:
            where.append(f"step {step}")
        prefix = ", ".join(where)
        super().__init__(f"{prefix}: {message}" if prefix else message)
