"""MLP actors that see their last commands (``actor.mlp_action_history``): the carried
history, what the network sees, the rollout's bookkeeping, and starting from a run
without one."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from toy_env import ToyEnv, toy_config

from marlmpc.mappo import run
from marlmpc.mappo.config import ActorConfig
from marlmpc.mappo.learners import make_actor
from marlmpc.mappo.rollout import rollout
from marlmpc.mappo.trainer import MAPPO
from marlmpc.policies import MLPActor
from marlmpc.policies.networks import mlp_apply


def test_the_history_shifts_in_each_command_and_the_network_sees_it():
    plain = MLPActor(5, 3, (16,))
    assert plain.cold_start(4) == () and plain.record((), jnp.ones((4, 3))) == ()
    actor = MLPActor(5, 3, (16,), action_history=2)
    assert actor.input_dim == 11
    params = actor.init(jax.random.key(0))
    params = {**params, "net": jax.tree.map(lambda w: w + 0.3, params["net"])}
    warm = actor.cold_start(4)
    assert warm.shape == (4, 2, 3) and not np.any(np.asarray(warm))
    first, second = jnp.full((4, 3), 0.5), jnp.full((4, 3), -0.25)
    warm = actor.record(actor.record(warm, first), second)
    np.testing.assert_array_equal(np.asarray(warm[:, 0]), np.asarray(first))  # oldest first
    np.testing.assert_array_equal(np.asarray(warm[:, 1]), np.asarray(second))
    obs = jax.random.normal(jax.random.key(1), (4, 5))
    out = actor(params, obs, None, warm)
    expected = mlp_apply(params["net"], jnp.concatenate([obs, warm.reshape(4, 6)], -1))
    np.testing.assert_allclose(np.asarray(out.mean), np.asarray(expected), rtol=1e-6)
    assert out.warm is warm  # what the rollout records the sent command after
    other = actor(params, obs, None, actor.cold_start(4))
    assert float(jnp.max(jnp.abs(out.mean - other.mean))) > 1e-3


def test_bad_settings_are_named():
    with pytest.raises(ValueError, match="action_history must be >= 0"):
        MLPActor(5, 3, action_history=-1)
    with pytest.raises(ValueError, match="these are discrete"):
        MLPActor(5, 3, discrete=True, action_history=1)
    spec = ToyEnv(n_worlds=2).specs["b"]
    with pytest.raises(ValueError, match="mlp_action_history is a setting of MLP actors"):
        make_actor(ActorConfig(kind="mpc", mlp_action_history=2), spec)


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    """A trained toy run without a history (two iterations)."""
    algo = MAPPO(ToyEnv(n_worlds=8), toy_config())
    root = tmp_path_factory.mktemp("runs")
    config = dataclasses.replace(algo.config, name="source")
    run_dir = run.prepare_run_dir(config, root)
    result = run.run_training(config, run_dir, algo=algo, max_iterations=2)
    return run_dir, result.state


def test_the_rollout_carries_the_sent_commands_and_clears_them_for_a_new_episode(source):
    algo = MAPPO(ToyEnv(n_worlds=8), toy_config(actor={"mlp_action_history": 2}))
    state = run.start_from(algo.init(jax.random.key(3)), source[0], env=ToyEnv(n_worlds=8))
    scales = algo._scales(state.value_stats)
    carry, traj = jax.jit(
        lambda c, k: rollout(algo.env, algo.learners, state.params, scales, c, k, 60)
    )(state.carry, jax.random.key(4))
    for agent in algo.env.agents:
        sent = np.clip(np.asarray(traj.action[agent]), -1.0, 1.0)  # (T, W, act_dim)
        seen = np.asarray(traj.warm[agent])  # (T, W, 2, act_dim), before each step's command
        done = np.asarray(traj.episode_done)  # (T, W)
        for t in range(1, sent.shape[0]):
            for w in range(sent.shape[1]):
                if done[t - 1, w]:
                    assert not np.any(seen[t, w])  # a fresh episode has sent nothing
                else:
                    np.testing.assert_allclose(seen[t, w, -1], sent[t - 1, w], atol=1e-6)
                    if t >= 2 and not done[t - 2, w]:
                        np.testing.assert_allclose(seen[t, w, 0], sent[t - 2, w], atol=1e-6)
        assert done[:-1].any()  # the check above saw fresh episodes (60 steps, max_steps 40)
    assert np.all(np.isfinite(np.asarray(carry.warm["b"])))


def test_a_run_with_a_history_starts_from_one_without_and_acts_as_it_did(source):
    src_dir, src_state = source
    algo = MAPPO(ToyEnv(n_worlds=8), toy_config(actor={"mlp_action_history": 2}))
    started = run.start_from(algo.init(jax.random.key(5)), src_dir, env=ToyEnv(n_worlds=8))
    for name in algo.learners.names:
        actor = algo.learners.actors[name]
        old = src_state.params[name]["actor"]
        new = started.params[name]["actor"]
        w_old, w_new = old["net"]["layers"][0]["w"], new["net"]["layers"][0]["w"]
        assert w_new.shape == (actor.input_dim, w_old.shape[1])
        np.testing.assert_array_equal(np.asarray(w_new[: actor.obs_dim]), np.asarray(w_old))
        assert not np.any(np.asarray(w_new[actor.obs_dim :]))
        obs = jax.random.normal(jax.random.key(6), (3, actor.obs_dim))
        history = jax.random.uniform(jax.random.key(7), (3, 2, actor.act_dim), minval=-1.0)
        ref = MLPActor(actor.obs_dim, actor.act_dim, actor.hidden)(old, obs, None, ())
        np.testing.assert_allclose(
            np.asarray(actor(new, obs, None, history).mean), np.asarray(ref.mean), rtol=1e-6
        )
    trained = algo.iteration(started)[1]
    assert np.isfinite(trained["loss"])
