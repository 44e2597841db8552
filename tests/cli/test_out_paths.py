"""``--out`` where a file is in the way (``afile/sub``): every command says so in one line, exit 2,
and writes nothing — no traceback, no stray folder."""
from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner

from exodesign.cli import cli

pytestmark = pytest.mark.fast

STUDY = Path(__file__).resolve().parents[2] / "studies" / "default.yaml"


def _commands(tmp: Path, out: Path) -> dict[str, list[str]]:
    design = tmp / "paper.yaml"
    CliRunner().invoke(cli, ["preset", "paper", "--out", str(design)])
    return {
        "optimize": ["optimize", str(STUDY), "--trials", "10", "--out", str(out)],
        "sweep": ["sweep", str(STUDY), "--heights", "170", "--trials", "10", "--out", str(out)],
        "evaluate": ["evaluate", str(design), "--subjects", "wbds-walk-s01", "--no-figures", "--out", str(out)],
        "export": ["export", str(design), "--format", "yaml", "--out", str(out / "d.yaml")],
        "preset": ["preset", "paper", "--out", str(out / "d.yaml")],
        "imu": ["imu", str(tmp / "walk.txt"), "--mapping", str(tmp / "map.yaml"), "--out", str(out / "g.csv")],
    }


@pytest.mark.parametrize("command", ["optimize", "sweep", "evaluate", "export", "preset", "imu"])
def test_out_below_a_file(tmp_path, command):
    blocker = tmp_path / "afile"
    blocker.write_text("a file\n")
    args = _commands(tmp_path, blocker / "sub")[command]
    before = sorted(p.name for p in tmp_path.iterdir())
    r = CliRunner().invoke(cli, args)
    assert r.exit_code == 2, (r.output, r.exception)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), r.stderr
    assert f"{blocker} is a file, not a folder" in lines[0] and "--out" in lines[0], lines[0]
    assert blocker.read_text() == "a file\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == before
