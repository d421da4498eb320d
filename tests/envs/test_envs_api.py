"""API conformance of every registered environment (the contract in marlmpc.envs.base)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from marlmpc.envs import make, registered

N = 3
INFO_PER_WORLD = ("episode_done", "terminated", "truncated", "success", "episode_length", "level")
INFO_PER_AGENT = ("alive", "mpc_state", "episode_return")


def test_unknown_name_lists_the_known_ones():
    with pytest.raises(KeyError, match="known: " + registered()[0]):
        make("no_such_env")


@pytest.fixture(scope="module", params=registered())
def built(request):
    env = make(request.param, n_worlds=N)
    return env, jax.jit(env.reset), jax.jit(env.step)


def random_actions(env, key):
    keys = jax.random.split(key, len(env.agents))
    return {
        a: jax.random.uniform(k, (N, env.act_dim[a]), minval=-1.0, maxval=1.0)
        for a, k in zip(env.agents, keys, strict=True)
    }


def test_static_description(built):
    env, _, _ = built
    assert env.n_worlds == N and len(env.agents) >= 1
    assert set(env.specs) == set(env.agents) == set(env.obs_dim) == set(env.act_dim)
    grouped = [a for group in env.policy_groups for a in group]
    assert sorted(grouped) == sorted(env.agents)  # every agent in exactly one group
    for a in env.agents:
        spec = env.specs[a]
        assert spec.obs_dim == env.obs_dim[a] and spec.act_dim == env.act_dim[a]
        assert len(spec.action_low) == len(spec.action_high) == spec.act_dim
        assert all(lo < hi for lo, hi in zip(spec.action_low, spec.action_high, strict=True))
        assert spec.mpc_model in ("quadrotor", "rover") or spec.custom_mpc is not None
        assert spec.mpc_state_dim > 0
    assert env.n_levels >= 1 and 0.0 < env.success_threshold <= 1.0
    assert env.state_dim > 0


def test_reset_and_step_shapes_and_infos(built):
    env, reset, step = built
    obs, state = reset(jax.random.key(0))
    assert set(obs) == set(env.agents)
    for a in env.agents:
        assert obs[a].shape == (N, env.obs_dim[a]) and obs[a].dtype == jnp.float32
        assert np.isfinite(np.asarray(obs[a])).all()
        assert env.mpc_state(state)[a].shape == (N, env.specs[a].mpc_state_dim)
    assert env.global_state(state).shape == (N, env.state_dim)
    key = jax.random.key(1)
    for _ in range(3):
        key, ka, ks = jax.random.split(key, 3)
        obs, state, rewards, dones, infos = step(ks, state, random_actions(env, ka))
    assert set(rewards) == set(env.agents) and set(dones) == set(env.agents) | {"__all__"}
    for a in env.agents:
        assert obs[a].shape == (N, env.obs_dim[a]) and rewards[a].shape == (N,)
        assert dones[a].shape == (N,) and dones[a].dtype == jnp.bool_
        assert np.isfinite(np.asarray(rewards[a])).all()
    for name in INFO_PER_WORLD:
        assert infos[name].shape == (N,), name
    for name in INFO_PER_AGENT:
        assert set(infos[name]) == set(env.agents), name
    for a in env.agents:
        assert infos["alive"][a].shape == (N,) and infos["alive"][a].dtype == jnp.bool_
        assert infos["mpc_state"][a].shape == (N, env.specs[a].mpc_state_dim)
        assert infos["episode_return"][a].shape == (N,)
    assert infos["final_global_state"].shape == (N, env.state_dim)
    assert len(infos["reward_terms"]) >= 1
    for name, term in infos["reward_terms"].items():
        assert term.shape == (N,), name
    done = np.asarray(infos["episode_done"])
    np.testing.assert_array_equal(done, dones["__all__"])
    np.testing.assert_array_equal(done, np.asarray(infos["terminated"] | infos["truncated"]))
    assert not np.any(infos["terminated"] & infos["truncated"])
    assert np.all(np.asarray(infos["episode_length"]) >= 1)


def test_deterministic_and_level_change_does_not_recompile(built):
    env, reset, step = built

    def run(seed):
        key = jax.random.key(seed)
        obs, state = reset(key)
        for k in jax.random.split(key, 4):
            obs, state, *_ = step(k, state, random_actions(env, k))
        return obs, state

    a, state = run(5)
    b, _ = run(5)
    for agent in env.agents:
        np.testing.assert_array_equal(a[agent], b[agent])
    size = step._cache_size()
    top = env.set_level(state, env.n_levels)
    step(jax.random.key(0), top, random_actions(env, jax.random.key(0)))
    assert step._cache_size() == size
