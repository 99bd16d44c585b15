"""Grids of (p0, e) and the deterministic seeds of their tissues.

Examples
--------
>>> parse_grid("3.8:4.2:0.2")
array([3.8, 4. , 4.2])
>>> parse_grid("0.1")
array([0.1])
"""

from __future__ import annotations

import hashlib
import math
from typing import Sequence

import numpy as np

from cvtinfer.errors import InputError

__all__ = ["parse_grid", "derive_seed"]


def parse_grid(text: str | float | Sequence[float], *, name: str = "grid") -> np.ndarray:
    """Parse ``START:STOP:STEP`` (both ends included) or a single number.

    Parameters
    ----------
    text : str, float or sequence of float
        ``"3.7:4.5:0.05"``, ``"0.2"``, ``0.2`` or an explicit list of values.
    name : str
        Name used in error messages (``"--p0"``).

    Returns
    -------
    (K,) ndarray of float
        Grid values rounded to 10 decimals (so that ``0.1 + 0.2`` prints as 0.3).

    Raises
    ------
    InputError
        If the text is malformed, the step is not positive, or STOP - START is not a whole
        number of steps.
    """
    if isinstance(text, (int, float)) and not isinstance(text, bool):
        return np.array([round(float(text), 10)])
    if not isinstance(text, str):
        return np.array([round(float(v), 10) for v in text])
    parts = text.strip().split(":")
    try:
        nums = [float(p) for p in parts]
    except ValueError:
        raise InputError(f"{name}: expected START:STOP:STEP or a number, got {text!r}") from None
    if not all(math.isfinite(v) for v in nums):
        raise InputError(f"{name}: values must be finite, got {text!r}")
    if len(nums) == 1:
        return np.array([round(nums[0], 10)])
    if len(nums) != 3:
        raise InputError(f"{name}: expected START:STOP:STEP (three numbers), got {text!r}")
    start, stop, step = nums
    if step <= 0:
        raise InputError(f"{name}: STEP must be positive, got {step:g} in {text!r}")
    if stop < start:
        raise InputError(f"{name}: STOP ({stop:g}) is below START ({start:g}) in {text!r}")
    n = (stop - start) / step
    from cvtinfer.io.untrusted import limit

    most = limit("CVTINFER_MAX_JOBS", 100_000)
    if n + 1 > most:
        raise InputError(f"{name}: {text!r} has {n + 1:.3g} values; at most {most} "
                         f"(set CVTINFER_MAX_JOBS to allow more)")
    if abs(n - round(n)) > 1e-6 * max(1.0, n):
        raise InputError(
            f"{name}: STOP - START = {stop - start:g} is not a whole number of steps of {step:g} in {text!r}; "
            f"both ends are included, so choose STOP = START + k*STEP"
        )
    return np.round(start + step * np.arange(int(round(n)) + 1), 10)


def derive_seed(protocol: str, p0: float, e: float, seed: int) -> int:
    """Deterministic simulator seed for one grid point (a 62-bit integer).

    Parameters
    ----------
    protocol : str
        The scene's protocol hash (:func:`protocol_hash`).
    p0, e : float
        Grid point (rounded to 10 decimals before hashing).
    seed : int
        Replicate index at that point.

    Examples
    --------
    >>> derive_seed("abc", 4.0, 0.1, 0) == derive_seed("abc", 4.0, 0.1 + 1e-14, 0)
    True
    >>> derive_seed("abc", 4.0, 0.1, 0) != derive_seed("abc", 4.0, 0.1, 1)
    True
    """
    blob = f"{protocol}|{round(float(p0), 10):.10f}|{round(float(e), 10):.10f}|{int(seed)}"
    return int.from_bytes(hashlib.sha256(blob.encode()).digest()[:8], "little") >> 2
