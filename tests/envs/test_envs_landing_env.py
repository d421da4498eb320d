"""The landing env against the env contract: shapes, observations read from the state,
the pad moving with the rover, level limits, spawns, auto-reset and determinism."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from marlmpc.dynamics import quadrotor
from marlmpc.envs import drone_world as dw
from marlmpc.envs import make
from marlmpc.envs.landing.config import LEVELS
from marlmpc.envs.landing.rewards import ALL_TERMS, agent_rewards
from marlmpc.envs.rover import rover_mpc_state, world_velocity

N = 4
CONTRACT_INFOS = {
    "episode_done",
    "terminated",
    "truncated",
    "success",
    "alive",
    "mpc_state",
    "final_global_state",
    "episode_return",
    "episode_length",
    "level",
    "reward_terms",
}


@pytest.fixture(scope="module")
def env():
    return make("rover_landing", n_worlds=N)


@pytest.fixture(scope="module")
def step(env):
    return jax.jit(env.step)


@pytest.fixture(scope="module")
def reset(env):
    # Jitted like ``step``, so that both hand over committed arrays and ``step`` compiles once.
    return jax.jit(env.reset)


def hover(env, rover_cmd=(0.0, 0.0, 0.0)):
    drone = env.drone_action(jnp.broadcast_to(env.hover_cmd, (N, 4)))
    return {"drone": drone, "rover": jnp.broadcast_to(jnp.asarray(rover_cmd), (N, 3))}


def test_specs_follow_the_paper(env):
    assert env.agents == ("drone", "rover")
    assert env.policy_groups == (("drone",), ("rover",))
    assert env.obs_dim == {"drone": 29, "rover": 15}
    assert env.act_dim == {"drone": 4, "rover": 3}
    assert env.state_dim == 24 and env.n_levels == 6 and env.success_threshold == 0.65
    d, r = env.specs["drone"], env.specs["rover"]
    assert (d.mpc_model, d.mpc_state_dim, r.mpc_model, r.mpc_state_dim) == (
        "quadrotor",
        12,
        "rover",
        6,
    )
    low, high = quadrotor.action_bounds(0.0406)
    np.testing.assert_allclose(d.action_low, low)
    np.testing.assert_allclose(d.action_high, high)
    assert r.action_low == (-1.0, -1.0, -5.0) and r.action_high == (1.0, 1.0, 5.0)


def test_table4_levels():
    np.testing.assert_allclose(LEVELS.spawn_dxy, [0.5, 1.0, 1.5, 2.5, 3.5, 4.5])
    np.testing.assert_allclose(LEVELS.spawn_z_high, [1.0, 1.5, 1.5, 1.5, 1.5, 2.0])
    np.testing.assert_allclose(LEVELS.rover_v_max[1:], [0.3, 0.6, 0.9, 0.9, 1.0])
    assert np.asarray(LEVELS.rover_stationary).tolist() == [True] + [False] * 5
    np.testing.assert_allclose(LEVELS.sigma_mass, [0, 0, 0, 2e-3, 2e-3, 2e-3])
    np.testing.assert_allclose(LEVELS.sigma_inertia, [0, 0, 0, 1e-6, 1e-6, 1e-6])


def test_step_shapes_infos_and_rewards(env, step, reset):
    obs, state = reset(jax.random.key(0))
    assert obs["drone"].shape == (N, 29) and obs["rover"].shape == (N, 15)
    assert env.global_state(state).shape == (N, 24)
    obs, state, rewards, dones, infos = step(jax.random.key(1), state, hover(env))
    assert CONTRACT_INFOS <= set(infos) and set(infos) - CONTRACT_INFOS == {"events"}
    assert set(infos["reward_terms"]) == set(ALL_TERMS)
    assert infos["mpc_state"]["drone"].shape == (N, 12)
    assert infos["mpc_state"]["rover"].shape == (N, 6)
    assert infos["final_global_state"].shape == (N, 24)
    assert set(dones) == {"drone", "rover", "__all__"}
    drone_r, rover_r = agent_rewards(infos["reward_terms"])
    np.testing.assert_allclose(rewards["drone"], drone_r, rtol=1e-6)
    np.testing.assert_allclose(rewards["rover"], rover_r, rtol=1e-6)
    np.testing.assert_allclose(infos["episode_return"]["drone"], rewards["drone"], rtol=1e-6)
    assert np.all(np.asarray(infos["episode_length"]) == 1)
    assert np.all(np.asarray(infos["level"]) == 1)


def test_observations_and_mpc_states_read_the_state(env, step, reset):
    _, state = reset(jax.random.key(2), 3)
    acts = hover(env, (0.8, 0.3, 0.5))
    for i in range(10):
        obs, state, *_ = step(jax.random.key(10 + i), state, acts)
    sim, rover = state.sim, state.rover
    pos = np.asarray(dw.position(sim)[:, 0])
    np.testing.assert_allclose(obs["drone"][:, 0:3], pos, atol=1e-6)
    np.testing.assert_allclose(obs["drone"][:, 3:6], dw.velocity(sim)[:, 0], atol=1e-6)
    rot = np.asarray(dw.rotation_matrix(sim)[:, 0]).reshape(N, 9)
    np.testing.assert_allclose(obs["drone"][:, 6:15], rot, atol=1e-6)
    np.testing.assert_allclose(obs["drone"][:, 15:18], dw.body_rates(sim)[:, 0], atol=1e-6)
    np.testing.assert_allclose(obs["drone"][:, 18:20], rover.pos, atol=1e-6)
    np.testing.assert_allclose(obs["drone"][:, 20:22], world_velocity(rover), atol=1e-6)
    rel = pos - np.pad(np.asarray(rover.pos), ((0, 0), (0, 1)))
    np.testing.assert_allclose(obs["drone"][:, 26:29], rel, atol=1e-6)
    np.testing.assert_allclose(obs["rover"][:, 7:10], rel, atol=1e-6)
    # MPC states: the drone's position relative to the pad centre, the rover's to the drone.
    mpc = env.mpc_state(state)
    want_drone = np.array(dw.mpc_state(sim)[:, 0])
    want_drone[:, :3] = rel - np.array([0.0, 0.0, env.cfg.pad_height])
    want_rover = np.array(rover_mpc_state(rover))
    want_rover[:, :2] = -rel[:, :2]
    np.testing.assert_allclose(mpc["drone"], want_drone, atol=1e-6)
    np.testing.assert_allclose(mpc["rover"], want_rover, atol=1e-6)
    # The rover is moving at level 3, its planar speed limited to 0.6 m/s.
    speed = np.linalg.norm(np.asarray(mpc["rover"])[:, 3:5], axis=1)
    assert np.all(speed > 0.3) and np.all(speed <= 0.6 + 1e-5)


def test_pad_moves_with_the_rover_and_stands_still_at_level_1(env, step, reset):
    _, state = reset(jax.random.key(3), 2)
    start = np.asarray(state.rover.pos)
    acts = hover(env, (1.0, 0.0, 0.0))
    for i in range(50):  # 1 s
        obs, state, _, dones, infos = step(jax.random.key(100 + i), state, acts)
    assert not np.any(np.asarray(infos["episode_done"]))
    heading = np.asarray(state.rover.heading)
    moved = np.asarray(state.rover.pos) - start
    dist = 0.3 * (1.0 - 0.1 * (1.0 - np.exp(-10.0)))  # v_max 0.3 m/s with the 0.1 s lag
    np.testing.assert_allclose(moved, dist * np.stack([np.cos(heading), np.sin(heading)], 1), 2e-3)
    frame = env.frame(state)
    np.testing.assert_allclose(frame.rover_pos, state.rover.pos)
    d_xy = np.linalg.norm(np.asarray(dw.position(state.sim)[:, 0, :2] - state.rover.pos), axis=1)
    np.testing.assert_allclose(env.global_state(state)[:, 22], d_xy, rtol=1e-5)
    np.testing.assert_allclose(obs["rover"][:, 14], np.linalg.norm(obs["rover"][:, 7:10], axis=1))

    _, still = reset(jax.random.key(4), 1)
    before = np.asarray(still.rover.pos)
    for i in range(20):
        _, still, *_ = step(jax.random.key(200 + i), still, hover(env, (1.0, 1.0, 1.0)))
    np.testing.assert_allclose(still.rover.pos, before)
    assert step._cache_size() == 1  # levels are data: no recompilation


def test_spawns_follow_the_level_table(env):
    keys = jax.random.split(jax.random.key(5), 64)
    resets = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))  # the level is traced
    for level in range(1, 7):
        _, states = resets(keys, level)
        drone = np.asarray(dw.position(states.sim))[:, :, 0].reshape(-1, 3)
        rover = np.asarray(states.rover.pos).reshape(-1, 2)
        table = (LEVELS.spawn_dxy, LEVELS.spawn_z_low, LEVELS.spawn_z_high)
        dxy, z_lo, z_hi = (float(x[level - 1]) for x in table)
        off = np.abs(drone[:, :2] - rover)
        assert off.max() <= dxy + 1e-5 and off.max() > 0.8 * dxy
        assert drone[:, 2].min() >= z_lo - 1e-6 and drone[:, 2].max() <= z_hi + 1e-6
        assert np.abs(rover).max() <= env.cfg.rover_spawn_half_size + 1e-6
        mass = np.asarray(dw.mass(states.sim)).ravel()
        if level <= 3:
            np.testing.assert_allclose(mass, 0.0406, rtol=1e-6)
        else:
            assert 1.5e-3 < mass.std() < 2.5e-3 and abs(mass.mean() - 0.0406) < 5e-4
        rpm = np.asarray(states.sim.states.rotor_vel).reshape(-1, 4)
        assert rpm.min() > 1e4  # rotors start at hover rpm


def test_crash_ends_the_episode_and_resets_the_world(env, step, reset):
    obs, state = reset(jax.random.key(6), 1)
    fall = {
        "drone": jnp.tile(jnp.asarray([0.0, 0.0, 0.0, -1.0]), (N, 1)),
        "rover": jnp.zeros((N, 3)),
    }
    ended = np.zeros(N, bool)
    for i in range(100):
        obs, state, rewards, dones, infos = step(jax.random.key(300 + i), state, fall)
        done = np.asarray(infos["episode_done"])
        if done.any():
            assert np.all(np.asarray(infos["terminated"])[done])
            assert np.all(np.asarray(infos["events"]["crashed"])[done])
            assert not np.any(np.asarray(infos["success"])[done])
            assert np.all(np.asarray(rewards["drone"])[done] < -40.0)
            assert np.all(np.asarray(state.t)[done] == 0)
            assert np.all(np.asarray(dones["__all__"]) == done)
            # The returned observation is the new episode's: the drone is back in the air.
            assert np.all(np.asarray(obs["drone"])[done, 2] >= 0.5 - 1e-6)
            fgs = np.asarray(infos["final_global_state"])[done]
            assert np.all(fgs[:, 2] < 0.3)
        ended |= done
        if ended.all():
            break
    assert ended.all()


def test_same_key_same_trajectory(env, step, reset):
    def run():
        _, st = reset(jax.random.key(7), 4)
        acts = hover(env, (0.5, -0.5, 1.0))
        out = []
        for i in range(5):
            obs, st, *_ = step(jax.random.key(400 + i), st, acts)
            out.append(np.asarray(obs["drone"]))
        return np.stack(out)

    np.testing.assert_array_equal(run(), run())


def test_bad_input_raises_naming_the_problem(env, reset):
    _, state = reset(jax.random.key(8))
    with pytest.raises(KeyError, match="rover"):
        env.step(jax.random.key(0), state, {"drone": jnp.zeros((N, 4))})
    with pytest.raises(ValueError, match="drone"):
        env.step(jax.random.key(0), state, {"drone": jnp.zeros((N, 3)), "rover": jnp.zeros((N, 3))})
    with pytest.raises(ValueError, match="level"):
        env.set_level(state, 7)
    with pytest.raises(TypeError):
        make("rover_landing", n_world=3)


def test_rover_is_held_at_the_arena_edge_and_penalized(env, step, reset):
    _, state = reset(jax.random.key(9), 6)
    edge = env.cfg.rover_arena_half_size
    rover = state.rover.replace(
        pos=jnp.tile(jnp.asarray([edge - 0.01, 0.0]), (N, 1)), heading=jnp.zeros(N)
    )
    state = state.replace(rover=rover)
    for i in range(10):
        _, state, _, _, infos = step(jax.random.key(500 + i), state, hover(env, (1.0, 0.0, 0.0)))
    np.testing.assert_allclose(state.rover.pos[:, 0], edge)
    assert np.all(np.asarray(infos["events"]["rover_at_edge"]))
    np.testing.assert_allclose(infos["reward_terms"]["rover_boundary"], -1.0)


def test_smoothness_is_charged_on_normalized_actions(env, step, reset):
    # From hover, a full-range yaw step (normalized 0 -> 1, pi rad) and a rover omega step
    # (0 -> 0.5, i.e. 2.5 rad/s) cost c * 1^2 and c * 0.5^2, as in pursuit-evasion.
    _, state = reset(jax.random.key(5))
    act = hover(env, rover_cmd=(0.0, 0.0, 0.5))
    act["drone"] = act["drone"].at[:, 2].set(1.0)
    terms = step(jax.random.key(6), state, act)[4]["reward_terms"]
    r = env.cfg.rewards
    np.testing.assert_allclose(terms["rpy_smoothness"], -r.rpy_smoothness * 1.0, rtol=1e-5)
    np.testing.assert_allclose(terms["thrust_smoothness"], 0.0, atol=1e-9)
    np.testing.assert_allclose(
        terms["rover_omega_smoothness"], -r.rover_omega_smoothness * 0.25, rtol=1e-5
    )
