"""``marlmpc train`` end to end: presets, field overrides, run directory rules, resume."""

import subprocess
import sys

import pytest

from marlmpc.mappo.run import read_metrics


def marlmpc(*args, cwd=None):
    code = "import sys; from marlmpc.cli import main; main(sys.argv[1:])"
    return subprocess.run(
        [sys.executable, "-c", code, *args], capture_output=True, text=True, cwd=cwd, timeout=600
    )


def test_bad_preset_and_field_names_are_named():
    out = marlmpc("train", "landing_mcp")
    assert out.returncode != 0 and "landing_mpc" in out.stderr + out.stdout
    out = marlmpc("train", "landing_mpc", "--ppo.learning-rate", "3")
    assert out.returncode != 0 and "--ppo.learning-rate" in out.stderr + out.stdout
    out = marlmpc("train")
    assert out.returncode != 0 and "name a preset" in out.stderr


@pytest.mark.slow
@pytest.mark.integration
def test_train_writes_a_run_refuses_to_overwrite_and_resumes(tmp_path):
    small = ["--ppo.n-worlds", "8", "--ppo.rollout-length", "16", "--ppo.minibatches", "2"]
    small += ["--ppo.epochs", "1", "--actor.hidden", "16", "--critic.hidden", "16"]
    args = ["train", "landing_mlp", "--name", "tiny", *small, "--total-world-steps", "256"]
    args += ["--checkpoint-every", "1", "--runs", str(tmp_path)]
    out = marlmpc(*args)
    assert out.returncode == 0, out.stderr[-2000:]
    run_dir = tmp_path / "tiny"
    assert {"config.yaml", "metrics.csv", "checkpoint.npz", "checkpoint.json", "tb"} <= {
        p.name for p in run_dir.iterdir()
    }
    assert [r["iteration"] for r in read_metrics(run_dir)] == [1.0, 2.0]
    again = marlmpc(*args)
    assert again.returncode != 0 and "--force" in again.stderr
    # Resuming a finished run continues from its checkpoint and leaves its metrics as they were.
    res = marlmpc("train", "--resume", str(run_dir))
    assert res.returncode == 0, res.stderr[-2000:]
    assert [r["iteration"] for r in read_metrics(run_dir)] == [1.0, 2.0]
    missing = marlmpc("train", "--resume", str(tmp_path / "nothing"))
    assert missing.returncode != 0 and "no checkpoint" in missing.stderr
