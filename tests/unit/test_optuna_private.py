"""optuna's private names live in one module (exodesign/optimize/optuna_private.py), tested on the
optuna range it states and pyproject.toml pins."""
from __future__ import annotations

import re
from importlib import metadata
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.specifiers import SpecifierSet

from exodesign.optimize.optuna_private import OPTUNA_TESTED

pytestmark = pytest.mark.fast

tomllib = pytest.importorskip("tomllib")          # Python ≥ 3.11

ROOT = Path(__file__).resolve().parents[2]
QUARANTINE = ROOT / "exodesign" / "optimize" / "optuna_private.py"
#: optuna private modules (optuna.x._y) and the private optuna names exodesign has ever needed.
PRIVATE = re.compile(r"optuna(?:\.\w+)*\._\w+|\._study_id\b|\._storage\b|\._trial_id\b|\b_tell_with_warning\b|"
                     r"\b_create_scoped_session\b|\b_rdb\b|\._replay_result\b|\._sync_with_backend\b|"
                     r"\b_GENERATION_KEY\b|\b_PARENT_CACHE_KEY_PREFIX\b|\._is_multivariate\b|"
                     r"\._get_generation_key\b|\._get_trials\b")
#: Names with one leading underscore defined anywhere (def / class / assignment / attribute).
DEFINED = re.compile(r"(?:\bdef|\bclass)\s+(_[A-Za-z]\w*)|\bself\.(_[A-Za-z]\w*)\s*(?::[^=\n]*)?=[^=]|"
                     r"^\s*(_[A-Za-z]\w*)\s*(?::[^=\n]*)?=[^=]", re.M)
#: Uses of a private name: an attribute (x._name), an import (import _name / from … import _name).
USED = re.compile(r"\.(_[A-Za-z]\w*)\b|\bimport\s+(_[A-Za-z]\w*)|\bimport\s+\(?[^)\n]*\b(_[A-Za-z]\w*)")


def _code_lines(path: Path):
    for n, line in enumerate(path.read_text().splitlines(), start=1):
        code = line.split("#", 1)[0]
        if code.strip() and not code.lstrip().startswith(("``", "*", '"""', "'''")):
            yield n, code


def _defined(paths) -> set[str]:
    out: set[str] = set()
    for p in paths:
        for m in DEFINED.finditer(p.read_text()):
            out.update(g for g in m.groups() if g)
    return out


def _package_files():
    return sorted((ROOT / "exodesign").rglob("*.py"))


def test_no_optuna_private_name_outside_the_quarantine():
    hits = []
    for path in _package_files():
        if path == QUARANTINE:
            continue
        for n, code in _code_lines(path):
            if PRIVATE.search(code):
                hits.append(f"{path.relative_to(ROOT)}:{n}: {code.strip()}")
    assert hits == []
    assert PRIVATE.search(QUARANTINE.read_text())          # the pattern finds what the quarantine holds


def test_no_other_private_optuna_attribute_is_used_outside_the_quarantine():
    """Beyond the list above: any ``._name`` / ``import _name`` whose name optuna defines and
    exodesign does not (so it can only be optuna's) is a private use."""
    import optuna

    optuna_defined = _defined(Path(optuna.__file__).parent.rglob("*.py"))
    ours = _defined(_package_files())
    suspicious = (optuna_defined - ours) - {n for n in optuna_defined if n.startswith("__")}
    hits = []
    for path in _package_files():
        if path == QUARANTINE:
            continue
        for n, code in _code_lines(path):
            for m in USED.finditer(code):
                name = next(g for g in m.groups() if g)
                if name in suspicious:
                    hits.append(f"{path.relative_to(ROOT)}:{n}: {name}: {code.strip()}")
    assert hits == []


def test_the_grep_finds_a_private_use():
    sample = "x = study._storage\nfrom optuna.study._tell import _tell_with_warning\nrr = s._replay_result\n"
    assert len([ln for ln in sample.splitlines() if PRIVATE.search(ln)]) == 3


def test_the_installed_optuna_is_the_tested_one_and_pyproject_pins_it():
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    pinned = next(Requirement(d) for d in deps if Requirement(d).name == "optuna")
    assert pinned.specifier == SpecifierSet(OPTUNA_TESTED)
    assert f"``{OPTUNA_TESTED}``" in QUARANTINE.read_text() or OPTUNA_TESTED in QUARANTINE.read_text()
    assert metadata.version("optuna") in SpecifierSet(OPTUNA_TESTED), (
        f"optuna {metadata.version('optuna')} is outside the tested range {OPTUNA_TESTED}: check the private "
        "uses in exodesign/optimize/optuna_private.py, then widen OPTUNA_TESTED and pyproject.toml")
