"""Every Python example in the README and docs/ runs, and every docstring example passes.

A fenced block opened with ```` ```python ```` is executed (blocks of one file share a
namespace, in order, inside a temporary working directory); ```` ```python no-run ```` marks
a block that is shown but not run (e.g. one that needs a user's own file).
"""

from __future__ import annotations

import doctest
import importlib
import os
import pkgutil
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = sorted([ROOT / "README.md", *(ROOT / "docs").glob("*.md")])
FENCE = re.compile(r"^```python[ \t]*(?P<opts>[^\n]*)\n(?P<code>.*?)^```", re.S | re.M)


def python_blocks(path: Path) -> list[str]:
    return [m["code"] for m in FENCE.finditer(path.read_text()) if "no-run" not in m["opts"]]


@pytest.mark.parametrize("doc", [d for d in DOCS if d.exists() and python_blocks(d)], ids=lambda p: p.name)
def test_doc_examples_run(doc, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    namespace: dict = {"__name__": f"docs_{doc.stem}"}
    for i, code in enumerate(python_blocks(doc)):
        try:
            exec(compile(code, f"{doc.name}[block {i}]", "exec"), namespace)
        except Exception as exc:  # pragma: no cover - the message is the point
            raise AssertionError(f"{doc.name}, python block {i} failed: {type(exc).__name__}: {exc}") from exc


def _modules(package: str) -> list[str]:
    pkg = importlib.import_module(package)
    names = [package]
    for info in pkgutil.walk_packages(pkg.__path__, prefix=f"{package}."):
        names.append(info.name)
    return names


@pytest.mark.parametrize("module", _modules("cvtinfer") + _modules("sim") if (ROOT / "sim").exists() else _modules("cvtinfer"))
def test_docstring_examples(module, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    os.environ.setdefault("MPLBACKEND", "Agg")
    mod = importlib.import_module(module)
    failures, _ = doctest.testmod(mod, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE, verbose=False)
    assert failures == 0, f"{failures} docstring example(s) failed in {module}"
