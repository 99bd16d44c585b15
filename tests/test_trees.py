"""Exported tree ensembles reproduce scikit-learn, and tree files are never trusted blindly."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cvtinfer.inference.store import fingerprint, read_trees, write_trees
from cvtinfer.inference.trees import TreeEnsemble, export_estimator

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def data():
    rng = np.random.default_rng(3)
    X = rng.normal(size=(400, 5))
    y = np.sin(X[:, 0]) + X[:, 1] * X[:, 2] + 0.1 * rng.normal(size=400)
    return X, y, rng.normal(size=(300, 5)) * 1.5  # test rows partly outside the training range


def _estimators():
    from sklearn.ensemble import (ExtraTreesClassifier, ExtraTreesRegressor, HistGradientBoostingClassifier,
                                  HistGradientBoostingRegressor, RandomForestRegressor)

    return [
        ("hgb-regressor", HistGradientBoostingRegressor(max_iter=60, random_state=0), False),
        ("hgb-classifier", HistGradientBoostingClassifier(max_iter=40, random_state=0), True),
        ("extra-trees-regressor", ExtraTreesRegressor(n_estimators=20, min_samples_leaf=2, random_state=0), False),
        ("extra-trees-classifier", ExtraTreesClassifier(n_estimators=20, min_samples_leaf=2, random_state=0), True),
        ("random-forest-regressor", RandomForestRegressor(n_estimators=10, random_state=0), False),
    ]


@pytest.mark.parametrize("name,est,classifier", _estimators(), ids=[e[0] for e in _estimators()])
def test_export_reproduces_scikit_learn(data, name, est, classifier):
    X, y, X_test = data
    est.fit(X, y > 0.2 if classifier else y)
    ours = export_estimator(est).predict(X_test)
    theirs = est.predict_proba(X_test)[:, 1] if classifier else est.predict(X_test)
    np.testing.assert_allclose(ours, theirs, rtol=1e-12, atol=1e-12)


def test_tree_file_round_trip_and_refusals(tmp_path, data):
    from sklearn.ensemble import HistGradientBoostingRegressor

    X, y, X_test = data
    trees = {"e": export_estimator(HistGradientBoostingRegressor(max_iter=30, random_state=0).fit(X, y))}
    path = write_trees(tmp_path / "m.trees.npz", trees, "key1")
    back = read_trees(path, "key1")
    np.testing.assert_array_equal(back["e"].predict(X_test), trees["e"].predict(X_test))
    assert read_trees(path, "another-key") is None  # another table or other settings
    assert read_trees(tmp_path / "absent.npz", "key1") is None
    # A file whose arrays changed after writing (a flipped value) fails its checksum.
    with np.load(path, allow_pickle=False) as z:
        arrays = {n: z[n].copy() for n in z.files}
    arrays["e.value"][np.flatnonzero(arrays["e.leaf"])[0]] += 1.0
    np.savez(tmp_path / "tampered.trees.npz", **arrays)
    assert read_trees(tmp_path / "tampered.trees.npz", "key1") is None
    (tmp_path / "junk.trees.npz").write_bytes(b"not a zip file")
    assert read_trees(tmp_path / "junk.trees.npz", "key1") is None


def test_ensemble_validates_its_indices():
    from cvtinfer.errors import LibraryError

    good = dict(feature=np.array([0, 0, 0]), threshold=np.array([0.5, 0, 0]), left=np.array([1, 0, 0]),
                right=np.array([2, 0, 0]), value=np.array([0.0, 1.0, 2.0]), leaf=np.array([False, True, True]),
                missing_left=np.zeros(3, bool), roots=np.array([0]), baseline=0.5, link="identity", n_features=1)
    tree = TreeEnsemble(**good)
    np.testing.assert_array_equal(tree.predict(np.array([[0.2], [0.9]])), [1.5, 2.5])
    with pytest.raises(LibraryError, match="child index"):
        TreeEnsemble(**{**good, "right": np.array([7, 0, 0])})
    with pytest.raises(LibraryError, match="feature index"):
        TreeEnsemble(**{**good, "feature": np.array([3, 0, 0])})


def test_fingerprint_follows_table_content_and_settings():
    t = pd.DataFrame({"a": [1.0, 2.0, 3.0], "b": [4.0, 5.0, 6.0]})
    s = {"method": "gbr", "k": 10}
    assert fingerprint(t, s) == fingerprint(t.copy(), dict(s))
    assert fingerprint(t, s) != fingerprint(t.assign(a=[1.0, 2.0, 3.0000001]), s)
    assert fingerprint(t, s) != fingerprint(t, {**s, "k": 11})


def test_shipped_library_answers_without_fitting_or_importing_scikit_learn(tmp_path):
    """The whole point: a new process reads the shipped trees instead of refitting (which cost
    1.3 s idle and minutes on a loaded machine)."""
    code = (
        "import sys, cvtinfer\n"
        "from cvtinfer.inference import model as M\n"
        "M._fit_trees = lambda *a, **k: (_ for _ in ()).throw(AssertionError('refitted'))\n"
        "lib = cvtinfer.Library.load('static')\n"
        "r = lib.infer(lib.training_table.iloc[0].to_dict())\n"
        "assert 'sklearn' not in sys.modules, 'scikit-learn imported'\n"
        "print(r['phase'])\n"
    )
    env = {**os.environ, "CVTINFER_CACHE": str(tmp_path)}  # an empty user cache: only shipped files count
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() in ("solid", "fluid")
    assert not any(tmp_path.rglob("*.npz"))


def test_a_library_without_tree_files_fits_once_then_reads_the_cache(tmp_path, monkeypatch):
    from cvtinfer.inference import model as M
    from cvtinfer.inference.library import Library

    monkeypatch.setenv("CVTINFER_CACHE", str(tmp_path / "cache"))
    src = Library.load("quench")
    lib = Library(src.table, src.card, name="copy")  # not read from a file: no tree file beside it
    calls = []
    real = M._fit_trees
    monkeypatch.setattr(M, "_fit_trees", lambda *a, **k: calls.append(1) or real(*a, **k))
    first = lib.model()
    assert calls == [1] and len(list((tmp_path / "cache").rglob("*.trees.npz"))) == 1
    again = Library(src.table, src.card, name="copy").model()
    assert calls == [1]  # read back, not refitted
    rows = src.training_table.iloc[::97]
    pd.testing.assert_frame_equal(first.predict(rows), again.predict(rows))
