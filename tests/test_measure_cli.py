"""``cvtinfer measure`` on files written by plain numpy, and on bad files."""

import json

import numpy as np
import pandas as pd
from typer.testing import CliRunner

from cvtinfer.cli import app
from cvtinfer.observables.summary import OBSERVABLES

HEX_P = np.sqrt(8 * np.sqrt(3))


def write_plain_honeycomb(path, nx=6, ny=6):
    """A periodic honeycomb written by a script that knows nothing of cvtinfer."""
    a = np.sqrt(2 / (3 * np.sqrt(3)))
    box = np.array([nx * np.sqrt(3) * a, ny * 1.5 * a])
    ang = np.pi / 6 + np.pi / 3 * np.arange(6)
    verts, index, cells = [], {}, []
    for j in range(ny):
        for i in range(nx):
            cx, cy = np.sqrt(3) * a * (i + 0.5 * (j % 2)), 1.5 * a * j
            loop = []
            for t in ang:
                p = np.mod([cx + a * np.cos(t), cy + a * np.sin(t)], box)
                key = tuple(np.round(np.mod(p + 1e-7, box) - 1e-7, 6))
                if key not in index:
                    index[key] = len(verts)
                    verts.append(p)
                loop.append(index[key])
            cells.append(loop)
    np.savez(
        path,
        vertices=np.array(verts),
        cell_vertices=np.concatenate(cells).astype(np.int64),
        cell_offsets=np.arange(0, 6 * len(cells) + 1, 6, dtype=np.int64),
        box=box,
        meta=np.array(json.dumps({"source": "plain numpy"})),
    )
    return path


def test_measure_prints_the_observables_as_json(tmp_path):
    path = write_plain_honeycomb(tmp_path / "plain.npz")
    res = CliRunner().invoke(app, ["measure", str(path)])
    assert res.exit_code == 0, res.output
    obs = json.loads(res.stdout)
    assert list(obs) == list(OBSERVABLES)
    assert obs["n_cells"] == 36 and obs["p6"] == 1.0 and obs["delta_cvt"] <= 1e-12
    assert abs(obs["mean_p"] - HEX_P) < 1e-9


def test_measure_fast_and_cell_table(tmp_path):
    path = write_plain_honeycomb(tmp_path / "plain.npz")
    csv = tmp_path / "out" / "cells.csv"
    res = CliRunner().invoke(app, ["measure", str(path), "--fast", "--indent", "0", "--cells", str(csv)])
    assert res.exit_code == 0, res.output
    assert "eq_steepness" not in json.loads(res.stdout) and len(res.stdout.strip().splitlines()) == 1
    table = pd.read_csv(csv)
    assert len(table) == 36 and np.allclose(table.shape_index, HEX_P)


def test_bad_files_give_one_line_and_exit_2(tmp_path):
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip at all")
    missing_arrays = tmp_path / "half.npz"
    np.savez(missing_arrays, vertices=np.zeros((3, 2)))
    lonely = tmp_path / "lonely.npz"
    np.savez(lonely, vertices=np.array([[0, 0], [1, 0], [0, 1.0]]), cell_vertices=np.array([0, 1, 2]), cell_offsets=np.array([0, 3]))
    for path, what in ((junk, "junk.npz: not a"), (missing_arrays, "missing array"), (tmp_path / "nope.npz", "no such file"), (lonely, "no cell is usable")):
        res = CliRunner().invoke(app, ["measure", str(path)])
        assert res.exit_code == 2, res.output
        err = res.stderr.strip()
        assert len(err.splitlines()) == 1 and err.startswith("error: ") and what in err, err
        assert "Traceback" not in res.output and res.stdout == ""
