"""Packaging: every import package is listed in pyproject.toml, with its data files.

A non-editable install ships only the packages listed there; one left out (``sim.scenes`` in
0.1.0) installs fine and fails at run time with "module has no attribute". The wheel itself is
built, installed in a fresh venv and run from another folder by ``.ci/wheel_check.sh``.
"""

from __future__ import annotations

import sys
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]


def _config():
    return tomllib.loads((ROOT / "pyproject.toml").read_text())


def _package_dirs() -> dict[str, Path]:
    """Import name -> folder of every package in the source tree (folders with __init__.py)."""
    cfg = _config()["tool"]["setuptools"]
    mapped = {name: ROOT / folder for name, folder in cfg.get("package-dir", {}).items()}
    found = {}
    for top in ("cvtinfer", "sim"):
        for init in (ROOT / top).rglob("__init__.py"):
            if "__pycache__" in init.parts:
                continue
            rel = init.parent.relative_to(ROOT)
            found[".".join(rel.parts)] = init.parent
    for name, folder in mapped.items():
        if (folder / "__init__.py").exists():
            found[name] = folder
    return found


def test_every_package_directory_is_listed():
    listed = set(_config()["tool"]["setuptools"]["packages"])
    present = set(_package_dirs())
    assert present - listed == set(), f"add to [tool.setuptools] packages in pyproject.toml: {sorted(present - listed)}"
    assert listed - present == set(), f"listed but not in the tree: {sorted(listed - present)}"


def test_data_files_are_declared():
    data = _config()["tool"]["setuptools"]["package-data"]
    dirs = _package_dirs()
    for name, folder in dirs.items():
        loose = [p for p in folder.iterdir() if p.is_file() and p.suffix not in (".py", ".pyc")]
        for f in loose:
            patterns = data.get(name, []) + [p.split("/", 1)[1] for p in data.get(name.split(".")[0], [])
                                              if "/" in p and p.startswith(folder.name + "/")]
            assert any(f.match(p) for p in patterns), f"{f.relative_to(ROOT)} is not in [tool.setuptools.package-data]"


def test_napari_manifest_entry_point_names_a_shipped_file():
    eps = _config()["project"]["entry-points"]["napari.manifest"]
    module, resource = eps["cvtinfer"].split(":")
    assert (ROOT / Path(*module.split(".")) / resource).is_file()
