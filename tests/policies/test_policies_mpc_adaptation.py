"""Thrust adaptation of the quadrotor MPC actor (``MPCActor.adaptation``): off it is the
published actor; on, its estimate of the drone's thrust gain converges to the true one and
the MPC plans with it."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from marlmpc.dynamics.quadrotor import NOMINAL_MASS_KG
from marlmpc.envs import make
from marlmpc.envs.landing.transfer import TransferConfig, TransferLanding
from marlmpc.mappo.config import ActorConfig
from marlmpc.mappo.learners import make_actor
from marlmpc.mpc.condense import rk4_step
from marlmpc.policies.mpc_actor import make_mpc_actor
from marlmpc.policies.mpc_adaptation import GainAdaptation

N = 8


def _actor(env, tau, delay=0):
    spec = env.specs["drone"]
    return make_mpc_actor(
        spec.obs_dim,
        "quadrotor_shared",
        spec.action_low,
        spec.action_high,
        delay_steps=delay,
        thrust_adaptation_s=tau,
    )


@pytest.fixture(scope="module")
def env():
    return make("landing", n_worlds=N, level=1, episode_seconds=3.0)


def test_without_adaptation_it_is_the_published_actor_and_a_fresh_estimate_changes_nothing(env):
    off, on = _actor(env, 0.0), _actor(env, 0.5)
    assert off.adaptation is None and off.ocp.nx == off.state_dim == 12
    assert set(off.cold_start(N)) == {"u", "ok"}
    assert on.ocp.nx == 13 and on.state_dim == 12 and on.n_params == off.n_params
    # A fresh episode's filter state is all zeros (as a deployed program's memory starts).
    assert all(not np.any(np.asarray(v)) for v in jax.tree.leaves(on.cold_start(N)["gain"]))
    params = off.init(jax.random.key(0))
    obs = jax.random.normal(jax.random.key(1), (N, off.obs_dim))
    x0 = env.mpc_state(env.reset(jax.random.key(2))[1])["drone"]
    a = off(params, obs, x0, off.cold_start(N))
    b = on(params, obs, x0, on.cold_start(N))
    # theta = 1 with no weight: the 13-state MPC solves the published problem.
    np.testing.assert_allclose(np.asarray(a.mean), np.asarray(b.mean), atol=1e-5)
    np.testing.assert_array_equal(np.asarray(b.warm["gain"]["dtheta"]), 0.0)


def test_the_estimate_converges_to_the_drones_thrust_gain(env):
    """Drones 15 % heavier or lighter than the model, with the step of command latency the
    actor compensates and the transfer world's motion-capture noise through its estimator
    (the shipped landing_mpc_safe's setting, whose acting command is the one sent a step
    before): after
    2 s the estimate is within 3 % of the true gain (nominal over true mass), where the
    nominal model is off by up to 15 %."""
    world = TransferLanding(
        env, dataclasses.replace(TransferConfig(), mass_error=0.15, thrust_error=0.0)
    )
    actor = _actor(env, 0.5, delay=1)
    params = actor.init(jax.random.key(0))
    obs, s = jax.jit(world.reset)(jax.random.key(1))
    true = NOMINAL_MASS_KG / np.asarray(s.inner.sim.params.mass).reshape(-1)
    act, record, step = jax.jit(actor.__call__), jax.jit(actor.record), jax.jit(world.step)
    warm = actor.cold_start(N)
    for t in range(100):
        out = act(params, obs["drone"], world.mpc_state(s)["drone"], warm)
        warm = record(out.warm, out.mean)
        actions = {"drone": out.mean, "rover": jnp.zeros((N, 3))}
        obs, s, _, _, infos = step(jax.random.key(100 + t), s, actions)
        assert not np.any(np.asarray(infos["episode_done"]))  # the draws stay the episode's
    theta = 1.0 + np.asarray(warm["gain"]["dtheta"])
    assert np.max(np.abs(true - 1.0)) > 0.08  # the draws are far from the model
    np.testing.assert_array_less(np.abs(theta / true - 1.0), 0.03)


def test_the_filter_follows_its_one_step_error_and_stays_in_bounds(env):
    """One update moves theta by dt / tau of the error the prediction makes at theta; the
    estimate is clipped to its bounds, and an unknown acting command changes nothing."""
    actor = _actor(env, 0.1)
    ocp, f = actor.ocp, actor.adaptation
    x_prev = env.mpc_state(env.reset(jax.random.key(2))[1])["drone"]
    hover = jnp.broadcast_to(0.5 * (actor.action_low + actor.action_high), (N, 4))
    filt = {**f.init(N, 12, 4), "x_prev": x_prev, "u_act": hover, "known": jnp.ones(N, bool)}
    # The measured state of a drone whose gain is 1.2: one step moves theta by 0.2 dt / tau.
    truth = jax.vmap(lambda x, u: rk4_step(ocp, x, u))(
        jnp.concatenate([x_prev, jnp.full((N, 1), 1.2)], -1), hover
    )[:, :12]
    theta = f.update(ocp, filt, truth)
    np.testing.assert_allclose(np.asarray(theta), 1.0 + 0.2 * ocp.dt / 0.1, rtol=1e-3)
    far = f.update(ocp, {**filt, "dtheta": jnp.full((N,), 0.45)}, truth.at[:, 8].add(5.0))
    np.testing.assert_allclose(np.asarray(far), f.high)
    still = f.update(ocp, {**filt, "known": jnp.zeros(N, bool)}, truth)
    np.testing.assert_array_equal(np.asarray(still), 1.0)


def test_bad_settings_are_named(env):
    spec = env.specs["rover"]
    with pytest.raises(ValueError, match="thrust_adaptation_s"):
        _actor(env, -1.0)
    with pytest.raises(ValueError, match="no model gain"):
        make_mpc_actor(spec.obs_dim, "rover", spec.action_low, spec.action_high,
                       thrust_adaptation_s=0.5)  # fmt: skip
    with pytest.raises(ValueError, match="time constant"):
        GainAdaptation(0.0, 8)
    with pytest.raises(ValueError, match="bracket 1"):
        GainAdaptation(0.5, 8, low=1.1)
    mlp = ActorConfig(kind="mlp", mpc_thrust_adaptation_s=0.5)
    with pytest.raises(ValueError, match="an MLP has no model"):
        make_actor(mlp, env.specs["drone"])
