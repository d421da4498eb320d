"""The landing env against the env contract: shapes, observations read from the state, the
action box, the rover's commands (never limited) and initial velocities, absolute drone
spawns, the Ornstein-Uhlenbeck disturbance, the 25 s time limit, auto-reset, determinism."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from marlmpc.dynamics.mecanum import X3, inverse_kinematics
from marlmpc.envs import drone_world as dw
from marlmpc.envs import make
from marlmpc.envs.landing.config import LEVELS
from marlmpc.envs.landing.env import DRONE_LOG_STD, ROVER_LOG_STD
from marlmpc.envs.landing.rewards import ALL_TERMS, agent_rewards
from marlmpc.envs.rover import body_velocity, rover_mpc_state, world_velocity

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
    return make("landing", n_worlds=N)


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


def test_specs_follow_the_published_runs(env):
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
    assert (d.mpc_cost, r.mpc_cost) == ("quadrotor_shared", "rover")
    np.testing.assert_allclose(d.action_low, [-0.1, -0.1, -0.001, 0.076905])
    np.testing.assert_allclose(d.action_high, [0.1, 0.1, 0.001, 0.72])
    assert r.action_low == (-1.0, -1.0, -5.0) and r.action_high == (1.0, 1.0, 5.0)
    assert d.log_std_init == DRONE_LOG_STD == (-0.5, -0.5, -1.0, -1.3)
    assert r.log_std_init == ROVER_LOG_STD == (-0.6, -0.6, -0.6)
    cmd = env.drone_command(jnp.array([[-1.0] * 4, [1.0] * 4, [0.0] * 4, [3.0] * 4]))
    np.testing.assert_allclose(cmd[0], d.action_low, rtol=1e-6)
    np.testing.assert_allclose(cmd[1], d.action_high, rtol=1e-6)
    np.testing.assert_allclose(cmd[2, 3], (0.076905 + 0.72) / 2, rtol=1e-6)
    np.testing.assert_allclose(cmd[3], cmd[1], rtol=1e-6)  # clipped to the box
    np.testing.assert_allclose(env.drone_command(env.drone_action(cmd[:3])), cmd[:3], atol=1e-7)
    assert env.cfg.episode_seconds == 25.0 and env.cfg.max_steps == 1250


def test_table4_levels():
    np.testing.assert_allclose(LEVELS.spawn_dxy, [0.5, 1.0, 1.5, 2.5, 3.5, 4.5])
    np.testing.assert_allclose(LEVELS.spawn_z_low, [0.5] * 6)
    np.testing.assert_allclose(LEVELS.spawn_z_high, [1.0, 1.5, 1.5, 1.5, 1.5, 2.0])
    np.testing.assert_allclose(LEVELS.rover_spawn_xy, [0.3, 0.5, 0.5, 0.7, 1.0, 2.0])
    np.testing.assert_allclose(LEVELS.rover_v_max, [0.0, 0.3, 0.6, 0.9, 0.9, 1.0])
    np.testing.assert_allclose(LEVELS.sigma_mass, [0, 0, 0, 2e-3, 2e-3, 5e-3], rtol=1e-6)
    np.testing.assert_allclose(LEVELS.sigma_inertia, [0, 0, 0, 1e-6, 1e-6, 1e-6], rtol=1e-6)
    np.testing.assert_allclose(LEVELS.sigma_force, [0, 0, 0, 5e-3, 5e-3, 5e-3], rtol=1e-6)
    np.testing.assert_allclose(LEVELS.sigma_torque, [0, 0, 0, 5e-5, 5e-5, 5e-5], rtol=1e-6)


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


def test_rover_commands_are_never_limited(env, step, reset):
    # Level 1 ("stationary": the rover starts at rest): a full forward command drives it at
    # 1 m/s through the 0.1 s wheel lag.
    _, state = reset(jax.random.key(3), 1)
    np.testing.assert_allclose(body_velocity(state.rover), 0.0, atol=1e-7)
    start = np.asarray(state.rover.pos)
    acts = hover(env, (1.0, 0.0, 0.0))
    for i in range(50):  # 1 s
        obs, state, _, dones, infos = step(jax.random.key(100 + i), state, acts)
    assert not np.any(np.asarray(infos["episode_done"]))
    heading = np.asarray(state.rover.heading)
    moved = np.asarray(state.rover.pos) - start
    dist = 1.0 * (1.0 - 0.1 * (1.0 - np.exp(-10.0)))
    np.testing.assert_allclose(moved, dist * np.stack([np.cos(heading), np.sin(heading)], 1), 2e-3)
    np.testing.assert_allclose(body_velocity(state.rover), [[1.0, 0.0, 0.0]] * N, atol=1e-3)
    frame = env.frame(state)
    np.testing.assert_allclose(frame.rover_pos, state.rover.pos)
    d_xy = np.linalg.norm(np.asarray(dw.position(state.sim)[:, 0, :2] - state.rover.pos), axis=1)
    np.testing.assert_allclose(env.global_state(state)[:, 22], d_xy, rtol=1e-5)
    rel = np.linalg.norm(obs["rover"][:, 7:10], axis=1)
    np.testing.assert_allclose(obs["rover"][:, 14], rel, rtol=1e-6)
    # Level 2 (v_max 0.3 m/s): the commanded 0.6 m/s sideways and 2 rad/s are reached, as
    # at every level, whatever the initial velocity.
    _, state = reset(jax.random.key(4), 2)
    for i in range(50):
        _, state, *_ = step(jax.random.key(200 + i), state, hover(env, (0.0, 0.6, 0.4)))
    np.testing.assert_allclose(body_velocity(state.rover), [[0.0, 0.6, 2.0]] * N, atol=1e-3)
    assert step._cache_size() == 1  # levels are data: no recompilation


def test_rover_starts_with_velocities_within_the_level_v_max(env):
    keys = jax.random.split(jax.random.key(6), 64)
    resets = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))
    for level in range(1, 7):
        _, states = resets(keys, level)
        # The drawn initial velocity is the command the rover starts from (the smoothness of
        # the first step is measured from it); its wheels are at that command's steady state.
        cmd = np.asarray(states.rover_cmd).reshape(-1, 3)
        wheels = np.asarray(states.rover.wheel_speeds).reshape(-1, 4)
        np.testing.assert_allclose(wheels, inverse_kinematics(jnp.asarray(cmd)), atol=1e-4)
        v = np.asarray(jax.vmap(body_velocity)(states.rover)).reshape(-1, 3)
        free = np.abs(wheels).max(axis=1) < X3.omega_max - 1e-3  # no wheel saturated
        np.testing.assert_allclose(v[free], cmd[free], atol=1e-4)
        v_max = float(LEVELS.rover_v_max[level - 1])
        bound = v_max * np.array([1.0, 1.0, 5.0])
        assert np.all(np.abs(cmd) <= bound + 1e-6), level
        assert np.all(np.abs(v) <= bound + 1e-5), level
        if level == 1:
            np.testing.assert_allclose(v, 0.0, atol=1e-7)
        else:  # uniform over the box: it is filled
            assert np.all(np.abs(cmd).max(axis=0) > 0.9 * bound), level
            assert np.all(np.abs(cmd.mean(axis=0)) < 0.15 * bound), level
        if level <= 2:  # from level 3 on, some drawn velocities saturate a wheel
            assert free.all(), level


def test_spawns_follow_the_level_table(env):
    keys = jax.random.split(jax.random.key(5), 64)
    resets = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))  # the level is traced
    for level in range(1, 7):
        _, states = resets(keys, level)
        drone = np.asarray(dw.position(states.sim))[:, :, 0].reshape(-1, 3)
        rover = np.asarray(states.rover.pos).reshape(-1, 2)
        k = level - 1
        dxy, z_lo, z_hi = (
            float(x[k]) for x in (LEVELS.spawn_dxy, LEVELS.spawn_z_low, LEVELS.spawn_z_high)
        )
        # The drone's box is absolute (world frame), not around the rover.
        assert np.abs(drone[:, :2]).max() <= dxy + 1e-5
        assert np.abs(drone[:, :2]).max() > 0.9 * dxy
        assert drone[:, 2].min() >= z_lo - 1e-6 and drone[:, 2].max() <= z_hi + 1e-6
        r_xy = float(LEVELS.rover_spawn_xy[k])
        assert np.abs(rover).max() <= r_xy + 1e-6 and np.abs(rover).max() > 0.9 * r_xy
        if level == 6:  # relative offsets exceed the drone box: they are not what is drawn
            assert np.abs(drone[:, :2] - rover).max() > dxy
        mass = np.asarray(dw.mass(states.sim)).ravel()
        sigma = float(LEVELS.sigma_mass[k])
        if sigma == 0.0:
            np.testing.assert_allclose(mass, 0.0406, rtol=1e-6)
        else:
            assert 0.8 * sigma < mass.std() < 1.2 * sigma, level
            assert abs(mass.mean() - 0.0406) < 0.25 * sigma
        rpm = np.asarray(states.sim.states.rotor_vel).reshape(-1, 4)
        assert rpm.min() > 1e4  # rotors start at hover rpm
        np.testing.assert_allclose(states.sim.states.force, 0.0)


def test_ornstein_uhlenbeck_disturbance_from_level_4(env, step, reset):
    _, state = reset(jax.random.key(7), 3)
    for i in range(3):
        _, state, *_ = step(jax.random.key(600 + i), state, hover(env))
    assert float(jnp.abs(state.sim.states.force).max()) == 0.0
    state = env.set_level(state, 4)
    _, state, *_ = step(jax.random.key(700), state, hover(env))
    force = np.asarray(state.sim.states.force)
    assert 0.0 < np.abs(force).max() < 0.01 and np.abs(state.sim.states.torque).max() > 0.0
    # Stationary std of the process: sigma_force (5 mN) after many time constants (1 / 0.5 s).
    big = make("landing", n_worlds=512, level=4)
    row = jax.tree.map(lambda x: x[3], LEVELS)
    sim = big.world.init_data()

    @jax.jit
    def run(sim, key):
        return jax.lax.scan(
            lambda s, k: (big._disturb(k, s, row), None), sim, jax.random.split(key, 500)
        )[0]

    sim = run(sim, jax.random.key(8))  # 10 s
    assert float(jnp.std(sim.states.force)) == pytest.approx(5e-3, rel=0.1)
    assert float(jnp.std(sim.states.torque)) == pytest.approx(5e-5, rel=0.1)


def test_time_limit_is_1250_steps(env, step, reset):
    _, state = reset(jax.random.key(8), 1)
    state = state.replace(t=jnp.full((N,), 1248, jnp.int32))
    _, state, _, _, infos = step(jax.random.key(1), state, hover(env))
    assert not np.any(np.asarray(infos["episode_done"]))
    _, state, _, _, infos = step(jax.random.key(2), state, hover(env))
    assert np.all(np.asarray(infos["truncated"])) and not np.any(np.asarray(infos["terminated"]))
    assert np.all(np.asarray(infos["episode_length"]) == 1250)
    assert np.all(np.asarray(state.t) == 0)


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
        make("landing", n_world=3)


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


def test_smoothness_is_charged_on_physical_command_changes(env, step, reset):
    # From hover (the command an episode starts from), a full roll and yaw action
    # (0.1 rad, 0.001 rad) and a rover omega action 0.5 (2.5 rad/s, from rest at level 1)
    # cost 5 (0.1^2 + 0.001^2) and 0.001 * 2.5^2.
    _, state = reset(jax.random.key(5), 1)
    act = hover(env, rover_cmd=(0.0, 0.0, 0.5))
    act["drone"] = act["drone"].at[:, 0].set(1.0).at[:, 2].set(1.0)
    terms = step(jax.random.key(6), state, act)[4]["reward_terms"]
    r = env.cfg.rewards
    assert (r.rpy_smoothness, r.thrust_smoothness) == (5.0, 3.0)
    np.testing.assert_allclose(terms["rpy_smoothness"], -5.0 * (0.01 + 1e-6), rtol=1e-5)
    np.testing.assert_allclose(terms["thrust_smoothness"], 0.0, atol=1e-9)
    np.testing.assert_allclose(terms["rover_omega_smoothness"], -0.001 * 6.25, rtol=1e-5)
    np.testing.assert_allclose(terms["rover_vx_smoothness"], 0.0, atol=1e-9)
    # Full thrust from hover: 3 (0.72 N - m g)^2.
    act = hover(env)
    act["drone"] = act["drone"].at[:, 3].set(1.0)
    terms = step(jax.random.key(7), state, act)[4]["reward_terms"]
    want = -3.0 * (0.72 - env.cfg.drone_mass * 9.81) ** 2
    np.testing.assert_allclose(terms["thrust_smoothness"], want, rtol=1e-5)
