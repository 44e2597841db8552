"""``exodesign export`` from a real run folder: every format written, bad ids refused."""
from __future__ import annotations

import pytest

from exodesign.geometry import Design

from .helpers import run_cli

pytestmark = pytest.mark.slow   # the whole default study's run


def test_recommended_design_in_every_format(default_study_run, tmp_path):
    for out, extra in (("d.yaml", []), ("leg.osim", ["--height", "1.80"]), ("leg.xml", ["--format", "mjcf"]),
                       ("cycles.mot", ["--gait", "walking"])):
        r = run_cli("export", default_study_run, "--design", "recommended", "--out", tmp_path / out, *extra)
        assert r.returncode == 0, r.stderr
        assert (tmp_path / out).exists()
    d = Design.from_yaml(tmp_path / "d.yaml")
    assert d.tendon == "standing" and len(d.muscles) == 6
    assert "McKibbenActuator" in (tmp_path / "leg.osim").read_text()
    assert 'angle="radian"' in (tmp_path / "leg.xml").read_text()


def test_unknown_design_id_is_refused(default_study_run, tmp_path):
    r = run_cli("export", default_study_run, "--design", "123456789", "--out", tmp_path / "x.yaml")
    assert r.returncode == 2 and "--design" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "x.yaml").exists()
