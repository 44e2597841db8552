"""Every test module names its tier: a module-level ``pytestmark`` holding exactly one of
``pytest.mark.fast`` and ``pytest.mark.slow`` (the fast tier is ``pytest -m "not slow"``).

A test of a fast module may still be ``@pytest.mark.slow`` (it then runs in the full suite only);
``fast`` is a module mark only, so no test of a slow module is fast. Read with ``ast``, not imported.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

pytestmark = pytest.mark.fast

TESTS = Path(__file__).resolve().parent
TIERS = ("fast", "slow")
MODULES = sorted(TESTS.rglob("test_*.py"))


def _mark_name(node: ast.AST) -> str | None:
    """``pytest.mark.NAME`` or ``pytest.mark.NAME(...)`` → NAME; anything else → None."""
    if isinstance(node, ast.Call):
        node = node.func
    if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Attribute) and node.value.attr == "mark"
            and isinstance(node.value.value, ast.Name) and node.value.value.id == "pytest"):
        return node.attr
    return None


def module_marks(tree: ast.Module) -> list[str] | None:
    """The mark names of the module-level ``pytestmark`` (a mark, or a list/tuple of marks); None
    when the module assigns none."""
    marks = None
    for stmt in tree.body:
        if isinstance(stmt, ast.Assign):
            targets, value = stmt.targets, stmt.value
        elif isinstance(stmt, ast.AnnAssign) and stmt.value is not None:
            targets, value = [stmt.target], stmt.value
        else:
            continue
        if not any(isinstance(t, ast.Name) and t.id == "pytestmark" for t in targets):
            continue
        items = value.elts if isinstance(value, (ast.List, ast.Tuple)) else [value]
        marks = [_mark_name(e) or ast.unparse(e) for e in items]
    return marks


def tier_problem(path: Path) -> str | None:
    """Why ``path`` breaks the tier convention, or None when it keeps it."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    marks = module_marks(tree)
    if marks is None:
        return "no module-level pytestmark (give it pytest.mark.fast or pytest.mark.slow)"
    tiers = [m for m in marks if m in TIERS]
    if len(tiers) != 1:
        return f"module-level pytestmark names {tiers or 'no tier'}: exactly one of pytest.mark.fast, pytest.mark.slow"
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            if any(_mark_name(d) == "fast" for d in node.decorator_list):
                return f"line {node.lineno}: {node.name} is marked fast: fast is a module mark only"
    return None


def _rel(path: Path) -> str:
    return str(path.relative_to(TESTS.parent))


def test_test_modules_are_found():
    assert len(MODULES) > 50 and Path(__file__).resolve() in MODULES


@pytest.mark.parametrize("path", MODULES, ids=_rel)
def test_every_test_module_names_one_tier(path):
    problem = tier_problem(path)
    assert problem is None, f"{_rel(path)}: {problem}"


def test_the_check_names_what_breaks_the_convention(tmp_path):
    """The checker itself, on files that break the convention in each way (and ones that keep it)."""
    cases = {
        "none.py": ("import pytest\n\ndef test_a():\n    pass\n", "no module-level pytestmark"),
        "other.py": ("import pytest\npytestmark = pytest.mark.engines\n", "names no tier"),
        "both.py": ("import pytest\npytestmark = [pytest.mark.fast, pytest.mark.slow]\n", "['fast', 'slow']"),
        "nested.py": ("import pytest\ndef f():\n    pytestmark = pytest.mark.fast\n", "no module-level pytestmark"),
        "fast_test.py": ("import pytest\npytestmark = pytest.mark.slow\n\n@pytest.mark.fast\ndef test_a():\n"
                         "    pass\n", "line 5: test_a is marked fast"),
        "fast.py": ("import pytest\npytestmark = pytest.mark.fast\n\n@pytest.mark.slow\ndef test_a():\n    pass\n",
                    None),
        "list.py": ("import pytest\npytestmark = [pytest.mark.slow, pytest.mark.engines]\n", None),
    }
    for name, (text, says) in cases.items():
        path = tmp_path / name
        path.write_text(text)
        problem = tier_problem(path)
        if says is None:
            assert problem is None, (name, problem)
        else:
            assert problem is not None and says in problem, (name, problem)
