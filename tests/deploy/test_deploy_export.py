"""Exported policies (``marlmpc export``, ``marlmpc.deploy``): every shipped policy's artifact
acts as the run's deterministic policy on recorded observations; bad artifacts raise."""

import json

import jax
import numpy as np
import pytest

from marlmpc.deploy.export import export_run
from marlmpc.deploy.runtime import ArtifactError, load
from marlmpc.eval.episodes import learned_controller
from marlmpc.eval.runs import eval_env, load_run
from marlmpc.resources import pretrained_dir

PRETRAINED = pretrained_dir()
SHIPPED = sorted(p.name for p in PRETRAINED.iterdir() if p.is_dir())
# landing_mpc_safe is landing_mpc_robust's actor (delay compensation) plus state
# constraints, so its artifact covers the robust one's program; CI time spares one.
EXPORTED = [name for name in SHIPPED if name != "landing_mpc_robust"]
WORLDS, STEPS = 2, 8


def _record(run):
    """(obs, mpc_x0, actions) per step of the run's deterministic policy in 2 worlds."""
    env = eval_env(run.config, WORLDS, run.level)
    controller = learned_controller(env, run.learners)
    act = jax.jit(controller.act)
    step = jax.jit(env.step)
    obs, state = jax.jit(env.reset)(jax.random.key(3))
    memory = controller.init_memory(WORLDS)
    steps = []
    for t in range(STEPS):
        x0 = env.mpc_state(state)
        actions, memory = act(run.params, obs, state, memory)
        steps.append(jax.device_get((obs, x0, actions)))
        obs, state, _, _, infos = step(jax.random.key(10 + t), state, actions)
        assert not np.any(np.asarray(infos["episode_done"]))  # one episode per world
    return steps


DEFAULT_TIER = {"pe_mlp_512x2", "pe_mpc_256x2", "landing_mpc"}
"""Exported in the default tier: an MLP, a pursuit-evasion MPC and a landing MPC policy (the
others, the same code paths with constraints, histories or an estimator, in the slow one)."""


@pytest.mark.parametrize(
    "name",
    [pytest.param(n, marks=[pytest.mark.slow] * (n not in DEFAULT_TIER)) for n in EXPORTED],
)
def test_exported_policy_acts_as_the_run(name, tmp_path):
    run = load_run(PRETRAINED / name)
    policy = load(export_run(run, tmp_path / name))
    card = policy.card
    assert card["training"]["level"] == run.level
    assert set(policy.agents) == {a for g in run.learners.groups for a in g}
    steps = _record(run)
    for agent in policy.agents:
        entry = card["agents"][agent]
        assert len(entry["command"]["low"]) == entry["act_dim"]
        for w in range(WORLDS):
            memory = policy.initial_memory(agent)
            for obs, x0, actions in steps:
                action, command, memory = policy.act(agent, obs[agent][w], x0[agent][w], memory)
                np.testing.assert_allclose(
                    np.asarray(action)[0],
                    actions[agent][w],
                    atol=2e-4,
                    err_msg=f"{agent} world {w}",
                )
                lo, hi = np.asarray(entry["command"]["low"]), np.asarray(entry["command"]["high"])
                np.testing.assert_allclose(
                    np.asarray(command)[0],
                    lo + 0.5 * (np.asarray(action)[0] + 1) * (hi - lo),
                    rtol=1e-5,
                    atol=1e-6,
                )


@pytest.fixture(scope="module")
def artifact(tmp_path_factory):
    return export_run(PRETRAINED / "landing_mlp_256x2", tmp_path_factory.mktemp("art") / "mlp")


def test_bad_artifacts_and_inputs_raise_naming_the_problem(artifact, tmp_path):
    with pytest.raises(ArtifactError, match="no model_card.json"):
        load(tmp_path)
    with pytest.raises(FileExistsError, match="--force"):
        export_run(PRETRAINED / "landing_mlp_256x2", artifact)
    broken = tmp_path / "broken"
    broken.mkdir()
    card = json.loads((artifact / "model_card.json").read_text())
    (broken / "model_card.json").write_text(json.dumps(card))
    with pytest.raises(ArtifactError, match="missing"):
        load(broken)
    for entry in card["groups"].values():
        (broken / entry["program"]).write_bytes(b"not a program")
    with pytest.raises(ArtifactError, match="not a serialized"):
        load(broken)
    (broken / "model_card.json").write_text("{")
    with pytest.raises(ArtifactError, match="not valid JSON"):
        load(broken)
    policy = load(artifact)
    memory = policy.initial_memory("drone")
    with pytest.raises(ValueError, match="model card says 29"):
        policy.act("drone", np.zeros(5), np.zeros(12), memory)
    with pytest.raises(KeyError, match="no agent 'pilot'"):
        policy.act("pilot", np.zeros(29), np.zeros(12), memory)
