"""The shipped IMU data: licence, attribution, the files the tests read."""
from __future__ import annotations

import pytest

from .conftest import DATA, GAITMAP, OPENSENSE

pytestmark = pytest.mark.fast


@pytest.mark.parametrize("folder,licence,first_words", [
    (OPENSENSE, "LICENSE.txt", "Apache License"),
    (GAITMAP, "LICENSE", "AGPL3 License"),
])
def test_licence_and_attribution(folder, licence, first_words):
    text = (folder / licence).read_text()
    assert text.strip().startswith(first_words)
    att = (folder / "ATTRIBUTION.md").read_text()
    for word in ("Dataset", "Source", "Licence", "Files copied"):
        assert word in att
    assert folder.name in (DATA / "README.md").read_text()
    # every shipped data file is named in the attribution
    for p in folder.iterdir():
        if p.name not in ("ATTRIBUTION.md",) and not p.name.startswith("MT_"):
            assert p.name in att, p.name
    assert "MIT License" in (GAITMAP / "LICENSE").read_text()


def test_copied_files_present_and_small():
    assert len(list(OPENSENSE.glob("MT_*.txt"))) == 7
    total = sum(p.stat().st_size for p in DATA.rglob("*") if p.is_file())
    assert total < 8_000_000          # no mocap, no torso: about 5.6 MB
