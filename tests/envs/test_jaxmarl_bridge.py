"""JaxMARL interoperability: a JaxMARL env through our rollout and our envs through
JaxMARL's API step exactly as the originals do."""

import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

jaxmarl = pytest.importorskip("jaxmarl")

from marlmpc.envs import make  # noqa: E402
from marlmpc.envs.jaxmarl_bridge import FromJaxMARL, to_jaxmarl  # noqa: E402
from marlmpc.mappo.config import ActorConfig, CriticConfig  # noqa: E402
from marlmpc.mappo.learners import Learners, make_actor  # noqa: E402
from marlmpc.mappo.rollout import Carry, rollout  # noqa: E402

SPREAD = "MPE_simple_spread_v3"


def _replay(raw, state, keys, actions):
    """JaxMARL's own API: ``step`` (with its auto-reset) of every world."""
    return jax.jit(jax.vmap(raw.step))(keys, state, actions)


def test_a_jaxmarl_env_through_our_rollout_steps_as_jaxmarl_steps_it():
    w, length = 4, 60  # 26-step episodes: two resets inside the rollout
    env = make(f"jaxmarl:{SPREAD}", n_worlds=w)
    raw = jaxmarl.make(SPREAD)
    assert env.agents == tuple(raw.agents) and env.policy_groups == (env.agents,)
    assert env.specs["agent_0"].discrete and env.specs["agent_0"].act_dim == 5
    assert env.state_dim == 3 * 18

    key = jax.random.key(3)
    obs, state = env.reset(key)
    raw_obs, raw_state = jax.vmap(raw.reset)(jax.random.split(key, w))
    for a in env.agents:
        np.testing.assert_array_equal(obs[a], raw_obs[a])

    learners = Learners.build(env, ActorConfig(hidden=(32, 32)), CriticConfig(hidden=(32, 32)))
    params = learners.init(jax.random.key(0))
    scale = {n: (jnp.float32(0.0), jnp.float32(1.0)) for n in learners.names}
    carry = Carry(state, obs, {a: jnp.ones((w,), bool) for a in env.agents},
                  {a: () for a in env.agents})  # fmt: skip
    k_roll = jax.random.key(11)
    run = jax.jit(lambda p, s, c, k: rollout(env, learners, p, s, c, k, length))
    final, traj = run(params, scale, carry, k_roll)

    seen_reset = False
    for t, k in enumerate(jax.random.split(k_roll, length)):
        _, k_env = jax.random.split(k)
        choice = {a: jnp.argmax(traj.action[a][t], -1) for a in env.agents}
        for a in env.agents:  # the rollout acted with one-hot choices
            np.testing.assert_array_equal(jnp.sum(traj.action[a][t], -1), np.ones(w))
        raw_obs, raw_state, rew, dones, _ = _replay(
            raw, raw_state, jax.random.split(k_env, w), choice
        )
        nxt = final.obs if t == length - 1 else {a: traj.obs[a][t + 1] for a in env.agents}
        for a in env.agents:
            np.testing.assert_allclose(nxt[a], raw_obs[a], rtol=0, atol=1e-6)
            np.testing.assert_allclose(traj.reward[a][t], rew[a], rtol=0, atol=1e-6)
        np.testing.assert_array_equal(traj.episode_done[t], dones["__all__"])
        seen_reset |= bool(dones["__all__"].any())
    assert seen_reset
    # Episode bookkeeping: MPE ends every episode at its step limit, a truncation.
    ends = np.asarray(traj.episode_done)
    assert np.all(np.asarray(traj.episode_length)[ends] == 26)
    assert not np.asarray(traj.success).any()


def test_jaxmarl_to_ours_and_back_is_the_jaxmarl_env():
    """Both adapters in a row: our view of MPE, seen again through JaxMARL's API, with
    integer actions and JaxMARL's vmap-over-worlds convention."""
    raw = jaxmarl.make(SPREAD)
    back = to_jaxmarl(FromJaxMARL(SPREAD, n_worlds=1))
    assert back.agents == raw.agents
    assert back.action_space("agent_1").n == 5
    assert back.observation_space("agent_1").shape == (18,)
    n = 3
    # Ours splits a key into per-world keys; with one world that is split(k, 1)[0].
    keys = jax.random.split(jax.random.key(5), n)
    inner = jax.vmap(lambda k: jax.random.split(k, 1)[0])
    obs_b, st_b = jax.vmap(back.reset)(keys)
    obs_r, st_r = jax.vmap(raw.reset)(inner(keys))
    rng = np.random.default_rng(0)
    for t in range(30):
        acts = {a: jnp.asarray(rng.integers(0, 5, n)) for a in raw.agents}
        ks = jax.random.split(jax.random.key(100 + t), n)
        obs_b, st_b, rew_b, done_b, _ = jax.vmap(back.step)(ks, st_b, acts)
        obs_r, st_r, rew_r, done_r, _ = jax.vmap(raw.step)(inner(ks), st_r, acts)
        for a in raw.agents:
            np.testing.assert_allclose(obs_b[a], obs_r[a], rtol=0, atol=1e-6)
            np.testing.assert_allclose(rew_b[a], rew_r[a], rtol=0, atol=1e-6)
        np.testing.assert_array_equal(done_b["__all__"], done_r["__all__"])


@pytest.mark.integration
def test_our_env_through_jaxmarl_api_steps_as_our_env_steps_it():
    env = make("pursuit_evasion", n_worlds=1)
    jm = to_jaxmarl(env)
    assert isinstance(jm, jaxmarl.environments.MultiAgentEnv)
    agent = jm.agents[0]
    spec = env.specs[agent]
    assert jm.observation_space(agent).shape == (spec.obs_dim,)
    assert jm.action_space(agent).shape == (spec.act_dim,)
    n = 3
    keys = jax.random.split(jax.random.key(1), n)
    obs_j, st_j = jax.jit(jax.vmap(jm.reset))(keys)
    step_j = jax.jit(jax.vmap(jm.step))
    step_o = jax.jit(env.step)
    ours = [env.reset(k) for k in keys]
    rng = np.random.default_rng(1)
    for t in range(6):
        acts = {a: rng.uniform(-1, 1, (n, env.specs[a].act_dim)).astype(np.float32)
                for a in jm.agents}  # fmt: skip
        ks = jax.random.split(jax.random.key(50 + t), n)
        obs_j, st_j, rew_j, done_j, info_j = step_j(ks, st_j, acts)
        for i in range(n):
            o, s, r, d, _ = step_o(ks[i], ours[i][1], {a: u[i : i + 1] for a, u in acts.items()})
            ours[i] = (o, s)
            for a in jm.agents:
                np.testing.assert_allclose(obs_j[a][i], o[a][0], rtol=1e-5, atol=1e-6)
                np.testing.assert_allclose(rew_j[a][i], r[a][0], rtol=1e-5, atol=1e-6)
                assert bool(done_j[a][i]) == bool(d[a][0])
        assert set(info_j) >= {"episode_done", "success"}


def test_bad_input_names_the_problem(monkeypatch):
    with pytest.raises(KeyError, match="unknown JaxMARL environment 'MPE_nope'"):
        make("jaxmarl:MPE_nope", n_worlds=2)
    with pytest.raises(KeyError, match="or jaxmarl:<name>"):
        make("spread", n_worlds=2)
    env = FromJaxMARL(SPREAD, n_worlds=2)
    with pytest.raises(ValueError, match="needs continuous actions"):
        make_actor(ActorConfig(kind="mpc"), env.specs["agent_0"])
    monkeypatch.setitem(sys.modules, "jaxmarl", None)
    with pytest.raises(ImportError, match=r"pip install 'marlmpc\[jaxmarl\]'"):
        FromJaxMARL(SPREAD, n_worlds=2)


@pytest.mark.integration
def test_marlmpc_train_runs_the_preset_on_a_jaxmarl_env_split_over_two_devices(tmp_path):
    import csv

    from marlmpc.cli.training import train_command
    from marlmpc.mappo.presets import load_preset

    config = load_preset("jaxmarl_simple_spread", {"total_world_steps": 3 * 16 * 128})
    assert config.env == f"jaxmarl:{SPREAD}"
    assert train_command(config, None, False, tmp_path, None, 2) == 0
    rows = list(csv.DictReader((tmp_path / config.name / "metrics.csv").open()))
    assert [int(r["world_steps"]) for r in rows] == [2048, 4096, 6144]
    assert all(float(r["episode_return"]) < 0 for r in rows)  # MPE rewards are costs
    assert train_command(config, tmp_path / config.name, False, tmp_path, None, 1) == 0
    from marlmpc.cli import commands

    with pytest.raises(SystemExit, match="no evaluation of env 'jaxmarl:MPE_simple_spread_v3'"):
        commands.evaluate(tmp_path / config.name, episodes=2)
