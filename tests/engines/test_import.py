"""exodesign.engines imports without opensim or mujoco; calling an engine function then says why."""
import subprocess
import sys
import textwrap

import pytest

pytestmark = pytest.mark.fast


def test_engines_import_without_opensim_and_mujoco():
    code = textwrap.dedent("""
        import sys
        sys.modules["opensim"] = None   # makes "import opensim" raise ImportError
        sys.modules["mujoco"] = None
        import exodesign.engines as e
        import exodesign.engines.opensim_model as om
        import exodesign.engines.mujoco_model as mm
        import exodesign.engines.throughput as tp
        from exodesign.presets import paper_design
        assert not e.available("opensim") and not e.available("mujoco")
        text = mm.build_mjcf(paper_design(), 1.7)      # plain text, no mujoco needed
        assert 'angle="radian"' in text
        try:
            om.build_opensim_model(paper_design(), 1.7)
        except e.EngineUnavailable as err:
            assert "opensim" in str(err)
        else:
            raise SystemExit("expected EngineUnavailable")
        runs = tp.run_all(paper_design(), [[[0.1, 0.2, 0.0]]], [[[0.0, 0.0, 0.0]]], [1.7])
        assert set(runs) == {"exodesign"}, runs
        print("ok")
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"
