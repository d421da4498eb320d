"""``marlmpc train`` end to end: presets, field overrides, run directory rules, resume."""

import os
import subprocess
import sys

import pytest

from marlmpc.mappo.run import read_metrics


def marlmpc(*args, cwd=None, env=None):
    code = "import sys; from marlmpc.cli import main; main(sys.argv[1:])"
    return subprocess.run(
        [sys.executable, "-c", code, *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=600,
        env=None if env is None else {**os.environ, **env},
    )


def test_bad_preset_and_field_names_are_named():
    out = marlmpc("train", "landing_mcp")
    assert out.returncode != 0 and "landing_mpc" in out.stderr + out.stdout
    out = marlmpc("train", "landing_mpc", "--ppo.learning-rate", "3")
    assert out.returncode != 0 and "--ppo.learning-rate" in out.stderr + out.stdout
    out = marlmpc("train")
    assert out.returncode != 0 and "name a preset" in out.stderr


def test_bad_device_counts_are_named_before_a_run_directory_is_made(tmp_path):
    two = {"XLA_FLAGS": "--xla_force_host_platform_device_count=2"}
    for count, why in (("3", "asked for 3 devices"), ("two", "'auto' or a count")):
        out = marlmpc("train", "landing_mlp", "--devices", count, "--runs", str(tmp_path), env=two)
        assert out.returncode != 0 and "--devices" in out.stderr and why in out.stderr
    out = marlmpc("train", "landing_mlp", "--ppo.n-worlds", "9", "--ppo.minibatches", "1",
                  "--devices", "2", "--runs", str(tmp_path), env=two)  # fmt: skip
    assert out.returncode != 0 and "9 worlds do not split over 2 devices" in out.stderr
    assert not any(tmp_path.iterdir())


@pytest.mark.slow
@pytest.mark.integration
def test_train_writes_a_run_split_over_two_devices_refuses_to_overwrite_and_resumes(tmp_path):
    """One training serves every check (each `marlmpc train` compiles its iteration anew;
    an unsplit training from the command line is in test_mappo_signals.py)."""
    small = ["--ppo.n-worlds", "8", "--ppo.rollout-length", "16", "--ppo.minibatches", "2"]
    small += ["--ppo.epochs", "1", "--actor.hidden", "16", "--critic.hidden", "16"]
    args = ["train", "landing_mlp", "--name", "tiny", *small, "--total-world-steps", "256"]
    args += ["--checkpoint-every", "1", "--devices", "2", "--runs", str(tmp_path)]
    two = {"XLA_FLAGS": "--xla_force_host_platform_device_count=2"}
    out = marlmpc(*args, env=two)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "rollout split by worlds over 2 cpu devices" in out.stdout
    run_dir = tmp_path / "tiny"
    assert {"config.yaml", "metrics.csv", "checkpoint.npz", "checkpoint.json", "tb"} <= {
        p.name for p in run_dir.iterdir()
    }
    assert [r["iteration"] for r in read_metrics(run_dir)] == [1.0, 2.0]
    again = marlmpc(*args, env=two)
    assert again.returncode != 0 and "--force" in again.stderr
    # Resuming a finished run continues from its checkpoint and leaves its metrics as they
    # were, here on one device.
    res = marlmpc("train", "--resume", str(run_dir), "--devices", "1", env=two)
    assert res.returncode == 0 and "split by worlds" not in res.stdout, res.stderr[-2000:]
    assert [r["iteration"] for r in read_metrics(run_dir)] == [1.0, 2.0]
    missing = marlmpc("train", "--resume", str(tmp_path / "nothing"))
    assert missing.returncode != 0 and "no checkpoint" in missing.stderr


def test_training_success_rates_pool_episodes(tmp_path):
    from marlmpc.cli.training import training_success_rates

    rows = [(0.0, 0), (0.5, 4), (1.0, 1), (0.25, 8), (0.0, 2)]  # (success_rate, episodes)
    csv = tmp_path / "metrics.csv"
    csv.write_text("iteration,success_rate,episodes\n")
    with csv.open("a") as f:
        for i, (rate, n) in enumerate(rows):
            f.write(f"{i + 1},{rate},{n}\n")
    first, last = training_success_rates(csv, window=2)
    assert first == pytest.approx(2 / 4)  # iterations 1-2: 0 of 0 and 2 of 4 landed
    assert last == pytest.approx(2 / 10)  # iterations 4-5: 2 of 8 and 0 of 2


def test_mpc_cost_of_the_quickstart_reaches_each_agents_actor_and_bad_groups_are_named():
    from marlmpc.cli.training import QUICKSTART, QUICKSTART_PRESET
    from marlmpc.mappo.learners import Learners
    from marlmpc.mappo.presets import load_preset
    from marlmpc.mappo.run import make_env

    overrides = {k: v for k, v in QUICKSTART.items() if k not in ("name", "max_minutes")}
    config = load_preset(QUICKSTART_PRESET, {**overrides, "ppo": {"n_worlds": 2}})
    env = make_env(config)
    learners = Learners.build(env, config.actor, config.critic)
    drone, rover = learners.actors["drone"], learners.actors["rover"]
    # Drone (one cost for all stages: 16 references, then 16 weights): horizontal position
    # weights at log10 2.1 of [-3, 3] (sigmoid 0.85), horizontal velocity 0.9 (0.65), height
    # reference -0.1 m of [-0.5, 0.5] (0.4). The rover shares only position_xy.
    s = drone.layout.init_sigmoid
    assert s[16 + 0] == pytest.approx(0.85) and s[16 + 6] == pytest.approx(0.65)
    assert s[2] == pytest.approx(0.4) and s[0] == pytest.approx(0.5)
    r = rover.layout.init_sigmoid
    assert r[9 + 0] == pytest.approx(0.85) and r[9 + 3] == pytest.approx(0.5)
    bad = load_preset("landing_mpc", {"actor": {"mpc_cost": {"wings": {"weight_init": 0.5}}}})
    with pytest.raises(ValueError, match="mpc_cost: unknown groups \\['wings'\\]"):
        Learners.build(make_env(bad), bad.actor, bad.critic)


@pytest.mark.parametrize("preset", ["landing_mlp", "pursuit_evasion_mpc"])
def test_a_named_preset_trains_its_own_settings(monkeypatch, preset):
    """Regression: tyro laid the command's default config over the first preset, so
    ``train landing_mlp`` trained TrainConfig's defaults under an empty name."""
    import tyro

    from marlmpc.cli import commands, training
    from marlmpc.mappo.presets import load_preset

    got = {}
    monkeypatch.setattr(training, "train_command", lambda config, *a: got.setdefault("c", config))
    with pytest.raises(SystemExit):
        tyro.cli(commands.train_command(), args=[preset, "--seed", "3"])
    want = load_preset(preset, {"seed": 3})
    assert got["c"] == want and got["c"].name == preset
