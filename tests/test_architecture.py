"""Where knowledge lives: no import circle, sim never imports cvtinfer, no scene name decides physics."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("cvtinfer", "sim")
SCENE_NAMES = {"none", "static", "cyclic", "quench", "static_surrogate"}


def _modules() -> dict[str, Path]:
    mods = {}
    for pkg in PACKAGES:
        for f in (ROOT / pkg).rglob("*.py"):
            parts = f.relative_to(ROOT).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            mods[name] = f
    return mods


def _import_graph() -> dict[str, set[str]]:
    """Module -> modules it imports anywhere (top level or inside functions)."""
    mods = _modules()
    graph = {m: set() for m in mods}
    for m, f in mods.items():
        package = m if f.name == "__init__.py" else m.rpartition(".")[0]
        for node in ast.walk(ast.parse(f.read_text(), str(f))):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join(up + ([base] if base else []))
                targets = [base] + [f"{base}.{a.name}" for a in node.names]
            else:
                continue
            for t in targets:
                while t and t not in mods:
                    t = t.rpartition(".")[0]
                if t and t != m:
                    graph[m].add(t)
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_import_circle():
    assert _cycles(_import_graph()) == []


def test_the_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_sim_never_imports_cvtinfer():
    graph = _import_graph()
    bad = sorted((m, t) for m, ts in graph.items() if m.startswith("sim") for t in ts if t.startswith("cvtinfer"))
    assert bad == []


def _name_comparisons(path: Path):
    """(line, text) of comparisons of anything with a built-in scene name in a source file."""
    tree = ast.parse(path.read_text(), str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Compare):
            consts = []
            for side in [node.left, *node.comparators]:
                if isinstance(side, ast.Constant):
                    consts.append(side.value)
                elif isinstance(side, (ast.Tuple, ast.List, ast.Set)):
                    consts += [e.value for e in side.elts if isinstance(e, ast.Constant)]
            text = ast.unparse(node)
            # "none" is also a projection; a comparison with a scene name is about a scene or a name
            if SCENE_NAMES & {c for c in consts if isinstance(c, str)} and ("scene" in text.lower() or "name" in text):
                yield node.lineno, text


@pytest.mark.parametrize("path", sorted(p.relative_to(ROOT) for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")),
                         ids=str)
def test_no_scene_name_decides_physics(path):  # noqa: D103
    """A scene means what its effects mean; its name is a label (built-in names only pick builders)."""
    assert list(_name_comparisons(ROOT / path)) == []


def test_the_scene_name_check_would_see_the_old_shortcuts(tmp_path):
    old = tmp_path / "old.py"
    old.write_text('def f(scene_name, card):\n    if scene_name in ("cyclic", "static_surrogate"):\n        pass\n'
                   '    return card.get("scene") in (None, "static")\n')
    assert [line for line, _ in _name_comparisons(old)] == [2, 4]
