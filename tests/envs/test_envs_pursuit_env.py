"""Pursuit-evasion env on crafted states: deaths, wins, timeout, masking, layout, determinism."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from marlmpc.envs import make
from marlmpc.envs.pursuit_evasion import env as pe

N = 2


@pytest.fixture(scope="module")
def env():
    return make("pursuit_evasion", n_worlds=N, level=1)


@pytest.fixture(scope="module")
def step(env):
    return jax.jit(env.step)


@pytest.fixture(scope="module")
def start(env):
    return jax.jit(env.reset)(jax.random.key(0))


def hover(env):
    return {a: jnp.zeros((N, 4)).at[:, 3].set(env.hover_action) for a in env.agents}


def with_pos(state, pos):
    states = state.sim.states.replace(pos=jnp.asarray(pos, jnp.float32))
    return state.replace(sim=state.sim.replace(states=states))


def test_layouts_match_arrays(env, start):
    obs, state = start
    for layout, dim in ((pe.OBS_LAYOUT, pe.OBS_DIM), (pe.STATE_LAYOUT, pe.STATE_DIM)):
        spans = sorted((s.start, s.stop) for s in layout.values())
        assert spans[0][0] == 0 and spans[-1][1] == dim
        assert all(a[1] == b[0] for a, b in zip(spans, spans[1:], strict=False))
    assert env.obs_dim == {a: pe.OBS_DIM for a in env.agents} and env.state_dim == pe.STATE_DIM
    for agent in env.agents:
        assert obs[agent].shape == (N, env.obs_dim[agent]) and obs[agent].dtype == jnp.float32
        assert env.mpc_state(state)[agent].shape == (N, env.specs[agent].mpc_state_dim)
    assert env.global_state(state).shape == (N, 80)


def test_reset_uses_the_checked_spawn(env, start):
    _, state = start
    spawn = env.spawn_positions(jax.random.split(jax.random.key(0))[0], jnp.asarray(1))
    np.testing.assert_allclose(state.sim.states.pos, spawn, atol=1e-6)
    assert np.asarray(state.alive).all() and state.time.tolist() == [0, 0]
    np.testing.assert_allclose(state.sim.params.mass, env.cfg.nominal_mass, rtol=1e-6)


def test_observation_contents_at_reset(env, start):
    obs, state = start
    pos = np.asarray(state.sim.states.pos)
    o0, o1 = np.asarray(obs["evader_0"]), np.asarray(obs["evader_1"])
    L = pe.OBS_LAYOUT
    np.testing.assert_allclose(o0[:, L["own_pos"]], pos[:, 0])
    np.testing.assert_allclose(o0[:, L["own_rot"]], np.tile(np.eye(3).ravel(), (N, 1)), atol=1e-6)
    np.testing.assert_allclose(o1[:, L["teammate"]][:, :3], pos[:, 0])
    np.testing.assert_allclose(o1[:, L["pursuer_1"]][:, :3], pos[:, 3])
    assert o0[0, L["agent_id"]].tolist() == [1, 0] and o1[0, L["agent_id"]].tolist() == [0, 1]
    assert o0[0, L["own_alive"]].tolist() == [1] and o0[0, L["pursuer_0"]][-1] == 1
    # Pursuer i chases evader i: for evader 0 that is [self, teammate]; for evader 1 swapped.
    assert o0[0, L["targets"]].tolist() == [1, 0, 0, 1]
    assert o1[0, L["targets"]].tolist() == [0, 1, 1, 0]
    gs = np.asarray(env.global_state(state))
    np.testing.assert_allclose(gs[:, pe.STATE_LAYOUT["p1"]][:, :3], pos[:, 3])
    assert gs[0, pe.STATE_LAYOUT["alive"]].tolist() == [1, 1, 1, 1]


def test_dead_agents_are_masked(env, start):
    _, state = start
    state = state.replace(alive=state.alive.at[:, 1].set(False).at[:, 2].set(False))
    obs = env.observations(state)
    o0, o1 = np.asarray(obs["evader_0"]), np.asarray(obs["evader_1"])
    L = pe.OBS_LAYOUT
    keep = np.zeros(pe.OBS_DIM, bool)
    keep[L["agent_id"]] = True
    assert np.all(o1[:, ~keep] == 0) and o1[0, L["agent_id"]].tolist() == [0, 1]
    assert np.all(o0[:, L["teammate"]] == 0) and np.all(o0[:, L["pursuer_0"]] == 0)
    assert o0[0, L["targets"]].tolist() == [0, 0, 0, 1] and np.any(o0[:, L["pursuer_1"]] != 0)
    gs = np.asarray(env.global_state(state))
    assert np.all(gs[:, pe.STATE_LAYOUT["e1"]] == 0) and np.all(gs[:, pe.STATE_LAYOUT["p0"]] == 0)
    assert gs[0, pe.STATE_LAYOUT["alive"]].tolist() == [1, 0, 0, 1]


def test_capture_kills_and_freezes(env, step, start):
    _, state = start
    pos = np.asarray(state.sim.states.pos).copy()
    pos[0, 2] = pos[0, 0] + [0.0, 0.0, 0.3]  # pursuer 0 within d_pe = 0.5 m of evader 0
    state = with_pos(state, pos)
    obs, s1, rewards, dones, info = step(jax.random.key(1), state, hover(env))
    assert bool(dones["evader_0"][0]) and not bool(dones["evader_1"][0])
    assert not bool(info["alive"]["evader_0"][0]) and bool(info["alive"]["evader_1"][0])
    assert float(info["reward_terms"]["capture"][0]) == pytest.approx(-2.5)
    assert float(info["reward_terms"]["capture"][1]) == 0.0
    assert not bool(dones["__all__"][0])
    assert np.all(np.asarray(obs["evader_0"])[0, :19] == 0)
    total = sum(float(v[0]) for v in info["reward_terms"].values())
    assert float(rewards["evader_0"][0]) == pytest.approx(total, abs=1e-6)
    frozen = np.asarray(s1.sim.states.pos[0, 0])
    _, s2, _, _, _ = step(jax.random.key(2), s1, hover(env))
    np.testing.assert_allclose(s2.sim.states.pos[0, 0], frozen)
    assert int(s2.target[0, 0]) == 1  # pursuer 0 died too; pursuer 1 kept evader 1


def test_evader_win_resets_the_world(env, step, start):
    _, state = start
    pos = np.asarray(state.sim.states.pos).copy()
    pos[1, 3] = pos[1, 2] + [0.0, 0.2, 0.0]  # world 1: pursuers collide
    _, s1, rewards, dones, info = step(jax.random.key(3), with_pos(state, pos), hover(env))
    assert info["success"].tolist() == [False, True] and info["evader_win"].tolist() == [
        False,
        True,
    ]
    assert info["terminated"].tolist() == [False, True] and not bool(info["truncated"][1])
    assert dones["__all__"].tolist() == [False, True]
    assert float(info["reward_terms"]["pursuer_collision"][1]) == pytest.approx(30.0)
    final = np.asarray(info["final_global_state"])[1, pe.STATE_LAYOUT["alive"]]
    assert final.tolist() == [1, 1, 0, 0]
    assert np.asarray(s1.alive[1]).all() and int(s1.time[1]) == 0 and int(s1.time[0]) == 1
    assert float(info["episode_return"]["evader_0"][1]) == pytest.approx(
        float(rewards["evader_0"][1])
    )
    assert int(info["episode_length"][1]) == 1


def test_pursuer_win_when_all_evaders_die(env, step, start):
    _, state = start
    pos = np.asarray(state.sim.states.pos).copy()
    pos[0, 0, 2] = pos[0, 1, 2] = 0.03  # both evaders on the ground
    _, _, _, dones, info = step(jax.random.key(4), with_pos(state, pos), hover(env))
    assert info["pursuer_win"].tolist() == [True, False] and info["success"].tolist() == [False] * 2
    assert float(info["reward_terms"]["boundary"][0]) == pytest.approx(-5.0)


def test_timeout_is_truncation_not_a_win(env, step, start):
    _, state = start
    state = state.replace(time=jnp.full((N,), env.cfg.episode_steps - 1, jnp.int32))
    _, s1, _, dones, info = step(jax.random.key(5), state, hover(env))
    assert info["truncated"].tolist() == [True, True] and not info["terminated"].any()
    assert not info["success"].any() and dones["__all__"].all()
    assert info["episode_length"].tolist() == [1000, 1000] and s1.time.tolist() == [0, 0]


def test_same_key_same_trajectory_and_level_is_data(env):
    e = make("pursuit_evasion", n_worlds=N, level=10)
    reset, step = jax.jit(e.reset), jax.jit(e.step)

    def rollout(seed):
        key = jax.random.key(seed)
        obs, s = reset(key)
        out = []
        for k in jax.random.split(key, 15):
            ka, ks = jax.random.split(k)
            act = {a: jax.random.uniform(ka, (N, 4), minval=-1, maxval=1) for a in e.agents}
            obs, s, r, d, info = step(ks, s, act)
            out.append(np.asarray(obs["evader_0"]))
        return np.stack(out), s

    a, s = rollout(7)
    b, _ = rollout(7)
    c, _ = rollout(8)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)
    size = step._cache_size()
    s = e.set_level(s, 3)
    assert int(s.level) == 3
    step(jax.random.key(0), s, {ag: jnp.zeros((N, 4)) for ag in e.agents})
    assert step._cache_size() == size


def test_evaluation_overrides():
    e = make("pursuit_evasion", n_worlds=N, level=10, evader_mass=(0.0306, 0.0506), randomize=False)
    _, s = jax.jit(e.reset)(jax.random.key(0))
    np.testing.assert_allclose(
        s.sim.params.mass[:, :, 0], [[0.0306, 0.0506, 0.0406, 0.0406]] * N, rtol=1e-6
    )
    assert float(jnp.abs(s.sim.states.force).max()) == 0.0
    # Only the simulator's mass changes: the action mapping keeps the nominal 40.6 g.
    assert e.specs["evader_0"].action_high[3] == pytest.approx(1.75 * 0.0406 * 9.81, rel=1e-6)


def test_new_episodes_use_the_new_level_randomization(env, step, start):
    _, state = start
    state = env.set_level(state, 6).replace(
        time=jnp.full((N,), env.cfg.episode_steps - 1, jnp.int32)
    )
    _, s1, _, _, info = step(jax.random.key(9), state, hover(env))
    assert info["level"].tolist() == [6, 6] and int(s1.level) == 6
    mass = np.asarray(s1.sim.params.mass)
    assert np.all(np.abs(mass - env.cfg.nominal_mass) > 1e-7)  # sigma_m = 2 g at level 6
    force = np.asarray(s1.sim.states.force)
    assert 1e-4 < np.abs(force).max() < 0.05 and np.abs(s1.sim.states.torque).max() > 1e-7


def test_bad_input_is_rejected(env, start):
    _, state = start
    with pytest.raises(ValueError, match="level"):
        make("pursuit_evasion", level=11)
    with pytest.raises(ValueError, match="evader_mass"):
        make("pursuit_evasion", evader_mass=(0.04, -1.0))
    with pytest.raises(ValueError, match="spawn check"):
        make("pursuit_evasion", evader_spawn=((1.0, 0.0, 1.0), (1.0, 0.1, 1.0)))
    with pytest.raises(ValueError, match="evader_1"):
        env.step(
            jax.random.key(0), state, {"evader_0": jnp.zeros((N, 4)), "evader_1": jnp.zeros((N, 3))}
        )
    with pytest.raises(TypeError):
        make("pursuit_evasion", no_such_field=1)
