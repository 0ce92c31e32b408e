"""No import cycle among the modules of src/: every package imports one way.

The graph is read from the source with ``ast`` (nothing is imported), and it
counts imports inside function bodies too: a cycle hidden in a function still
ties the two modules together. An import names the most specific module it
reaches (``from m3imic_train import env`` is ``m3imic_train.env``; ``from
m3imic_core.robot import JOINT_NAMES`` is ``m3imic_core.robot``).
"""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def source_modules() -> dict[str, Path]:
    """Dotted name -> file of every module of every Python package under src/ (tests excluded)."""
    mods = {}
    for pkg in sorted(p for p in (ROOT / "src").glob("*/*") if (p / "__init__.py").is_file()):
        for f in pkg.rglob("*.py"):
            rel = f.relative_to(pkg.parent).with_suffix("")
            parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
            mods[".".join(parts)] = f
    return mods


def _imports(name: str, path: Path, mods: dict[str, Path]) -> set[str]:
    """The source modules ``name`` imports, anywhere in its file."""
    is_pkg = path.name == "__init__.py"
    out = set()

    def add(target: str) -> None:
        while target and target not in mods:  # a name inside a module -> the module
            target = target.rpartition(".")[0]
        if target and target != name:
            out.add(target)

    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            for a in node.names:
                add(a.name)
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: from the importing module's package
                base = name.split(".") if is_pkg else name.split(".")[:-1]
                base = base[: len(base) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            for a in node.names:
                add(f"{module}.{a.name}" if f"{module}.{a.name}" in mods else module)
    return out


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan), each sorted."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_cycle_finder_sees_a_cycle_and_a_chain():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": {"c"}, "c": set()}) == []


def test_src_modules_are_found_with_their_imports():
    mods = source_modules()
    assert {"m3imic_core.robot", "m3imic_train.env", "m3imic_ros.references"} <= set(mods)
    assert "m3imic_train.env_config" in _imports(
        "m3imic_train.config", mods["m3imic_train.config"], mods
    )


def test_no_import_cycle_in_src():
    mods = source_modules()
    graph = {name: _imports(name, path, mods) for name, path in mods.items()}
    found = cycles(graph)
    assert not found, (
        "import cycles in src/ (each line: modules that import each other):\n"
        + "\n".join(" <-> ".join(c) for c in found)
    )
