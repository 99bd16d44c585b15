"""The simulator's output: a periodic polygon network (:class:`Tissue`) and its file format."""

from __future__ import annotations

import errno
import json
import os
import tempfile
from dataclasses import dataclass, field

import numpy as np

from .box import Box

__all__ = ["Tissue"]


@dataclass(frozen=True, eq=False)
class Tissue:
    """A periodic vertex-model tissue.

    Attributes
    ----------
    vertices : (V, 2) ndarray of float64
        Vertex positions (x, y), wrapped into ``[0, Lx) x [0, Ly)``.
    cell_vertices : (M,) ndarray of int64
        Every cell's vertex indices, concatenated, counter-clockwise (positive shoelace area
        when consecutive vertices are joined by the minimum-image vector).
    cell_offsets : (C + 1,) ndarray of int64
        Cell ``c`` is ``cell_vertices[cell_offsets[c]:cell_offsets[c + 1]]``.
    box : (2,) or (3,) ndarray of float64
        Periodic box ``(Lx, Ly)``, or ``(Lx, Ly, xy)`` when tilted (:mod:`sim.box`).
    meta : dict
        JSON-able description (scene, p0, e, seed, start, scene hash, version, counts ...).
    """

    vertices: np.ndarray
    cell_vertices: np.ndarray
    cell_offsets: np.ndarray
    box: np.ndarray
    meta: dict = field(default_factory=dict)

    @property
    def n_cells(self) -> int:
        """Number of cells C."""
        return len(self.cell_offsets) - 1

    def cells(self) -> list[np.ndarray]:
        """List of per-cell vertex index arrays."""
        o = self.cell_offsets
        return [self.cell_vertices[o[c]:o[c + 1]] for c in range(self.n_cells)]

    @property
    def space(self) -> Box:
        """The periodic :class:`~sim.box.Box`."""
        return Box.from_array(self.box)

    def cell_polygons(self) -> list[np.ndarray]:
        """Per-cell (n, 2) coordinates unwrapped by minimum-image steps from the first vertex."""
        space = self.space
        out = []
        for idx in self.cells():
            d = space.minimum_image(np.diff(self.vertices[np.r_[idx, idx[:1]]], axis=0))
            xy = self.vertices[idx[0]] + np.concatenate([[[0.0, 0.0]], np.cumsum(d[:-1], 0)])
            out.append(xy)
        return out

    def cell_areas(self) -> np.ndarray:
        """(C,) signed shoelace areas (positive for the counter-clockwise cells)."""
        a = []
        for xy in self.cell_polygons():
            x, y = xy[:, 0], xy[:, 1]
            a.append(0.5 * (np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y)))
        return np.array(a)

    def cell_perimeters(self) -> np.ndarray:
        """(C,) perimeters."""
        p = []
        for xy in self.cell_polygons():
            p.append(np.linalg.norm(np.roll(xy, -1, axis=0) - xy, axis=1).sum())
        return np.array(p)

    def shape_indices(self) -> np.ndarray:
        """(C,) shape indices ``P / sqrt(A)``."""
        return self.cell_perimeters() / np.sqrt(self.cell_areas())

    def n_sides(self) -> np.ndarray:
        """(C,) number of vertices of every cell."""
        return np.diff(self.cell_offsets)

    # ------------------------------------------------------------------ files
    def save(self, path: str | os.PathLike) -> None:
        """Write the network ``.npz`` file (DESIGN.md format) atomically.

        The arrays ``vertices``, ``cell_vertices``, ``cell_offsets``, ``box`` and ``meta``
        (a JSON string) are written with :func:`numpy.savez` to a temporary name in the same
        folder, then renamed onto ``path``; the same tissue gives byte-identical files.
        """
        path = os.fspath(path)
        if os.path.isdir(path):
            raise IsADirectoryError(errno.EISDIR, "is a directory, not a file", path)
        folder = os.path.dirname(os.path.abspath(path))
        os.makedirs(folder, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".tissue.", suffix=".tmp.npz", dir=folder)
        os.close(fd)
        try:
            with open(tmp, "wb") as fh:
                np.savez(fh,
                         vertices=np.ascontiguousarray(self.vertices, dtype=np.float64),
                         cell_vertices=np.ascontiguousarray(self.cell_vertices, dtype=np.int64),
                         cell_offsets=np.ascontiguousarray(self.cell_offsets, dtype=np.int64),
                         box=np.ascontiguousarray(self.box, dtype=np.float64),
                         meta=np.array(json.dumps(self.meta, sort_keys=True, allow_nan=False)))
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(tmp, 0o666 & ~umask)
            os.replace(tmp, path)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise

    @classmethod
    def load(cls, path: str | os.PathLike) -> "Tissue":
        """Read a file written by :meth:`save` (no pickles; only its five arrays are read, each
        after its declared size is checked, and ``meta`` must be shallow JSON).

        Raises
        ------
        ValueError
            If the file is not a tissue file or is larger than a tissue of ``MAX_CELLS`` cells.
        """
        import zipfile

        from .scene import MAX_CELLS

        names = ("vertices", "cell_vertices", "cell_offsets", "box", "meta")
        bound = 64 * MAX_CELLS * 8  # generous: a tissue is ~ 60 numbers per cell
        try:
            with zipfile.ZipFile(path) as zf:
                sizes = {i.filename[:-4]: i.file_size for i in zf.infolist() if i.filename.endswith(".npy")}
        except zipfile.BadZipFile as exc:
            raise ValueError(f"{os.fspath(path)}: not a tissue file ({exc})") from None
        missing = [n for n in names[:4] if n not in sizes]
        if missing or sum(sizes.get(n, 0) for n in names) > bound:
            raise ValueError(f"{os.fspath(path)}: not a tissue file (missing {missing} or too large)")
        with np.load(path, allow_pickle=False) as z:
            meta = _shallow_json(str(z["meta"]), path) if "meta" in z.files else {}
            return cls(vertices=z["vertices"], cell_vertices=z["cell_vertices"],
                       cell_offsets=z["cell_offsets"], box=z["box"], meta=meta)


def _shallow_json(text: str, path) -> dict:
    """JSON of at most 64 levels of nesting (checked by a linear scan before parsing)."""
    depth = top = 0
    in_str = esc = False
    for ch in text:
        if in_str:
            esc, in_str = (False, True) if esc else (ch == "\\", ch != '"')
        elif ch == '"':
            in_str = True
        elif ch in "[{":
            depth += 1
            top = max(top, depth)
        elif ch in "]}":
            depth -= 1
    if top > 64:
        raise ValueError(f"{os.fspath(path)}: tissue meta is nested {top} levels deep")
    meta = json.loads(text)
    if not isinstance(meta, dict):
        raise ValueError(f"{os.fspath(path)}: tissue meta must be a JSON object")
    return meta
