"""The shipped study files validate, and the exported JSON Schema is the schema of the code."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from exodesign.study import load_study, study_json_schema

pytestmark = pytest.mark.fast

STUDIES = sorted((Path(__file__).parents[2] / "studies").glob("*.yaml"))


@pytest.mark.parametrize("path", STUDIES, ids=[p.stem for p in STUDIES])
def test_shipped_study_validates(path):
    study, _ = load_study(path)
    assert study.name == path.stem


def test_schema_file_is_current():
    shipped = json.loads((Path(__file__).parents[2] / "studies" / "study.schema.json").read_text())
    assert shipped == json.loads(json.dumps(study_json_schema()))
