"""The periodic box, written down once: its lattice, minimum image and wrapping.

A box is the lattice spanned by ``a = (lx, 0)`` and ``b = (xy, ly)``: an axis-aligned rectangle
when the tilt ``xy`` is 0, a sheared parallelogram otherwise (simple shear by γ sets
``xy = γ ly``). Points are equivalent when they differ by ``i a + j b``. A difference vector is
brought to its minimum image by removing whole ``b`` first (along y), then whole ``a``; for the
short vectors of a tissue (edges, neighbour distances, far below half the box) that is the true
nearest image whenever ``|xy| <= lx / 2``.

:class:`Box` is for periodic networks; :data:`FREE` is the open plane of an image, with the same
methods (identity minimum image), so geometry code never asks whether space is periodic. The
simulator's numba kernels use the same convention with the box as the array ``[lx, ly, xy]``.

Examples
--------
>>> import numpy as np
>>> box = Box(10.0, 8.0)
>>> box.minimum_image(np.array([9.0, -7.0]))
array([-1.,  1.])
>>> Box(10.0, 8.0, 2.0).minimum_image(np.array([0.5, 7.5]))
array([-1.5, -0.5])
>>> FREE.minimum_image(np.array([9.0, -7.0]))
array([ 9., -7.])
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Box", "FreeSpace", "FREE", "as_space"]


@dataclass(frozen=True)
class Box:
    """A periodic box with lattice vectors ``(lx, 0)`` and ``(xy, ly)``.

    Parameters
    ----------
    lx, ly : float
        Side lengths (> 0).
    xy : float
        Tilt: x offset of the top edge (0 for a rectangle).
    """

    lx: float
    ly: float
    xy: float = 0.0

    def __post_init__(self):
        for name in ("lx", "ly", "xy"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
                raise ValueError(f"box {name} must be a number, got {v!r}")
            if not math.isfinite(float(v)):
                raise ValueError(f"box {name} must be finite, got {v!r}")
            object.__setattr__(self, name, float(v))
        if self.lx <= 0 or self.ly <= 0:
            raise ValueError(f"box sides must be positive, got lx={self.lx}, ly={self.ly}")

    periodic = True

    @classmethod
    def from_array(cls, box) -> "Box":
        """From ``(lx, ly)`` or ``(lx, ly, xy)`` (the ``box`` array of a network file)."""
        b = np.asarray(box, dtype=np.float64).ravel()
        if b.shape not in ((2,), (3,)):
            raise ValueError(f"a box is (lx, ly) or (lx, ly, xy), got shape {b.shape}")
        return cls(*b.tolist())

    def to_array(self) -> np.ndarray:
        """``(lx, ly)`` for a rectangle, ``(lx, ly, xy)`` for a tilted box (the file format)."""
        return np.array([self.lx, self.ly] if self.xy == 0.0 else [self.lx, self.ly, self.xy])

    def kernel_array(self) -> np.ndarray:
        """``[lx, ly, xy]`` (float64, always three entries), as the numba kernels take it."""
        return np.array([self.lx, self.ly, self.xy], dtype=np.float64)

    @property
    def area(self) -> float:
        """Area of the box (``lx * ly``, whatever the tilt)."""
        return self.lx * self.ly

    @property
    def lattice(self) -> np.ndarray:
        """(2, 2) array whose rows are the lattice vectors ``a`` and ``b``."""
        return np.array([[self.lx, 0.0], [self.xy, self.ly]])

    def minimum_image(self, d: np.ndarray) -> np.ndarray:
        """Difference vector(s) ``d`` (..., 2) reduced by lattice vectors (see module docstring)."""
        d = np.array(d, dtype=np.float64, copy=True)
        ny = np.floor(d[..., 1] / self.ly + 0.5)
        d[..., 1] -= ny * self.ly
        d[..., 0] -= ny * self.xy
        d[..., 0] -= np.floor(d[..., 0] / self.lx + 0.5) * self.lx
        return d

    def fractional(self, d: np.ndarray) -> np.ndarray:
        """Lattice coordinates ``(i, j)`` of vector(s) ``d`` (..., 2): ``d = i a + j b``."""
        d = np.asarray(d, dtype=np.float64)
        j = d[..., 1] / self.ly
        return np.stack([(d[..., 0] - j * self.xy) / self.lx, j], axis=-1)

    def wrap(self, x: np.ndarray) -> np.ndarray:
        """Point(s) ``x`` (..., 2) moved into ``[0, lx) x [0, ly)`` by lattice vectors.

        That rectangle is a fundamental domain of the tilted lattice too: whole ``b`` bring y into
        ``[0, ly)`` (shifting x by the tilt), then whole ``a`` bring x into ``[0, lx)``.
        """
        x = np.array(x, dtype=np.float64, copy=True)
        ny = np.floor(x[..., 1] / self.ly)
        x[..., 1] -= ny * self.ly
        x[..., 0] -= ny * self.xy
        x[..., 0] -= np.floor(x[..., 0] / self.lx) * self.lx
        return x

    def images(self, reach: int = 1) -> np.ndarray:
        """(K, 2) lattice translations ``i a + j b`` for ``|i|, |j| <= reach`` (the origin first)."""
        ij = [(0, 0)] + [(i, j) for j in range(-reach, reach + 1) for i in range(-reach, reach + 1) if (i, j) != (0, 0)]
        return np.array(ij, dtype=np.float64) @ self.lattice

    def deformed(self, F: np.ndarray) -> "Box":
        """The box carried by the deformation gradient ``F`` (2, 2) that keeps ``a`` along x.

        ``F`` must be upper triangular (``F[1, 0] == 0``): stretches along x and y and simple
        shear; other deformations are a rotation of one of these.
        """
        F = np.asarray(F, dtype=np.float64)
        if F.shape != (2, 2) or F[1, 0] != 0.0:
            raise ValueError("the deformation must be an upper-triangular (2, 2) matrix")
        a = F @ np.array([self.lx, 0.0])
        b = F @ np.array([self.xy, self.ly])
        return Box(a[0], b[1], b[0])


@dataclass(frozen=True)
class FreeSpace:
    """The open plane (an image's network): no images, identity minimum image."""

    periodic = False

    def minimum_image(self, d: np.ndarray) -> np.ndarray:
        """``d`` itself (as float64)."""
        return np.array(d, dtype=np.float64, copy=True)

    def fractional(self, d: np.ndarray) -> np.ndarray:
        """Zero lattice coordinates (there is no lattice)."""
        return np.zeros(np.shape(d), dtype=np.float64)

    def wrap(self, x: np.ndarray) -> np.ndarray:
        """``x`` itself (as float64)."""
        return np.array(x, dtype=np.float64, copy=True)

    def to_array(self) -> None:
        return None


#: The open plane.
FREE = FreeSpace()


def as_space(box) -> Box | FreeSpace:
    """A :class:`Box` from a ``box`` array (``None``: :data:`FREE`); a Box or FreeSpace is returned as is."""
    if box is None:
        return FREE
    if isinstance(box, (Box, FreeSpace)):
        return box
    return Box.from_array(box)
