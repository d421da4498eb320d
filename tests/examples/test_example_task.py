"""The worked example task (examples/unicycle_chase): the env contract on crafted states,
its MPC model is the simulated robot, and both actors train a little through train.py."""

import math
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
sys.path.insert(0, str(EXAMPLES))

from unicycle_chase import env as chase  # noqa: E402
from unicycle_chase import model, train  # noqa: E402

import marlmpc  # noqa: E402
from marlmpc.envs import make, registered  # noqa: E402
from marlmpc.mappo.config import ActorConfig  # noqa: E402
from marlmpc.mappo.learners import make_actor  # noqa: E402
from marlmpc.mpc.condense import rk4_step  # noqa: E402

W = 4


@pytest.fixture(scope="module")
def built():
    env = make("unicycle_chase", n_worlds=W)
    return env, jax.jit(env.reset), jax.jit(env.step)


def test_registered_with_one_shared_policy_of_the_unicycle_model(built):
    env, _, _ = built
    assert "unicycle_chase" in registered() and env.policy_groups == (chase.AGENTS,)
    spec = env.specs["pursuer_0"]
    assert spec.custom_mpc is model.UNICYCLE and spec.mpc_state_dim == model.NX == 4
    assert spec.action_low == (-2.0, -3.0) and spec.action_high == (2.0, 3.0)
    assert env.obs_dim == {a: 14 for a in env.agents} and env.act_dim == {a: 2 for a in env.agents}


def test_reset_and_step_follow_the_contract(built):
    env, reset, step = built
    obs, state = reset(jax.random.key(0))
    assert set(obs) == set(env.agents)
    for a in env.agents:
        assert obs[a].shape == (W, 14) and obs[a].dtype == jnp.float32
        assert env.mpc_state(state)[a].shape == (W, 4)
    assert env.global_state(state).shape == (W, env.state_dim)
    actions = {a: jnp.zeros((W, 2)) for a in env.agents}
    obs, state, rewards, dones, infos = step(jax.random.key(1), state, actions)
    assert set(dones) == {*env.agents, "__all__"}
    for a in env.agents:
        assert rewards[a].shape == (W,) and rewards[a].dtype == jnp.float32
        assert dones[a].shape == (W,) and dones[a].dtype == jnp.bool_
        assert infos["alive"][a].dtype == jnp.bool_ and infos["mpc_state"][a].shape == (W, 4)
        assert infos["episode_return"][a].shape == (W,)
    for name in ("episode_done", "terminated", "truncated", "success", "episode_length", "level"):
        assert infos[name].shape == (W,), name
    assert infos["final_global_state"].shape == (W, env.state_dim)
    assert set(infos["reward_terms"]) == {"progress", "capture"}
    assert int(infos["level"][0]) == 1 and (np.asarray(infos["episode_length"]) == 1).all()


def _crafted(env, reset):
    """Pursuers at rest, heading +x, at (-1.5, 0) and (1.5, 0.5), the evader at the centre;
    but in world 0 pursuer_0 is next to the evader, in world 1 the evader is far away and
    the episode one step before its time limit."""
    _, state = reset(jax.random.key(2))
    pursuer = jnp.zeros((W, 2, 4)).at[:, :, :2].set(jnp.asarray([[-1.5, 0.0], [1.5, 0.5]]))
    pursuer = pursuer.at[0, 0, :2].set(jnp.asarray([0.1, 0.0]))
    evader = jnp.zeros((W, 2)).at[1].set(jnp.asarray([0.0, 1.8]))
    t = jnp.zeros((W,), jnp.int32).at[1].set(env.max_steps - 1)
    return state.replace(pursuer=pursuer, evader=evader, t=t)


def test_capture_and_time_limit_end_the_episode_and_reset_the_world(built):
    env, reset, step = built
    state = _crafted(env, reset)
    actions = {a: jnp.zeros((W, 2)) for a in env.agents}
    _, nxt, rewards, dones, infos = step(jax.random.key(3), state, actions)
    term, trunc = np.asarray(infos["terminated"]), np.asarray(infos["truncated"])
    assert term.tolist() == [True, False, False, False]
    assert trunc.tolist() == [False, True, False, False]
    assert np.asarray(infos["success"]).tolist() == term.tolist()
    assert np.asarray(dones["__all__"]).tolist() == [True, True, False, False]
    assert np.asarray(dones["pursuer_1"]).tolist() == [True, True, False, False]
    # The capture pays its reward (plus the progress term, 0 here: nobody moved closer).
    assert float(infos["reward_terms"]["capture"][0]) == env.capture_reward
    assert float(rewards["pursuer_0"][0]) == pytest.approx(env.capture_reward, abs=0.2)
    # Ended worlds start a new episode inside step; the others go on.
    assert np.asarray(nxt.t).tolist() == [0, 0, 1, 1]
    assert (np.asarray(nxt.ep_return[0]) == 0.0).all()
    assert float(infos["episode_return"]["pursuer_0"][0]) > 4
    assert not np.allclose(np.asarray(nxt.pursuer[0]), np.asarray(state.pursuer[0]), atol=0.1)
    np.testing.assert_array_equal(
        np.asarray(infos["mpc_state"]["pursuer_0"]), np.asarray(nxt.pursuer[:, 0])
    )


def test_the_level_sets_the_evaders_speed(built):
    env, reset, step = built
    actions = {a: jnp.zeros((W, 2)) for a in env.agents}
    for level in (1, 3):
        state = _crafted(env, reset).replace(level=jnp.asarray(level, jnp.int32))
        _, nxt, _, _, infos = step(jax.random.key(4), state, actions)
        # World 2: evader at the centre, pursuers either side; it runs at the level's speed.
        moved = float(jnp.linalg.norm(nxt.evader[2] - state.evader[2]))
        assert moved == pytest.approx(chase.EVADER_SPEED[level - 1] * env.dt, rel=1e-5)
        assert int(infos["level"][2]) == level
    _, fresh = reset(jax.random.key(5), 2)
    assert int(fresh.level) == 2 and int(env.set_level(fresh, 3).level) == 3


def test_the_mpc_model_is_the_simulated_robot():
    env = make("unicycle_chase", n_worlds=W)
    config = ActorConfig(kind="mpc", hidden=(8,), mpc_horizon=5, mpc_dt=env.dt)
    actor = make_actor(config, env.specs["pursuer_0"])
    assert actor.n_params == 12 and actor.ocp.horizon == 5
    np.testing.assert_array_equal(actor.ocp.u_upper, model.ACTION_HIGH)
    x = jnp.asarray([0.3, -0.2, 0.7, 1.1])
    u = jnp.asarray([1.5, -2.0])
    np.testing.assert_allclose(
        np.asarray(model.rk4(x, u, env.dt)), np.asarray(rk4_step(actor.ocp, x, u)), rtol=1e-6
    )


def _train(tmp_path, actor, eval_episodes):
    args = ["--actor", actor, "--iterations", "2", "--worlds", "8", "--rollout", "16"]
    args += ["--runs", str(tmp_path), "--eval-episodes", str(eval_episodes)]
    return train.main(args)


def _finite_losses(metrics):
    for name in ("loss", "policy_loss", "value_loss", "entropy"):
        assert math.isfinite(metrics[name]), (name, metrics[name])
    assert metrics["iteration"] == 2


def test_mlp_actor_trains_and_evaluates(tmp_path, capsys):
    out = _train(tmp_path, "mlp", eval_episodes=4)
    _finite_losses(out["metrics"])
    assert 0.0 <= out["eval_success_rate"] <= 1.0
    assert "deterministic success rate over 4 episodes" in capsys.readouterr().out


@pytest.mark.slow
def test_mpc_actor_trains_and_its_actions_respect_the_box(tmp_path):
    out = _train(tmp_path, "mpc", eval_episodes=0)
    _finite_losses(out["metrics"])
    assert out["metrics"]["mpc_nonconverged"] < 0.05
    policy = marlmpc.load_policy(out["run_dir"])
    env = make("unicycle_chase", n_worlds=8)
    obs, state = env.reset(jax.random.key(6))
    actions, memory = policy.act(obs, env.mpc_state(state), policy.init_memory(8))
    low, high = np.asarray(model.ACTION_LOW), np.asarray(model.ACTION_HIGH)
    for a in env.agents:
        plan = np.asarray(memory[a]["u"])  # (8, N, 2) the MPC's controls, physical units
        assert (plan >= low - 1e-5).all() and (plan <= high + 1e-5).all()
        # The action is the MPC's first control on the normalized box.
        np.testing.assert_allclose(
            np.asarray(actions[a]), 2 * (plan[:, 0] - low) / (high - low) - 1, atol=1e-5
        )


def test_the_new_task_guide_quotes_the_example_exactly():
    """Each block of docs/guide/new_task.md after a line "From `<file>`:" is in that file."""
    root = EXAMPLES.parent
    lines = (root / "docs" / "guide" / "new_task.md").read_text().splitlines()
    quoted = 0
    for i, line in enumerate(lines):
        if not (line.startswith("From `") and line.endswith("`:")):
            continue
        path = root / line[len("From `") : -len("`:")]
        start = next(j for j in range(i + 1, len(lines)) if lines[j].startswith("```"))
        end = next(j for j in range(start + 1, len(lines)) if lines[j] == "```")
        block = "\n".join(lines[start + 1 : end]) + "\n"
        assert block in path.read_text(), f"guide line {i + 1}: not in {path}"
        quoted += 1
    assert quoted >= 10
