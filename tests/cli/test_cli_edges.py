"""The command line's edges: each bad input exits with one line naming the problem."""

import pytest

from marlmpc.cli import main
from marlmpc.envs import registered
from marlmpc.mappo.presets import load_preset, preset_names


def _exit_message(capsys, argv) -> str:
    with pytest.raises(SystemExit) as info:
        main(argv)
    message = str(info.value.code)
    assert "\n" not in message and "Traceback" not in capsys.readouterr().err
    return message


def test_an_out_of_range_level_or_no_trials_is_one_line(capsys):
    assert _exit_message(capsys, ["eval", "landing_mlp_256x2", "--level", "9"]) == (
        "marlmpc: level must be in 1..6, got 9"
    )
    assert _exit_message(capsys, ["trajectories", "landing_mlp_256x2", "--trials", "0"]) == (
        "marlmpc trajectories: --trials must be at least 1, got 0"
    )
    assert _exit_message(capsys, ["eval", "landing_mlp_256x2", "--episodes", "0"]) == (
        "marlmpc eval: --episodes must be at least 1, got 0"
    )


def test_a_wrong_preset_lists_the_presets(capsys):
    message = _exit_message(capsys, ["train", "landing_mpcc"])
    assert message.startswith("marlmpc train: unknown preset 'landing_mpcc'; presets: ")
    assert all(name in message for name in preset_names())
    message = _exit_message(capsys, ["train", "--runs", "/tmp/x", "nope"])
    assert "unknown preset 'nope'" in message


def test_an_unknown_run_or_command_is_one_line(capsys):
    assert "is neither a run directory nor a shipped policy" in _exit_message(
        capsys, ["eval", "no_such_run"]
    )
    assert _exit_message(capsys, ["evaluate"]) == "marlmpc: unknown command 'evaluate'"


def test_bench_inference_help_shows_only_its_own_flags(capsys):
    with pytest.raises(SystemExit):
        main(["bench", "inference", "--help"])
    text = capsys.readouterr().out
    assert "--repeats" in text and "--out" in text
    assert "--quick" not in text and "--episodes" not in text


def test_one_name_per_task_across_registry_and_presets():
    names = set(registered())
    for preset in preset_names():
        env = load_preset(preset).env
        task = env.split(":")[0]
        assert env in names or task == "jaxmarl", f"preset {preset}: unknown env {env}"
        assert preset.startswith(task), f"preset {preset} is not named after its task {task}"


def test_the_compilation_cache_folder_is_the_users_and_overridable(monkeypatch, tmp_path):
    from marlmpc.cli.app import compilation_cache_dir

    monkeypatch.delenv("MARLMPC_JAX_CACHE", raising=False)
    monkeypatch.delenv("JAX_COMPILATION_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert compilation_cache_dir() == tmp_path / "marlmpc" / "jax"
    monkeypatch.setenv("JAX_COMPILATION_CACHE_DIR", "/elsewhere")  # JAX's own setting wins
    assert compilation_cache_dir() is None
    monkeypatch.setenv("MARLMPC_JAX_CACHE", str(tmp_path / "mine"))
    assert compilation_cache_dir() == tmp_path / "mine"
    monkeypatch.setenv("MARLMPC_JAX_CACHE", "off")
    assert compilation_cache_dir() is None


def test_train_refuses_an_existing_run_and_an_unusable_resume_before_compiling(capsys, tmp_path):
    """The CLI halves of the slow end-to-end training test: an existing run directory is
    refused (naming --force and --resume), a resume of an unusable checkpoint is one line."""
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "notes.txt").write_text("keep")
    message = _exit_message(
        capsys, ["train", "landing_mlp", "--runs", str(tmp_path), "--name", "x"]
    )
    assert "already exists" in message and "--force" in message and "--resume" in message
    assert (tmp_path / "x" / "notes.txt").read_text() == "keep"
    (tmp_path / "x" / "config.yaml").write_text(load_preset_text("landing_mlp"))
    (tmp_path / "x" / "checkpoint.npz").write_text("not a checkpoint\n")
    message = _exit_message(capsys, ["train", "--resume", str(tmp_path / "x")])
    assert (
        message.startswith("marlmpc train: cannot resume") and "not a marlmpc checkpoint" in message
    )


def test_train_takes_its_preset_from_a_config_file(tmp_path):
    from pathlib import Path

    from marlmpc.cli.app import _train_args
    from marlmpc.mappo.presets import load_preset_file

    preset = tmp_path / "my_landing.yaml"
    preset.write_text("env: landing\nactor: {kind: mlp, hidden: [16]}\ntotal_world_steps: 4096\n")
    args = _train_args(["--seed", "1", "--config", str(preset), "--force"])
    assert args == ["my_landing", "--seed", "1", "--force"]
    config = load_preset_file(Path(preset))
    assert config.name == "my_landing" and config.actor.hidden == (16,)


def load_preset_text(name: str) -> str:
    import yaml

    from marlmpc.mappo.config import to_dict

    return yaml.safe_dump(to_dict(load_preset(name)))
