"""The import layering of ``navol`` (docs/architecture.md), checked on the source.

Every ``import navol...`` / ``from navol... import`` in every module under
``src/navol`` -- at module level and inside functions -- must point to the same
or a lower layer; parts of one layer do not import each other (``train`` and
``bench``, ``serve``, ``viz`` and ``experiment``); and no set of modules imports itself round,
not even through function-level imports.
"""

from __future__ import annotations

import ast
import textwrap
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"

#: Layer of each top-level part (the first name after ``navol.``); higher imports lower.
LAYERS: dict[str, int] = {
    "": 0, "config": 0, "errors": 0, "seeds": 0, "atomic": 0, "jsonfile": 0,  # foundations (``navol`` itself = "")
    "geometry": 1, "scenes": 2, "nav": 3, "sim": 4, "policy": 5,
    "train": 6, "bench": 6, "serve": 7, "viz": 7, "experiment": 7, "cli": 8,
}
#: Top-level modules that belong to a part of another name (``python -m navol`` is the CLI).
PART_OF = {"__main__": "cli"}


def _modules(src: Path) -> dict[str, Path]:
    """Dotted module name -> file, for every .py below ``src``."""
    out = {}
    for p in sorted(src.rglob("*.py")):
        parts = list(p.relative_to(src).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


def _lazy_exports(tree: ast.Module, package: str) -> dict[str, str]:
    """A package ``__init__``'s ``_EXPORTS = {name: module}`` table (lazy re-exports), as full module names."""
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(getattr(t, "id", None) == "_EXPORTS" for t in node.targets):
            table = ast.literal_eval(node.value)
            return {k: v if v.startswith("navol.") else f"{package}.{v}" for k, v in table.items()}
    return {}


def import_graph(src: Path) -> dict[str, set[tuple[str, int]]]:
    """Module -> {(imported navol module, line)}, module-level and function-level imports alike.

    ``from navol.pkg import Name`` counts as an import of the submodule ``navol.pkg.Name``
    when that is a module, or of the module the package's lazy ``_EXPORTS`` names for it.
    """
    mods = _modules(src)
    trees = {m: ast.parse(p.read_text(encoding="utf-8"), str(p)) for m, p in mods.items()}
    lazy = {m: _lazy_exports(t, m) for m, t in trees.items() if mods[m].name == "__init__.py"}

    def resolve(name: str) -> str:
        while name and name not in mods:
            name = name.rpartition(".")[0]
        return name

    graph: dict[str, set[tuple[str, int]]] = {m: set() for m in mods}
    for m, tree in trees.items():
        package = m if mods[m].name == "__init__.py" else m.rpartition(".")[0]
        for node in ast.walk(tree):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join(up + ([node.module] if node.module else []))
                for a in node.names:
                    sub = f"{base}.{a.name}"
                    targets.append(sub if sub in mods else lazy.get(base, {}).get(a.name, base))
            for t in targets:
                if t == "navol" or t.startswith("navol."):
                    r = resolve(t)
                    if r and r != m:
                        graph[m].add((r, node.lineno))
    return graph


def _part(module: str) -> str:
    parts = module.split(".")
    part = parts[1] if len(parts) > 1 else ""
    return PART_OF.get(part, part)


def layer_violations(graph: dict[str, set[tuple[str, int]]]) -> list[str]:
    """Imports that point up, or sideways between two parts of one layer."""
    bad = []
    for m, deps in sorted(graph.items()):
        a = _part(m)
        if a not in LAYERS:
            bad.append(f"{m}: part {a!r} has no layer in tests/test_layers.py LAYERS")
            continue
        for t, line in sorted(deps):
            b = _part(t)
            if b not in LAYERS:
                bad.append(f"{t}: part {b!r} has no layer in tests/test_layers.py LAYERS")
            elif LAYERS[b] > LAYERS[a] or (LAYERS[b] == LAYERS[a] and a != b and LAYERS[a] > 0):
                bad.append(f"{m}:{line} imports {t} ({b!r} is not below {a!r})")
    return bad


def import_cycles(graph: dict[str, set[tuple[str, int]]]) -> list[list[str]]:
    """Strongly connected sets of more than one module (Tarjan, iterative)."""
    edges = {m: sorted({t for t, _ in deps if t in graph}) for m, deps in graph.items()}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles = []
    for root in sorted(edges):
        if root in index:
            continue
        work = [(root, 0)]
        while work:
            v, i = work.pop()
            if i == 0:
                index[v] = low[v] = len(index)
                stack.append(v)
                on_stack.add(v)
            if i < len(edges[v]):
                work.append((v, i + 1))
                w = edges[v][i]
                if w not in index:
                    work.append((w, 0))
                elif w in on_stack:
                    low[v] = min(low[v], index[w])
                continue
            for w in edges[v]:
                if w in on_stack:
                    low[v] = min(low[v], low[w])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    cycles.append(sorted(comp))
    return cycles


def test_navol_imports_point_only_down():
    graph = import_graph(SRC)
    assert len(graph) > 100 and any(graph.values())  # the walk found the package
    assert layer_violations(graph) == []


def test_navol_has_no_import_cycles_even_through_function_level_imports():
    assert import_cycles(import_graph(SRC)) == []


def _write(root: Path, files: dict[str, str]) -> Path:
    for rel, text in files.items():
        p = root / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(textwrap.dedent(text))
    return root


@pytest.fixture
def fake_src(tmp_path):
    return _write(tmp_path, {
        "navol/__init__.py": "",
        "navol/errors.py": "",
        "navol/nav/__init__.py": "",
        "navol/nav/a.py": "from navol.errors import X\n",
        "navol/nav/b.py": "def f():\n    from navol.nav import a\n",
        "navol/policy/__init__.py": "_EXPORTS = {'Thing': 'navol.policy.thing'}\n",
        "navol/policy/thing.py": "import navol.nav.b\n",
        "navol/train/__init__.py": "",
        "navol/train/loop.py": "from navol.policy import Thing\n",
        "navol/bench/__init__.py": "",
        "navol/bench/run.py": "",
    })


def test_checker_accepts_downward_imports(fake_src):
    graph = import_graph(fake_src)
    assert ("navol.policy.thing", 1) in graph["navol.train.loop"]  # resolved through the lazy table
    assert ("navol.nav.a", 2) in graph["navol.nav.b"]  # function-level import seen
    assert layer_violations(graph) == [] and import_cycles(graph) == []


def test_checker_catches_an_upward_function_level_import(fake_src):
    _write(fake_src, {"navol/nav/a.py": "def g():\n    from navol.train.loop import Thing\n"})
    bad = layer_violations(import_graph(fake_src))
    assert bad == ["navol.nav.a:2 imports navol.train.loop ('train' is not below 'nav')"]


def test_checker_catches_a_sideways_import_between_train_and_bench(fake_src):
    _write(fake_src, {"navol/bench/run.py": "import navol.train.loop\n"})
    assert layer_violations(import_graph(fake_src)) == [
        "navol.bench.run:1 imports navol.train.loop ('train' is not below 'bench')"]


def test_checker_catches_a_cycle_through_a_function_level_import(fake_src):
    _write(fake_src, {"navol/nav/a.py": "def g():\n    from navol.nav.b import f\n"})
    assert import_cycles(import_graph(fake_src)) == [["navol.nav.a", "navol.nav.b"]]


def test_checker_names_a_part_without_a_layer(fake_src):
    _write(fake_src, {"navol/extra.py": "import navol.errors\n"})
    assert layer_violations(import_graph(fake_src)) == ["navol.extra: part 'extra' has no layer in "
                                                        "tests/test_layers.py LAYERS"]
