"""Polygon networks: the one data structure that simulated and imaged tissues share.

A :class:`Network` is a set of vertices and cells given as vertex loops, either in a
periodic box (simulated tissues) or open (segmented images, in pixel coordinates with
x = column and y = row). It is stored in the network file format of ``DESIGN.md``:

======================  ====================  ===================================================
array                   dtype, shape          meaning
======================  ====================  ===================================================
``vertices``            float64 (V, 2)        vertex positions (x, y)
``cell_vertices``       int64 (M,)            every cell's vertex indices, concatenated,
                                              counter-clockwise (positive shoelace area)
``cell_offsets``        int64 (C+1,)          cell c is ``cell_vertices[cell_offsets[c]:cell_offsets[c+1]]``
``box``                 float64 (2,)          periodic box (Lx, Ly); absent for an open network
``border``              bool (C,)             optional: cell cut by the image edge / touching background
``meta``                str (JSON)            optional: scene, p0, e, seed, version, pixel size ...
======================  ====================  ===================================================

In a periodic network, consecutive vertices of a cell are joined by the minimum-image
vector, so every edge must be shorter than half the box. All geometry below works on
cells *unwrapped* that way, so periodicity is handled once, here, and never tested
inside the observables.

Examples
--------
>>> import numpy as np
>>> from cvtinfer.geometry.network import Network
>>> square = [[0, 0], [1, 0], [1, 1], [0, 1]]
>>> net = Network.from_polygons([square])
>>> float(net.cell_area()[0]), float(net.cell_perimeter()[0])
(1.0, 4.0)
"""

from __future__ import annotations

import json
import os
from functools import cached_property
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from cvtinfer.errors import InputError, NetworkError
from cvtinfer.geometry.polygon import polygon_moments, polygon_perimeter, ring_coordinates, segment_sum
from cvtinfer.io.atomic import atomic_path
from cvtinfer.io.untrusted import ArraySpec, limit, loads_json, read_npz
from sim.box import as_space

__all__ = ["Network", "load_network"]

_REQUIRED = ("vertices", "cell_vertices", "cell_offsets")
_OPTIONAL = ("box", "border", "meta")


class Network:
    """A polygonal tiling: vertices, cells as vertex loops, optionally a periodic box.

    Parameters
    ----------
    vertices : (V, 2) array_like of float
        Vertex positions (x, y).
    cell_vertices : (M,) array_like of int
        Vertex indices of all cells, concatenated.
    cell_offsets : (C+1,) array_like of int
        Start of every cell in ``cell_vertices``; ``cell_offsets[-1] == M``.
    box : (2,) array_like of float, optional
        Periodic box (Lx, Ly). ``None`` for an open (image) network.
    border : (C,) array_like of bool, optional
        Cells cut by the image edge or touching background. Defaults to all False.
    meta : dict or str, optional
        Free-form, JSON-serialisable metadata (a JSON string is parsed).
    orient : {"fix", "check"}, default "fix"
        What to do with a cell whose vertex loop is clockwise (negative shoelace area):
        reverse it, or raise :class:`~cvtinfer.errors.NetworkError`.

    Raises
    ------
    NetworkError
        If the arrays are inconsistent (shapes, dtypes, out-of-range indices, cells with
        fewer than three vertices, non-finite coordinates, a non-positive box).

    Notes
    -----
    Arrays are stored read-only; geometric quantities are computed lazily and cached.
    """

    def __init__(
        self,
        vertices: Any,
        cell_vertices: Any,
        cell_offsets: Any,
        *,
        box: Any = None,
        border: Any = None,
        meta: dict | str | None = None,
        orient: str = "fix",
    ) -> None:
        if orient not in ("fix", "check"):
            raise ValueError(f"orient must be 'fix' or 'check', got {orient!r}")
        self.vertices, self.cell_vertices, self.cell_offsets = _checked_arrays(vertices, cell_vertices, cell_offsets)
        self.box = _checked_box(box)
        self.border = _checked_border(border, len(self.cell_offsets) - 1)
        self.meta = _parsed_meta(meta)
        if self.box is not None and self.n_cells:
            self._check_cells_close()
        self._orient(orient)
        for arr in (self.vertices, self.cell_vertices, self.cell_offsets, self.border):
            arr.setflags(write=False)
        if self.box is not None:
            self.box.setflags(write=False)

    def _check_cells_close(self) -> None:
        # minimum-image edges must close every cell's loop; an edge longer than half the box
        # is aliased by a box vector and the loop sums to ±L (a 9-cell Voronoi torus did this
        # silently: wrong areas, "self-intersecting" cells; tests/test_properties.py)
        gap = np.abs(segment_sum(self.edge_vectors, self.cell_offsets)).max(axis=1)
        if np.any(gap > 1e-6 * self.box[:2].min()):
            bad = int(np.argmax(gap))
            raise NetworkError(
                f"cell {bad} does not close with minimum-image edges (gap {gap[bad]:.3g}): an edge or "
                f"the cell spans more than half the box {self.box.tolist()}; use a larger box or more cells"
            )

    def _orient(self, orient: str) -> None:
        """Make every cell counter-clockwise (``"fix"``) or refuse one that is not (``"check"``)."""
        negative = self.cell_signed_area() < 0
        if not np.any(negative):
            return
        if orient == "check":
            bad = int(np.flatnonzero(negative)[0])
            raise NetworkError(f"cell {bad} is ordered clockwise (negative area); cells must be counter-clockwise")
        self.cell_vertices = self._reverse_cells(negative)
        for name in ("edge_vectors", "_unwrapped", "_cell_geometry"):
            self.__dict__.pop(name, None)

    # ------------------------------------------------------------------ construction
    @staticmethod
    def _as_index(a: Any, name: str) -> np.ndarray:
        a = np.asarray(a)
        if a.ndim != 1:
            raise NetworkError(f"{name} must be one-dimensional, got shape {a.shape}")
        if a.size and not np.issubdtype(a.dtype, np.integer):
            if np.issubdtype(a.dtype, np.floating) and np.all(a == np.round(a)):
                a = a.astype(np.int64)
            else:
                raise NetworkError(f"{name} must be integers, got dtype {a.dtype}")
        return np.array(a, dtype=np.int64, copy=True)

    def _reverse_cells(self, which: np.ndarray) -> np.ndarray:
        cv = self.cell_vertices.copy()
        for c in np.flatnonzero(which):
            s, t = self.cell_offsets[c], self.cell_offsets[c + 1]
            cv[s:t] = cv[s:t][::-1]
        return cv

    @classmethod
    def from_polygons(
        cls,
        polygons: Iterable[Sequence[Sequence[float]]],
        *,
        box: Any = None,
        border: Any = None,
        meta: dict | None = None,
        tol: float = 1e-9,
    ) -> "Network":
        """Build a network from one vertex list per cell, merging coincident vertices.

        Parameters
        ----------
        polygons : iterable of (k, 2) array_like
            Cell outlines; orientation is fixed to counter-clockwise. A closing vertex equal
            to the first one is dropped.
        box : (2,) or (3,) array_like, optional
            Periodic box (``(Lx, Ly)`` or tilted ``(Lx, Ly, xy)``); vertices are wrapped into it
            before merging.
        border, meta
            As in :class:`Network`.
        tol : float, default 1e-9
            Vertices closer than ``tol`` (absolute units) become one vertex.

        Returns
        -------
        Network
        """
        polys = []
        for i, p in enumerate(polygons):
            p = np.asarray(p, dtype=np.float64)
            if p.ndim != 2 or p.shape[1] != 2:
                raise NetworkError(f"polygon {i} must have shape (k, 2), got {p.shape}")
            if len(p) > 1 and np.allclose(p[0], p[-1], atol=tol, rtol=0):
                p = p[:-1]
            polys.append(p)
        if not polys:
            raise NetworkError("no polygons given")
        points = np.concatenate(polys)
        pairs = _close_pairs(points, box, tol)
        # Union-find over the close pairs gives one representative per merged vertex.
        parent = np.arange(len(points))

        def find(i: int) -> int:
            while parent[i] != i:
                parent[i] = parent[parent[i]]
                i = parent[i]
            return i

        for a, b in pairs:
            ra, rb = find(a), find(b)
            if ra != rb:
                parent[max(ra, rb)] = min(ra, rb)
        roots = np.array([find(i) for i in range(len(points))])
        uniq, inverse = np.unique(roots, return_inverse=True)
        vertices = points[uniq] if box is None else as_space(box).wrap(points[uniq])
        offsets = np.concatenate([[0], np.cumsum([len(p) for p in polys])])
        return cls(vertices, inverse.astype(np.int64), offsets, box=box, border=border, meta=meta)

    @classmethod
    def from_tissue(cls, tissue: Any) -> "Network":
        """Wrap a simulated :class:`sim.Tissue` (anything with the network arrays) as a network."""
        return cls(
            tissue.vertices,
            tissue.cell_vertices,
            tissue.cell_offsets,
            box=getattr(tissue, "box", None),
            meta=dict(getattr(tissue, "meta", {}) or {}),
        )

    # ------------------------------------------------------------------ file format
    @classmethod
    def load(cls, path: str | os.PathLike) -> "Network":
        """Read a network ``.npz`` file (never unpickles).

        Raises
        ------
        InputError
            If the file is missing, not an npz archive, or lacks / mangles the arrays.
        """
        path = Path(path)
        if not path.exists():
            raise InputError("no such file", path=path)
        if path.is_dir():
            raise InputError("is a directory, not a network .npz file", path=path)
        with open(path, "rb") as fh:
            magic = fh.read(6)
        if not magic:
            raise InputError("empty file; expected a network .npz archive", path=path)
        if magic.startswith(b"\x93NUMPY"):
            raise InputError("a single .npy array, not a network .npz archive (see docs/formats.md)", path=path)
        if not magic.startswith(b"PK"):
            raise InputError("not an .npz archive (a network file is a NumPy .npz zip of arrays)", path=path)
        # only the known arrays, each checked against a bound before it is decompressed (a 4 MB
        # file declaring huge or unused members reached 8.7 GiB RSS)
        arrays = read_npz(path, _file_specs(), what="network file")
        missing = [k for k in _REQUIRED if k not in arrays]
        if missing:
            raise InputError(
                f"missing array(s) {', '.join(missing)}; a network file needs {', '.join(_REQUIRED)}", path=path
            )
        meta = arrays.get("meta")
        if meta is not None:
            if meta.size != 1:
                raise NetworkError(f"meta must be one JSON string, got an array of shape {meta.shape}", path=path)
            meta = meta.reshape(-1)[0]
            # parsed here, bounded (a deeply nested meta escaped as RecursionError)
            meta = loads_json(meta if isinstance(meta, bytes) else str(meta), path=path, what="meta",
                              error=NetworkError)
            if not isinstance(meta, dict):
                raise NetworkError(f"meta must be a JSON object, got {type(meta).__name__}", path=path)
        try:
            return cls(
                arrays["vertices"],
                arrays["cell_vertices"],
                arrays["cell_offsets"],
                box=arrays.get("box"),
                border=arrays.get("border"),
                meta=meta,
            )
        except NetworkError as exc:
            raise NetworkError(exc.message, path=path) from None
        except (TypeError, ValueError) as exc:  # e.g. meta JSON that is not an object
            raise NetworkError(f"malformed network arrays ({type(exc).__name__}: {exc})", path=path) from None

    def save(self, path: str | os.PathLike) -> Path:
        """Write the network file atomically (temporary name, then rename).

        Returns
        -------
        pathlib.Path
            The path written.
        """
        path = Path(path)
        arrays: dict[str, np.ndarray] = {
            "vertices": np.ascontiguousarray(self.vertices, dtype=np.float64),
            "cell_vertices": np.ascontiguousarray(self.cell_vertices, dtype=np.int64),
            "cell_offsets": np.ascontiguousarray(self.cell_offsets, dtype=np.int64),
            "border": np.ascontiguousarray(self.border, dtype=bool),
            "meta": np.array(json.dumps(self.meta, sort_keys=True, default=_json_default)),
        }
        if self.box is not None:
            arrays["box"] = np.ascontiguousarray(self.box, dtype=np.float64)
        with atomic_path(path, suffix=".npz") as tmp:
            np.savez(tmp, **arrays)
        return path

    # ------------------------------------------------------------------ sizes
    @property
    def periodic(self) -> bool:
        """True for a network on a periodic box."""
        return self.box is not None

    @property
    def n_cells(self) -> int:
        """Number of cells C."""
        return int(self.cell_offsets.size - 1)

    @property
    def n_vertices(self) -> int:
        """Number of vertices V."""
        return int(self.vertices.shape[0])

    @cached_property
    def cell_sides(self) -> np.ndarray:
        """(C,) int: number of vertices of every cell."""
        return np.diff(self.cell_offsets)

    @cached_property
    def cell_of_entry(self) -> np.ndarray:
        """(M,) int: the cell each entry of ``cell_vertices`` belongs to."""
        return np.repeat(np.arange(self.n_cells), self.cell_sides)

    @cached_property
    def next_entry(self) -> np.ndarray:
        """(M,) int: index in ``cell_vertices`` of the next vertex of the same cell (cyclic)."""
        idx = np.arange(self.cell_vertices.size) + 1
        ends = self.cell_offsets[1:] - 1
        idx[ends] = self.cell_offsets[:-1]
        return idx

    @cached_property
    def prev_entry(self) -> np.ndarray:
        """(M,) int: index in ``cell_vertices`` of the previous vertex of the same cell (cyclic)."""
        prev = np.empty_like(self.next_entry)
        prev[self.next_entry] = np.arange(prev.size)
        return prev

    def cell(self, c: int) -> np.ndarray:
        """Vertex indices of cell ``c``."""
        return self.cell_vertices[self.cell_offsets[c] : self.cell_offsets[c + 1]]

    # ------------------------------------------------------------------ geometry
    @cached_property
    def space(self):
        """The periodic :class:`sim.box.Box`, or :data:`sim.box.FREE` for an open network."""
        return as_space(self.box)

    def minimum_image(self, d: np.ndarray) -> np.ndarray:
        """Map displacement vectors ``d`` (..., 2) to their minimum image (identity if open)."""
        return self.space.minimum_image(d)

    @cached_property
    def edge_vectors(self) -> np.ndarray:
        """(M, 2) float: vector from each cell vertex to the next one, minimum image."""
        v = self.vertices
        return self.minimum_image(v[self.cell_vertices[self.next_entry]] - v[self.cell_vertices])

    @cached_property
    def _unwrapped(self) -> np.ndarray:
        """(M, 2) cell vertices relative to each cell's first vertex, unwrapped."""
        return ring_coordinates(self)

    def cell_coordinates(self, c: int) -> np.ndarray:
        """(k, 2) coordinates of cell ``c``, unwrapped into one image (first vertex as stored)."""
        s, t = self.cell_offsets[c], self.cell_offsets[c + 1]
        return self._unwrapped[s:t] + self.vertices[self.cell_vertices[s]]

    def cell_signed_area(self) -> np.ndarray:
        """(C,) float: shoelace area of every cell (positive for counter-clockwise loops)."""
        return polygon_moments(self._unwrapped, self.cell_offsets)[0]

    @cached_property
    def _cell_geometry(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        r = self._unwrapped
        area, rel_centroid, _ = polygon_moments(r, self.cell_offsets)
        perim = polygon_perimeter(r, self.cell_offsets)
        centroid = self.space.wrap(rel_centroid + self.vertices[self.cell_vertices[self.cell_offsets[:-1]]])
        for a in (area, perim, centroid):
            a.setflags(write=False)
        return area, perim, centroid

    def cell_area(self) -> np.ndarray:
        """(C,) float: cell areas (shoelace, counter-clockwise positive)."""
        return self._cell_geometry[0]

    def cell_perimeter(self) -> np.ndarray:
        """(C,) float: cell perimeters."""
        return self._cell_geometry[1]

    def cell_centroid(self) -> np.ndarray:
        """(C, 2) float: area centroids (wrapped into the box for periodic networks).

        A cell of zero area has a non-finite centroid; observables report such cells.
        """
        return self._cell_geometry[2]

    # ------------------------------------------------------------------ topology
    @cached_property
    def _edges(self) -> tuple[np.ndarray, np.ndarray]:
        u = self.cell_vertices
        w = self.cell_vertices[self.next_entry]
        lo, hi = np.minimum(u, w), np.maximum(u, w)
        key = lo * np.int64(self.n_vertices) + hi
        order = np.argsort(key, kind="stable")
        skey = key[order]
        starts = np.flatnonzero(np.concatenate([[True], skey[1:] != skey[:-1]]))
        counts = np.diff(np.concatenate([starts, [skey.size]]))
        if np.any(counts > 2):
            bad = order[starts[np.argmax(counts > 2)]]
            raise NetworkError(
                f"edge between vertices {int(lo[bad])} and {int(hi[bad])} belongs to more than two cells"
            )
        first = order[starts]
        second = np.where(counts == 2, order[np.minimum(starts + 1, skey.size - 1)], -1)
        edge_vertices = np.stack([u[first], w[first]], axis=1)
        cells = self.cell_of_entry
        edge_cells = np.stack([cells[first], np.where(second >= 0, cells[np.maximum(second, 0)], -1)], axis=1)
        return edge_vertices, edge_cells

    @property
    def edge_vertices(self) -> np.ndarray:
        """(E, 2) int: the two vertices of every edge (in the order of the first cell listing it)."""
        return self._edges[0]

    @property
    def edge_cells(self) -> np.ndarray:
        """(E, 2) int: the cells on either side of every edge (``-1`` where there is none)."""
        return self._edges[1]

    @property
    def n_edges(self) -> int:
        """Number of distinct edges E."""
        return int(self._edges[0].shape[0])

    def edge_length(self) -> np.ndarray:
        """(E,) float: edge lengths (minimum image)."""
        ev = self.edge_vertices
        return np.hypot(*self.minimum_image(self.vertices[ev[:, 1]] - self.vertices[ev[:, 0]]).T)

    @cached_property
    def vertex_n_cells(self) -> np.ndarray:
        """(V,) int: number of cells meeting at each vertex (3 in a vertex model, 4+ in images)."""
        return np.bincount(self.cell_vertices, minlength=self.n_vertices)

    @cached_property
    def cell_neighbours(self) -> tuple[np.ndarray, np.ndarray]:
        """Cells sharing an edge with each cell, as CSR ``(indices, offsets)``."""
        ec = self.edge_cells
        inner = ec[(ec[:, 1] >= 0) & (ec[:, 0] != ec[:, 1])]
        a = np.concatenate([inner[:, 0], inner[:, 1]])
        b = np.concatenate([inner[:, 1], inner[:, 0]])
        pairs = np.unique(np.stack([a, b], axis=1), axis=0) if a.size else np.zeros((0, 2), np.int64)
        offsets = np.searchsorted(pairs[:, 0], np.arange(self.n_cells + 1))
        return pairs[:, 1].astype(np.int64), offsets.astype(np.int64)

    # ------------------------------------------------------------------ misc
    def __repr__(self) -> str:
        kind = f"periodic box {self.box[0]:g} x {self.box[1]:g}" + (f" tilt {self.box[2]:g}" if len(self.box) == 3 else "") if self.periodic else "open"
        return f"Network({self.n_cells} cells, {self.n_vertices} vertices, {kind})"

    def with_border(self, border: Any) -> "Network":
        """A copy of this network with new border flags."""
        return Network(
            self.vertices, self.cell_vertices, self.cell_offsets, box=self.box, border=border, meta=self.meta
        )


def _checked_arrays(vertices: Any, cell_vertices: Any, cell_offsets: Any):
    """The three network arrays as owned, validated copies (float64 vertices, int64 indices)."""
    vertices = np.array(vertices, dtype=np.float64, copy=True)
    if vertices.ndim != 2 or vertices.shape[1] != 2:
        raise NetworkError(f"vertices must have shape (V, 2), got {vertices.shape}")
    if not np.all(np.isfinite(vertices)):
        bad = int(np.flatnonzero(~np.isfinite(vertices).all(axis=1))[0])
        raise NetworkError(f"vertex {bad} is not finite: {vertices[bad].tolist()}")
    cell_vertices = Network._as_index(cell_vertices, "cell_vertices")
    cell_offsets = Network._as_index(cell_offsets, "cell_offsets")
    if cell_offsets.size < 1 or cell_offsets[0] != 0 or cell_offsets[-1] != cell_vertices.size:
        raise NetworkError(
            f"cell_offsets must start at 0 and end at len(cell_vertices) = {cell_vertices.size}, "
            f"got {cell_offsets[:1].tolist()} ... {cell_offsets[-1:].tolist()}"
        )
    sides = np.diff(cell_offsets)
    if np.any(sides < 3):
        bad = int(np.flatnonzero(sides < 3)[0])
        raise NetworkError(f"cell {bad} has {int(sides[bad])} vertices; every cell needs at least 3")
    if cell_vertices.size and (cell_vertices.min() < 0 or cell_vertices.max() >= len(vertices)):
        raise NetworkError(
            f"cell_vertices must index vertices 0..{len(vertices) - 1}, "
            f"got range {int(cell_vertices.min())}..{int(cell_vertices.max())}"
        )
    return vertices, cell_vertices, cell_offsets


def _checked_box(box: Any) -> np.ndarray | None:
    if box is None:
        return None
    box = np.array(box, dtype=np.float64).reshape(-1)
    if box.shape not in ((2,), (3,)) or not np.all(np.isfinite(box)) or np.any(box[:2] <= 0):
        raise NetworkError(f"box must be (Lx, Ly) or (Lx, Ly, xy), positive and finite, got {box.tolist()}")
    return box


def _checked_border(border: Any, n_cells: int) -> np.ndarray:
    if border is None:
        return np.zeros(n_cells, dtype=bool)
    border = np.array(border, dtype=bool).reshape(-1)
    if border.shape != (n_cells,):
        raise NetworkError(f"border must have one flag per cell ({n_cells}), got {border.shape[0]}")
    return border


def _parsed_meta(meta: dict | str | bytes | None) -> dict:
    if isinstance(meta, (str, bytes)):
        meta = loads_json(meta, what="network meta", error=NetworkError)
        if not isinstance(meta, dict):
            raise NetworkError("network meta must be a JSON object")
    return dict(meta or {})


def _close_pairs(points: np.ndarray, box: Any, tol: float) -> np.ndarray:
    """(K, 2) index pairs of points closer than ``tol`` (periodic images counted when ``box``)."""
    from scipy.spatial import cKDTree

    if box is None:
        return cKDTree(points).query_pairs(tol, output_type="ndarray")
    space = as_space(box)
    pts = space.wrap(points)
    # the wrapped points and their images near the rectangle's edges, in an open tree
    images, owner = [pts], [np.arange(len(pts))]
    for shift in space.images(1)[1:]:
        q = pts + shift
        near = np.all((q > -2 * tol) & (q < np.array([space.lx, space.ly]) + 2 * tol), axis=1)
        images.append(q[near])
        owner.append(np.flatnonzero(near))
    owner = np.concatenate(owner)
    pairs = owner[cKDTree(np.concatenate(images)).query_pairs(tol, output_type="ndarray")]
    pairs = np.sort(pairs[pairs[:, 0] != pairs[:, 1]], axis=1)
    return np.unique(pairs, axis=0) if len(pairs) else pairs.reshape(0, 2)


def _file_specs() -> dict[str, ArraySpec]:
    """What each array of a network file may be; sizes scale with ``CVTINFER_MAX_VERTICES``."""
    v = limit("CVTINFER_MAX_VERTICES")
    return {
        "vertices": ArraySpec("iuf", (2,), 2 * v),
        # every vertex lies in at most a few cells (3 in a tiling, 4 where an edge collapsed)
        "cell_vertices": ArraySpec("iuf", (1,), 4 * v),
        "cell_offsets": ArraySpec("iuf", (1,), v + 1),
        "box": ArraySpec("iuf", (1,), 3),  # (Lx, Ly) or a tilted (Lx, Ly, xy)
        "border": ArraySpec("biu", (1,), v, max_itemsize=8),
        "meta": ArraySpec("USb", (0, 1), 1, max_itemsize=4 * limit("CVTINFER_MAX_JSON")),
    }


def load_network(path: str | os.PathLike) -> Network:
    """Read a network ``.npz`` file; see :meth:`Network.load`."""
    return Network.load(path)


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"meta value of type {type(obj).__name__} is not JSON-serialisable")
