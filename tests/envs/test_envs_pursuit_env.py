"""Pursuit-evasion env on crafted states: action box, penalties on physical commands,
deaths, dead drones, wins, timeout, masking, layout, disturbances, determinism."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from marlmpc.envs import drone_world as dw
from marlmpc.envs import make
from marlmpc.envs.pursuit_evasion import env as pe

N = 2
MG = 0.0406 * 9.81
# Evaders at their nominal spawns, pursuers 1 m apart (no free win): a layout to edit.
LAYOUT = np.array([[0.0, -0.5, 1.0], [0.0, 0.5, 1.0], [3.0, -0.5, 1.0], [3.0, 0.5, 1.0]])


@pytest.fixture(scope="module")
def env():
    return make("pursuit_evasion", n_worlds=N, level=1)


@pytest.fixture(scope="module")
def step(env):
    return jax.jit(env.step)


@pytest.fixture(scope="module")
def start(env):
    return jax.jit(env.reset)(jax.random.key(0))


def actions(env, action=(0.0, 0.0, 0.0, 0.0)):
    """The same normalized action for both evaders in every world (zero = hover)."""
    return {a: jnp.broadcast_to(jnp.asarray(action, jnp.float32), (N, 4)) for a in env.agents}


def crafted(state, pos=None, target=((0, 1), (0, 1))):
    """``state`` with positions ``pos`` (N, 4, 3) (default LAYOUT) and fixed targets."""
    pos = np.broadcast_to(LAYOUT, (N, 4, 3)) if pos is None else pos
    states = state.sim.states.replace(pos=jnp.asarray(pos, jnp.float32))
    return state.replace(
        sim=state.sim.replace(states=states), target=jnp.asarray(target, jnp.int32)
    )


def test_layouts_match_arrays(env, start):
    obs, state = start
    for layout, dim in ((pe.OBS_LAYOUT, pe.OBS_DIM), (pe.STATE_LAYOUT, pe.STATE_DIM)):
        spans = sorted((s.start, s.stop) for s in layout.values())
        assert spans[0][0] == 0 and spans[-1][1] == dim
        assert all(a[1] == b[0] for a, b in zip(spans, spans[1:], strict=False))
    assert (pe.OBS_DIM, pe.STATE_DIM) == (52, 80)
    assert env.obs_dim == {a: 52 for a in env.agents} and env.state_dim == 80
    for agent in env.agents:
        assert obs[agent].shape == (N, 52) and obs[agent].dtype == jnp.float32
        assert env.mpc_state(state)[agent].shape == (N, env.specs[agent].mpc_state_dim)
    assert env.global_state(state).shape == (N, 80)


def test_action_box_and_per_agent_specs(env):
    spec = env.specs["evader_0"]
    np.testing.assert_allclose(spec.action_low, [-0.2, -0.2, -0.1, 0.5 * MG], rtol=1e-6)
    np.testing.assert_allclose(spec.action_high, [0.2, 0.2, 0.1, 1.5 * MG], rtol=1e-6)
    assert spec.log_std_init == pe.INITIAL_LOG_STD == (-0.5, -0.5, -1.0, -1.3)
    assert spec.mpc_cost == "quadrotor"
    cmd = np.asarray(env.evader_command(jnp.array([[0.0] * 4, [1.0] * 4, [-1.0] * 4, [2.0] * 4])))
    np.testing.assert_allclose(cmd[0], env.hover_cmd, rtol=1e-6)  # zero action = hover
    np.testing.assert_allclose(cmd[0], [0.0, 0.0, 0.0, MG], rtol=1e-6)
    np.testing.assert_allclose(cmd[1], spec.action_high, rtol=1e-6)
    np.testing.assert_allclose(cmd[2], spec.action_low, rtol=1e-6)
    np.testing.assert_allclose(cmd[3], cmd[1], rtol=1e-6)  # clipped to the box


def test_reset_uses_the_spawn_draw(env, start):
    _, state = start
    k_spawn = jax.random.split(jax.random.key(0), 3)[0]
    spawn = env.spawn_positions(k_spawn, jnp.asarray(1))
    np.testing.assert_allclose(state.sim.states.pos, spawn, atol=1e-6)
    assert np.asarray(state.alive).all() and state.time.tolist() == [0, 0]
    np.testing.assert_allclose(state.sim.params.mass, env.cfg.nominal_mass, rtol=1e-6)
    np.testing.assert_allclose(state.prev_cmd, np.broadcast_to(env.hover_cmd, (N, 2, 4)))


def test_observation_contents_at_reset(env, start):
    obs, state = start
    pos = np.asarray(state.sim.states.pos)
    vel = np.asarray(state.sim.states.vel)
    o0, o1 = np.asarray(obs["evader_0"]), np.asarray(obs["evader_1"])
    L = pe.OBS_LAYOUT
    np.testing.assert_allclose(o0[:, L["own_pos"]], pos[:, 0])
    np.testing.assert_allclose(o1[:, L["own_pos"]], pos[:, 1])
    np.testing.assert_allclose(o0[:, L["own_rot"]], np.tile(np.eye(3).ravel(), (N, 1)), atol=1e-6)
    assert o0[0, L["agent_id"]].tolist() == [1, 0] and o1[0, L["agent_id"]].tolist() == [0, 1]
    # Shared blocks (position, velocity, alive) of every drone, the same for both evaders.
    for k, name in enumerate(("evader_0", "evader_1", "pursuer_0", "pursuer_1")):
        block = np.concatenate([pos[:, k], vel[:, k], np.ones((N, 1))], axis=-1)
        np.testing.assert_allclose(o0[:, L[name]], block, atol=1e-6)
        np.testing.assert_allclose(o1[:, L[name]], block, atol=1e-6)
    target = np.asarray(state.target)
    want = np.eye(2)[target].reshape(N, 4)
    np.testing.assert_array_equal(o0[:, L["targets"]], want)
    np.testing.assert_array_equal(o1[:, L["targets"]], want)
    gs = np.asarray(env.global_state(state))
    S = pe.STATE_LAYOUT
    np.testing.assert_allclose(gs[:, S["p1"]][:, :3], pos[:, 3])
    assert [gs[0, S[d]][18] for d in ("e0", "e1", "p0", "p1")] == [1, 1, 1, 1]
    np.testing.assert_array_equal(gs[:, S["targets"]], want)


def test_dead_drones_are_masked_in_observations_not_in_the_state(env, start):
    _, state = start
    state = crafted(state, target=((1, 0), (1, 0)))
    state = state.replace(alive=state.alive.at[:, 1].set(False).at[:, 2].set(False))
    obs = env.observations(state)
    o0, o1 = np.asarray(obs["evader_0"]), np.asarray(obs["evader_1"])
    L = pe.OBS_LAYOUT
    assert o1[0, L["agent_id"]].tolist() == [0, 0] and o0[0, L["agent_id"]].tolist() == [1, 0]
    for o in (o0, o1):
        assert np.all(o[:, L["evader_1"]] == 0) and np.all(o[:, L["pursuer_0"]] == 0)
        assert o[0, L["evader_0"]][-1] == 1 and o[0, L["pursuer_1"]][-1] == 1
        assert o[0, L["targets"]].tolist() == [0, 0, 1, 0]  # dead pursuer 0's target is zero
    np.testing.assert_allclose(o1[:, L["own_pos"]], LAYOUT[None, 1].repeat(N, 0))  # own kept
    gs = np.asarray(env.global_state(state))
    S = pe.STATE_LAYOUT
    assert [gs[0, S[d]][18] for d in ("e0", "e1", "p0", "p1")] == [1, 0, 0, 1]
    np.testing.assert_allclose(gs[:, S["e1"]][:, :3], LAYOUT[None, 1].repeat(N, 0))
    assert gs[0, S["targets"]].tolist() == [0, 1, 1, 0]


def test_penalties_charge_the_physical_commands(env, step, start):
    state = crafted(start[1])
    act = actions(env, (1.0, 0.0, -1.0, 1.0))  # [0.2 rad, 0, -0.1 rad, 1.5 m g]
    _, s1, rewards, _, info = step(jax.random.key(1), state, act)
    t = {k: np.asarray(v) for k, v in info["reward_terms"].items()}
    # Both evaders, prev = hover at the episode start, divided by n_pairs = 2.
    np.testing.assert_allclose(t["hover_thrust"], -0.5 * (0.5 * MG) ** 2, rtol=1e-5)
    np.testing.assert_allclose(t["thrust_smoothness"], -5.0 * (0.5 * MG) ** 2, rtol=1e-5)
    np.testing.assert_allclose(t["control_smoothness"], -1.0 * (0.04 + 0.01), rtol=1e-5)
    np.testing.assert_allclose(t["proximity"], 0.3 * np.exp(-2.5 * 1.0) / 2, rtol=1e-3)
    np.testing.assert_allclose(s1.prev_cmd[:, 0], [[0.2, 0.0, -0.1, 1.5 * MG]] * N, rtol=1e-6)
    total = sum(t.values())
    np.testing.assert_allclose(rewards["evader_0"], total, rtol=1e-6)
    np.testing.assert_allclose(rewards["evader_1"], total, rtol=1e-6)
    # The same command again: no smoothness cost, the hover cost stays.
    t2 = step(jax.random.key(2), s1, act)[4]["reward_terms"]
    np.testing.assert_allclose(t2["thrust_smoothness"], 0.0, atol=1e-9)
    np.testing.assert_allclose(t2["control_smoothness"], 0.0, atol=1e-9)
    np.testing.assert_allclose(t2["hover_thrust"], t["hover_thrust"], rtol=1e-5)


def test_proximity_at_the_published_spawn(env, step, start):
    _, state = start
    pos = np.asarray(state.sim.states.pos)
    t = step(jax.random.key(3), state, actions(env))[4]["reward_terms"]
    d_pp = np.linalg.norm(pos[:, 2] - pos[:, 3], axis=-1)
    np.testing.assert_allclose(t["proximity"], 0.15 * np.exp(-2.5 * d_pp), rtol=2e-2)
    assert 0.03 < float(np.mean(t["proximity"])) < 0.06  # about +0.04 at spawn


def test_capture_kills_dead_pursuer_falls_dead_evader_keeps_flying(env, step, start):
    pos = np.broadcast_to(LAYOUT, (N, 4, 3)).copy()
    pos[0, 2] = pos[0, 0] + [0.0, 0.0, 0.3]  # pursuer 0 within d_pe = 0.5 m of evader 0
    state = crafted(start[1], pos)
    obs, s1, rewards, dones, info = step(jax.random.key(1), state, actions(env))
    assert bool(dones["evader_0"][0]) and not bool(dones["evader_1"][0])
    assert info["alive"]["evader_0"].tolist() == [False, True]
    assert np.asarray(info["pursuer_alive"]).tolist() == [[False, True], [True, True]]
    np.testing.assert_allclose(info["reward_terms"]["capture"], [-2.5, 0.0])
    assert not bool(dones["__all__"][0])
    assert np.all(np.asarray(obs["evader_1"])[0, pe.OBS_LAYOUT["evader_0"]] == 0)
    assert int(s1.target[0, 0]) == 1 and int(s1.target[0, 1]) == 1  # retargeted to e1
    # The dead evader flies the actions it gets (full thrust: it climbs); the dead pursuer
    # is commanded zero thrust and falls. Neither is frozen.
    climb = {"evader_0": jnp.tile(jnp.asarray([0.0, 0.0, 0.0, 1.0]), (N, 1))}
    climb["evader_1"] = jnp.zeros((N, 4))
    s, z0 = s1, np.asarray(dw.position(s1.sim))[0]
    for i in range(20):  # 0.4 s
        _, s, _, _, info = step(jax.random.key(10 + i), s, climb)
        # World 0: the dead evader's full thrust costs nothing, the live one hovers.
        assert abs(float(info["reward_terms"]["hover_thrust"][0])) < 1e-9
    z = np.asarray(dw.position(s.sim))[0]
    vel = np.asarray(dw.velocity(s.sim))[0]
    assert z[0, 2] - z0[0, 2] > 0.1 and vel[0, 2] > 0.5  # dead evader climbs
    assert z[2, 2] - z0[2, 2] < -0.2 and vel[2, 2] < -1.0  # dead pursuer falls
    assert bool(s.alive[0, 1]) and bool(s.alive[0, 3])


def test_evader_win_resets_the_world(env, step, start):
    pos = np.broadcast_to(LAYOUT, (N, 4, 3)).copy()
    pos[1, 3] = pos[1, 2] + [0.0, 0.2, 0.0]  # world 1: pursuers collide
    _, s1, rewards, dones, info = step(jax.random.key(3), crafted(start[1], pos), actions(env))
    assert info["success"].tolist() == [False, True]
    assert info["evader_win"].tolist() == [False, True]
    assert info["free_win"].tolist() == [False, True]  # decided on the first step
    assert info["terminated"].tolist() == [False, True] and not bool(info["truncated"][1])
    assert dones["__all__"].tolist() == [False, True]
    assert float(info["reward_terms"]["pursuer_collision"][1]) == pytest.approx(15.0)
    assert 0.0 <= float(info["reward_terms"]["closing_velocity"][1]) < 0.05  # from rest
    final = np.asarray(info["final_global_state"])[1]
    assert [final[pe.STATE_LAYOUT[d]][18] for d in ("e0", "e1", "p0", "p1")] == [1, 1, 0, 0]
    assert np.asarray(s1.alive[1]).all() and int(s1.time[1]) == 0 and int(s1.time[0]) == 1
    assert float(info["episode_return"]["evader_0"][1]) == pytest.approx(
        float(rewards["evader_0"][1])
    )
    assert int(info["episode_length"][1]) == 1


def test_pursuer_win_when_all_evaders_die(env, step, start):
    pos = np.broadcast_to(LAYOUT, (N, 4, 3)).copy()
    pos[0, 0, 2] = pos[0, 1, 2] = 0.45  # both evaders below the 0.5 m floor
    _, _, _, dones, info = step(jax.random.key(4), crafted(start[1], pos), actions(env))
    assert info["pursuer_win"].tolist() == [True, False] and info["success"].tolist() == [False] * 2
    np.testing.assert_allclose(info["reward_terms"]["boundary"], [-5.0, 0.0])


def test_timeout_is_truncation_not_a_win(env, step, start):
    state = crafted(start[1]).replace(time=jnp.full((N,), env.cfg.episode_steps - 1, jnp.int32))
    _, s1, _, dones, info = step(jax.random.key(5), state, actions(env))
    assert info["truncated"].tolist() == [True, True] and not info["terminated"].any()
    assert not info["success"].any() and dones["__all__"].all()
    assert info["episode_length"].tolist() == [1000, 1000] and s1.time.tolist() == [0, 0]


def test_white_noise_disturbances_from_level_6(env, step, start):
    state = crafted(start[1])

    def after(level, key):
        s = step(jax.random.key(key), env.set_level(state, level), actions(env))[1]
        return np.asarray(s.sim.states.pos), np.asarray(s.sim.states.force)

    pos_a, force = after(6, 1)
    pos_b, _ = after(6, 2)
    assert 1e-4 < np.abs(force).max() < 0.03  # the last substep's draw, sigma 5 mN
    assert np.abs(pos_a - pos_b).max() > 1e-6  # the noise depends on the step key
    pos_c, force = after(5, 1)
    pos_d, _ = after(5, 2)
    assert np.abs(force).max() == 0.0 and np.abs(pos_c - pos_d).max() == 0.0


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
    # Only the simulator's mass changes: the action box keeps the nominal 40.6 g.
    assert e.specs["evader_0"].action_high[3] == pytest.approx(1.5 * MG, rel=1e-6)


def test_draws_choose_which_quantities_are_randomized():
    def first_step(draws):
        e = make("pursuit_evasion", n_worlds=N, level=10, draws=draws)
        _, s = jax.jit(e.reset)(jax.random.key(0))
        _, s, *_ = jax.jit(e.step)(jax.random.key(1), s, actions(e))
        mass_off = np.abs(np.asarray(s.sim.params.mass) - e.cfg.nominal_mass).max()
        inertia = np.asarray(s.sim.params.J)
        inertia_off = np.abs(inertia - inertia[0, 0]).max()
        return mass_off, inertia_off, np.abs(np.asarray(s.sim.states.force)).max()

    mass, inertia, force = first_step(("force", "torque"))
    assert mass == 0.0 and inertia == 0.0 and force > 1e-4
    mass, inertia, force = first_step(("mass",))
    assert mass > 1e-4 and inertia == 0.0 and force == 0.0
    mass, inertia, force = first_step(("mass", "inertia", "force", "torque"))
    assert mass > 1e-4 and inertia > 1e-9 and force > 1e-4


def test_new_episodes_use_the_new_level_randomization(env, step, start):
    state = env.set_level(crafted(start[1]), 6).replace(
        time=jnp.full((N,), env.cfg.episode_steps - 1, jnp.int32)
    )
    _, s1, _, _, info = step(jax.random.key(9), state, actions(env))
    assert info["level"].tolist() == [6, 6] and int(s1.level) == 6
    mass = np.asarray(s1.sim.params.mass)
    assert np.all(np.abs(mass - env.cfg.nominal_mass) > 1e-7)  # sigma_m = 2 g at level 6


def test_bad_input_is_rejected(env, start):
    _, state = start
    with pytest.raises(ValueError, match="level"):
        make("pursuit_evasion", level=11)
    with pytest.raises(ValueError, match="evader_mass"):
        make("pursuit_evasion", evader_mass=(0.04, -1.0))
    with pytest.raises(ValueError, match="draws: unknown \\['drag'\\]"):
        make("pursuit_evasion", draws=("mass", "drag"))
    with pytest.raises(ValueError, match="evader_thrust_range"):
        make("pursuit_evasion", evader_thrust_range=(1.5, 0.5))
    with pytest.raises(ValueError, match="evader_1"):
        env.step(
            jax.random.key(0), state, {"evader_0": jnp.zeros((N, 4)), "evader_1": jnp.zeros((N, 3))}
        )
    with pytest.raises(TypeError):
        make("pursuit_evasion", no_such_field=1)
