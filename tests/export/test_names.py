"""A design named with spaces, slashes or XML specials exports to files both engines load."""
from __future__ import annotations

import dataclasses

import pytest

from exodesign.export.command import export
from exodesign.presets import paper_design

pytestmark = [pytest.mark.slow, pytest.mark.engines]

NAME = "my design <a&b> / 'x' -- \"y\""


@pytest.mark.parametrize("fmt", ["osim", "mjcf"])
def test_special_characters_in_the_design_name(tmp_path, fmt):
    d = dataclasses.replace(paper_design(), name=NAME, description="a <b> & c -- d")
    src = tmp_path / "d.yaml"
    d.to_yaml(src)
    out = tmp_path / f"leg.{fmt}"
    export(src, None, fmt, out, 1.75)
    if fmt == "osim":
        opensim = pytest.importorskip("opensim")
        model = opensim.Model(str(out))
        model.initSystem()
        assert model.getName().startswith("exo_my_design")
        assert all(c.isalnum() or c in "_.-" for c in model.getName())
    else:
        mujoco = pytest.importorskip("mujoco")
        m = mujoco.MjModel.from_xml_path(str(out))
        assert m.ntendon == 6
