"""optuna's private names live in one module, tested on the optuna range pyproject.toml pins."""
from __future__ import annotations

import re
import pytest
from importlib import metadata
from pathlib import Path

from packaging.requirements import Requirement
from packaging.specifiers import SpecifierSet

from exodesign.optimize.storage import OPTUNA_TESTED

tomllib = pytest.importorskip("tomllib")          # Python ≥ 3.11

ROOT = Path(__file__).resolve().parents[2]
QUARANTINE = ROOT / "exodesign" / "optimize" / "storage.py"
#: optuna private modules (optuna.x._y), private Study attributes, private functions used.
PRIVATE = re.compile(r"optuna(?:\.\w+)*\._\w+|\._study_id\b|\._storage\b|\b_tell_with_warning\b|"
                     r"\b_create_scoped_session\b|\b_rdb\b")


def test_no_optuna_private_name_outside_the_quarantine():
    hits = []
    for path in sorted((ROOT / "exodesign").rglob("*.py")):
        if path == QUARANTINE:
            continue
        for n, line in enumerate(path.read_text().splitlines(), start=1):
            code = line.split("#", 1)[0]
            if PRIVATE.search(code) and not code.lstrip().startswith(("``", "*")):
                hits.append(f"{path.relative_to(ROOT)}:{n}: {line.strip()}")
    assert hits == []
    assert PRIVATE.search(QUARANTINE.read_text())          # the pattern finds what the quarantine holds


def test_the_installed_optuna_is_the_tested_one_and_pyproject_pins_it():
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    pinned = next(Requirement(d) for d in deps if Requirement(d).name == "optuna")
    assert pinned.specifier == SpecifierSet(OPTUNA_TESTED)
    assert metadata.version("optuna") in SpecifierSet(OPTUNA_TESTED), (
        f"optuna {metadata.version('optuna')} is outside the tested range {OPTUNA_TESTED}: check the private "
        "uses in exodesign/optimize/storage.py, then widen OPTUNA_TESTED and pyproject.toml")
