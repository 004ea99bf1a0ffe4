"""Every ``navol`` name the benchmark scripts import (also inside their functions) exists.

The scripts under benchmarks/ are documented commands but are not run by the suite; a module
rename must not leave one of them failing on its first import.
"""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = sorted((ROOT / "benchmarks").glob("*.py"))


def _navol_imports(path: Path) -> list[tuple[str, str | None]]:
    """(module, name) for every ``from navol... import name`` and (module, None) for ``import navol...``."""
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "navol":
            out += [(node.module, a.name) for a in node.names]
        elif isinstance(node, ast.Import):
            out += [(a.name, None) for a in node.names if a.name.split(".")[0] == "navol"]
    return out


def _missing(module: str, name: str | None) -> str | None:
    try:
        mod = importlib.import_module(module)
    except ImportError as e:
        return f"{module}: {e}"
    if name is None or hasattr(mod, name):
        return None
    try:
        importlib.import_module(f"{module}.{name}")
    except ImportError:
        return f"{module} has no {name}"
    return None


@pytest.mark.parametrize("script", SCRIPTS, ids=[p.name for p in SCRIPTS])
def test_benchmark_script_imports_resolve(script):
    problems = [m for m in (_missing(mod, name) for mod, name in _navol_imports(script)) if m]
    assert not problems, f"{script.name}: {problems}"


def test_the_check_catches_a_missing_name(tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("def f():\n    from navol.train.policy_init import no_such_builder\n")
    found = [_missing(m, n) for m, n in _navol_imports(bad)]
    assert found == ["navol.train.policy_init has no no_such_builder"]
