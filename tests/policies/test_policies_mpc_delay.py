"""Delay compensation of the MPC actor (``MPCActor.delay_steps``): off it is the published
actor; on, its MPC starts from the state at which its command will act."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from marlmpc.envs import make
from marlmpc.envs.landing.transfer import NONE, TransferLanding
from marlmpc.policies.mpc_actor import make_mpc_actor

N = 8


def _actor(env, delay):
    spec = env.specs["drone"]
    return make_mpc_actor(
        spec.obs_dim, "quadrotor_shared", spec.action_low, spec.action_high, delay_steps=delay
    )


@pytest.fixture(scope="module")
def env():
    return make("landing", n_worlds=N, level=1, episode_seconds=0.5)


def test_without_delay_it_is_the_published_actor(env):
    plain, off = _actor(env, 0), _actor(env, 0)
    on = _actor(env, 1)
    assert set(off.cold_start(N)) == {"u", "ok"}  # nothing more is carried
    params = plain.init(jax.random.key(0))
    obs = jax.random.normal(jax.random.key(1), (N, plain.obs_dim))
    x0 = env.mpc_state(env.reset(jax.random.key(2))[1])["drone"]
    a = off(params, obs, x0, off.cold_start(N))
    # With no command sent yet the compensating actor plans from the observed state too.
    b = on(params, obs, x0, on.cold_start(N))
    np.testing.assert_array_equal(np.asarray(a.mean), np.asarray(b.mean))
    assert off.record(a.warm, a.mean) is a.warm
    with pytest.raises(ValueError, match="delay_steps"):
        dataclasses.replace(off, delay_steps=-1)


def test_record_keeps_the_last_k_commands_in_physical_units(env):
    actor = _actor(env, 2)
    warm = actor.cold_start(N)
    lo, hi = actor.action_low, actor.action_high
    for value in (-1.0, 0.0, 3.0):  # 3 is clipped to 1, as the env does
        warm = actor.record(warm, jnp.full((N, 4), value))
    np.testing.assert_allclose(np.asarray(warm["sent"][0, 0]), 0.5 * (lo + hi), rtol=1e-6)
    np.testing.assert_allclose(np.asarray(warm["sent"][0, 1]), hi, rtol=1e-6)
    assert np.all(np.asarray(warm["n_sent"]) == 2)


def test_predicted_state_is_the_state_when_the_command_acts(env):
    """One 20 ms step of latency, smooth commands: the state the compensating actor plans
    from matches the true state one step later within the model's error, far closer than
    the observed state does."""
    world = TransferLanding(env, dataclasses.replace(NONE, latency_steps=1))
    actor = _actor(env, 1)
    obs, s = jax.jit(world.reset)(jax.random.key(1))
    step = jax.jit(world.step)
    predict = jax.jit(actor.predicted_state)
    warm = actor.cold_start(N)
    phase = jnp.arange(N)[:, None] * 0.7 + jnp.arange(4)
    amplitude = jnp.asarray([0.5, 0.5, 0.0, 0.0])
    err_pred, err_obs, last = [], [], None
    for t in range(16):
        x = np.asarray(world.mpc_state(s)["drone"])
        if last is not None:
            err_pred.append((last[0] - x) ** 2)
            err_obs.append((last[1] - x) ** 2)
        # the state the actor's MPC starts from for this step's command
        last = (np.asarray(predict(jnp.asarray(x), warm)), x)
        action = jnp.clip(
            amplitude * jnp.sin(0.3 * t + phase) + jnp.asarray([0, 0, 0, 0.05]), -1, 1
        )
        warm = actor.record(warm, action)
        rover = jnp.zeros((N, 3))
        obs, s, *_ = step(jax.random.key(100 + t), s, {"drone": action, "rover": rover})
    rms_pred = np.sqrt(np.mean(err_pred[1:], axis=(0, 1)))
    rms_obs = np.sqrt(np.mean(err_obs[1:], axis=(0, 1)))
    # [p (3), rpy (3), v (3), rpy rates (3)]: attitude and horizontal velocity follow the
    # model closely; vertical velocity and rates carry the motor lag the model lacks.
    for sl in (slice(3, 5), slice(6, 8)):
        assert np.all(rms_pred[sl] < 0.3 * rms_obs[sl]), (rms_pred, rms_obs)
    assert np.linalg.norm(rms_pred) < np.linalg.norm(rms_obs)
