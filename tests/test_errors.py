"""Wrong input to the Python API raises marlmpc's own error types, each with one line that
names the problem and the keyword to change, before anything compiles."""

import inspect
from pathlib import Path

import pytest

import marlmpc
from marlmpc.errors import InvalidArgument, MarlmpcError, NotFound, RunExists
from marlmpc.mappo.config import TrainConfig, override, problems
from marlmpc.mappo.presets import load_preset


def _one_line(info) -> str:
    message = str(info.value)
    assert isinstance(info.value, MarlmpcError) and "\n" not in message, message
    return message


def test_problems_name_each_setting_out_of_range():
    assert problems(load_preset("landing_mlp")) == []
    bad = override(TrainConfig(), {"ppo": {"n_worlds": 0}, "total_world_steps": -5})
    assert dict(problems(bad)) == {
        "ppo.n_worlds": "must be at least 1, got 0",
        "total_world_steps": "must be at least 1, got -5",
    }
    short = override(TrainConfig(), {"total_world_steps": 100})
    assert "at least one iteration" in dict(problems(short))["total_world_steps"]
    assert dict(problems(override(TrainConfig(), {"ppo": {"gamma": 1.5}}))) == {
        "ppo.gamma": "must be at most 1, got 1.5"
    }
    assert "ppo.lr" in dict(problems(override(TrainConfig(), {"ppo": {"lr": 0.0}})))
    assert "max_minutes" in dict(problems(override(TrainConfig(), {"max_minutes": -1.0})))
    assert "actor.hidden" in dict(problems(override(TrainConfig(), {"actor": {"hidden": [0]}})))


def test_train_refuses_bad_budgets_and_types_in_keyword_terms(tmp_path):
    cases = {
        "total_world_steps must be at least 1, got 0": {"total_world_steps": 0},
        "ppo={'n_worlds': ...} must be at least 1, got 0": {"ppo": {"n_worlds": 0}},
        "max_minutes must be greater than 0, got -1": {"max_minutes": -1.0},
        "unknown field 'learning_rate'": {"ppo": {"learning_rate": 1.0}},
        "expected int": {"total_world_steps": "many"},
    }
    for expected, overrides in cases.items():
        with pytest.raises(InvalidArgument) as info:
            marlmpc.train("landing_mlp", runs=tmp_path, name="x", **overrides)
        assert expected in _one_line(info)
    with pytest.raises(InvalidArgument, match="unknown preset 'landing_mpcc'"):
        marlmpc.train("landing_mpcc", runs=tmp_path)
    with pytest.raises(InvalidArgument, match="preset's name or a TrainConfig"):
        marlmpc.train(3, runs=tmp_path)
    with pytest.raises(InvalidArgument, match="force must be True or False"):
        marlmpc.train("landing_mlp", runs=tmp_path, force="yes")
    with pytest.raises(InvalidArgument, match="exclude each other"):
        marlmpc.train("landing_mlp", runs=tmp_path, force=True, resume=True)
    assert not list(tmp_path.iterdir())  # nothing written by a refused call


def test_an_existing_run_names_the_keywords_and_resume_needs_a_checkpoint(tmp_path):
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep me")
    with pytest.raises(RunExists) as info:
        marlmpc.train("landing_mlp", runs=tmp_path, name="mine")
    message = _one_line(info)
    assert "force=True" in message and "resume=True" in message and "--" not in message
    assert isinstance(info.value, FileExistsError)
    with pytest.raises(NotFound, match="holds no checkpoint"):
        marlmpc.train("landing_mlp", runs=tmp_path, name="mine", resume=True)
    assert (tmp_path / "mine" / "notes.txt").read_text() == "keep me"


def test_evaluate_load_and_make_check_their_arguments(tmp_path):
    for kwargs, expected in (
        ({"episodes": 0}, "episodes must be at least 1, got 0"),
        ({"episodes": "8"}, "episodes must be an integer"),
        ({"level": 0}, "level must be at least 1"),
        ({"seed": -1}, "seed must be at least 0"),
        ({"transfer": "yes"}, "transfer must be True or False"),
    ):
        with pytest.raises(InvalidArgument) as info:
            marlmpc.evaluate("landing_mpc", **kwargs)
        assert expected in _one_line(info)
    with pytest.raises(NotFound) as info:
        marlmpc.evaluate("landing_mcp")
    assert "landing_mpc" in _one_line(info)  # the shipped policies are listed
    with pytest.raises(InvalidArgument):
        marlmpc.load_policy(42)
    with pytest.raises(NotFound, match="has no config.yaml"):
        marlmpc.load_policy(tmp_path)
    with pytest.raises(InvalidArgument, match="unknown environment 'landin'"):
        marlmpc.make("landin")
    with pytest.raises(InvalidArgument, match="n_worlds must be at least 1"):
        marlmpc.make("landing", n_worlds=0)


def test_a_corrupt_checkpoint_is_named_as_not_a_marlmpc_checkpoint(tmp_path):
    from marlmpc.resources import pretrained_dir

    run = tmp_path / "run"
    run.mkdir()
    (run / "config.yaml").write_text((pretrained_dir() / "landing_mpc" / "config.yaml").read_text())
    for content in (b"just some text\n", bytes(range(256)) * 8):
        (run / "checkpoint.npz").write_bytes(content)
        with pytest.raises(MarlmpcError) as info:
            marlmpc.load_policy(run)
        message = _one_line(info)
        assert "not a marlmpc checkpoint" in message and "pickle" not in message


def test_the_front_door_lists_its_names_and_the_shipped_policies():
    import importlib.util

    path = Path(__file__).with_name("test_pretrained.py")
    spec = importlib.util.spec_from_file_location("quoted", path)
    quoted = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(quoted)
    QUOTED_TRANSFER, SHIPPED = quoted.QUOTED_TRANSFER, quoted.SHIPPED

    assert {"make", "load_policy", "evaluate", "train", "list_policies", "Policy"} <= set(
        dir(marlmpc)
    )
    assert list(inspect.signature(marlmpc.Policy).parameters) == ["run", "agents"]
    policies = {p["name"]: p for p in marlmpc.list_policies()}
    assert sorted(policies) == sorted(SHIPPED)
    for name, (key, level, rate) in SHIPPED.items():
        assert policies[name]["quoted"][key] == rate and policies[name]["level"] == level
        if name in QUOTED_TRANSFER:
            assert policies[name]["quoted"][f"{key}_transfer"] == QUOTED_TRANSFER[name]
