"""Basic checks of the network container and its file format (exact polygons)."""

import json

import numpy as np
import pytest

from cvtinfer.errors import InputError, NetworkError
from cvtinfer.geometry.network import Network, load_network


def square_grid(n: int, periodic: bool) -> Network:
    polys = [[[i, j], [i + 1, j], [i + 1, j + 1], [i, j + 1]] for i in range(n) for j in range(n)]
    return Network.from_polygons(polys, box=[n, n] if periodic else None)


def test_open_square_grid_geometry():
    net = square_grid(3, periodic=False)
    np.testing.assert_allclose(net.cell_area(), 1.0, atol=1e-15)
    np.testing.assert_allclose(net.cell_perimeter(), 4.0, atol=1e-15)
    assert net.n_vertices == 16 and net.n_edges == 24
    assert np.bincount(net.vertex_n_cells).tolist() == [0, 4, 8, 0, 4]  # corners, sides, interior


def test_periodic_grid_is_a_torus():
    net = square_grid(4, periodic=True)
    assert net.n_vertices - net.n_edges + net.n_cells == 0  # Euler characteristic of the torus
    np.testing.assert_allclose(net.cell_area().sum(), 16.0, atol=1e-12)
    assert np.all(net.edge_cells >= 0)
    assert np.all(net.vertex_n_cells == 4)


def test_clockwise_cells_are_reoriented_or_refused():
    cw = [[0, 0], [0, 1], [1, 1], [1, 0]]
    assert Network.from_polygons([cw]).cell_area()[0] == pytest.approx(1.0)
    with pytest.raises(NetworkError, match="clockwise"):
        Network(np.array(cw, float), [0, 1, 2, 3], [0, 4], orient="check")


def test_roundtrip_is_exact(tmp_path):
    net = square_grid(4, periodic=True)
    net.meta["p0"] = 3.9
    path = net.save(tmp_path / "t.npz")
    back = load_network(path)
    for name in ("vertices", "cell_vertices", "cell_offsets", "border", "box"):
        np.testing.assert_array_equal(getattr(back, name), getattr(net, name))
    assert back.meta == {"p0": 3.9}
    assert [p.name for p in tmp_path.iterdir()] == ["t.npz"]  # no temporary left behind


def test_plain_numpy_file_is_readable(tmp_path):
    # A writer that knows nothing of cvtinfer: plain arrays, meta as a JSON string.
    path = tmp_path / "plain.npz"
    np.savez(
        path,
        vertices=np.array([[0, 0], [2, 0], [0, 2]], float),
        cell_vertices=np.array([0, 1, 2]),
        cell_offsets=np.array([0, 3]),
        meta=np.array(json.dumps({"source": "script"})),
    )
    net = load_network(path)
    assert net.cell_area()[0] == pytest.approx(2.0)
    assert net.meta["source"] == "script"


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(vertices=[[0, 0], [1, 0]], cell_vertices=[0, 1], cell_offsets=[0, 2]), "at least 3"),
        (dict(vertices=[[0, 0], [1, 0], [np.nan, 1]], cell_vertices=[0, 1, 2], cell_offsets=[0, 3]), "not finite"),
        (dict(vertices=[[0, 0], [1, 0], [0, 1]], cell_vertices=[0, 1, 5], cell_offsets=[0, 3]), "index vertices"),
        (dict(vertices=[[0, 0], [1, 0], [0, 1]], cell_vertices=[0, 1, 2], cell_offsets=[0, 2]), "end at"),
    ],
)
def test_malformed_arrays_raise_clear_errors(kwargs, message):
    with pytest.raises(NetworkError, match=message):
        Network(**kwargs)


def test_bad_files_name_the_file(tmp_path):
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip")
    with pytest.raises(InputError, match="junk.npz"):
        load_network(junk)
    partial = tmp_path / "partial.npz"
    np.savez(partial, vertices=np.zeros((3, 2)))
    with pytest.raises(InputError, match="missing array"):
        load_network(partial)
    with pytest.raises(InputError, match="no such file"):
        load_network(tmp_path / "absent.npz")


def test_saved_files_get_ordinary_permissions(tmp_path):
    import os
    import stat

    old = os.umask(0o022)
    try:
        path = square_grid(2, periodic=False).save(tmp_path / "p.npz")
    finally:
        os.umask(old)
    assert stat.S_IMODE(path.stat().st_mode) == 0o644  # not mkstemp's 0600
