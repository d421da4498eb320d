"""A command's output starts with its own lines: the known crazyflow/MuJoCo import and
model-building messages are filtered, every other warning still shows."""

import subprocess
import sys

NOISE = ("Failed to import warp", "Failed to import mujoco_warp", "empty prefix")


def _python(code: str, cwd) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=cwd, timeout=300
    )


def test_a_command_prints_only_its_own_lines(tmp_path):
    """``marlmpc eval`` imports crazyflow (and so mujoco.mjx) before it finds no run."""
    code = "from marlmpc.cli import main; main(['eval', 'no_such_run'])"
    out = _python(code, tmp_path)
    assert out.returncode != 0
    assert out.stdout == ""
    assert out.stderr.startswith("marlmpc: no_such_run is neither a run directory nor a shipped")
    assert out.stderr.count("\n") == 1


def test_building_a_crazyflow_sim_is_quiet_but_other_warnings_show(tmp_path):
    code = """
import warnings
import marlmpc  # installs marlmpc.quiet's filter, as library use does
import mujoco
from crazyflow.sim import Sim
Sim(n_worlds=1, n_drones=1)  # attaches the drone spec with an empty prefix
# Another MuJoCo warning (an unstable state) and another Python warning still show.
model = mujoco.MjModel.from_xml_string(
    "<mujoco><worldbody><body><freejoint/><geom size='0.1'/></body></worldbody></mujoco>"
)
data = mujoco.MjData(model)
data.qvel[0] = float("nan")
mujoco.mj_step(model, data)
warnings.warn("a warning that matters")
print("done")
"""
    out = _python(code, tmp_path)
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout == "done\n"
    for noise in NOISE:
        assert noise not in out.stderr
    assert "MuJoCo warning: Nan, Inf or huge value in QVEL" in out.stderr, out.stderr
    assert "UserWarning: a warning that matters" in out.stderr
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
