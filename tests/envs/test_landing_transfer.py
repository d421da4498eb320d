"""The transfer trials' perturbed landing world (marlmpc.envs.landing.transfer)."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from marlmpc.envs import drone_world as dw
from marlmpc.envs import make
from marlmpc.envs.base import with_worlds
from marlmpc.envs.landing.estimator import EstimatorConfig, attitude_gain, position_gain
from marlmpc.envs.landing.transfer import NONE, TransferConfig, TransferLanding

N = 16


@pytest.fixture(scope="module")
def env():
    return make("landing", n_worlds=N, level=4, episode_seconds=0.5)  # 25-step episodes


_JIT: dict = {}


def _jitted(env, transfer=None):
    """(reset, step) compiled once per env / transfer config for the whole module."""
    if transfer not in _JIT:
        e = env if transfer is None else TransferLanding(env, transfer)
        _JIT[transfer] = (e, jax.jit(e.reset), jax.jit(e.step))
    return _JIT[transfer]


def _actions(env, key):
    kd, kr = jax.random.split(key)
    return {
        "drone": jax.random.uniform(kd, (N, 4), minval=-0.3, maxval=0.3),
        "rover": jax.random.uniform(kr, (N, 3), minval=-1.0, maxval=1.0),
    }


def _assert_close(a, b, atol=1e-5):
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-4, atol=atol)  # fusion


def _k(key):
    """The key the wrapper hands to the wrapped env (its first of three)."""
    return jax.random.split(key, 3)[0]


def _drive(env, transfer, steps, delay=0):
    """(wrapped obs/rewards, plain obs/rewards) with the same keys; the plain env gets the
    actions ``delay`` steps late (the hover command and spawn velocity before)."""
    key = jax.random.key(0)
    _, reset_w, step_w = _jitted(env, transfer)
    _, reset_p, step_p = _jitted(env)
    obs_w, sw = reset_w(key)
    obs_p, sp = reset_p(_k(key))
    held = [{"drone": env.drone_action(sp.drone_cmd), "rover": sp.rover_cmd / env.rover_high}]
    held *= delay
    got, want = [(obs_w, None)], [(obs_p, None)]
    for t in range(steps):
        k = jax.random.key(100 + t)
        act = _actions(env, jax.random.key(t))
        obs_w, sw, rw, _, iw = step_w(k, sw, act)
        held.append(act)
        obs_p, sp, rp, _, ip = step_p(_k(k), sp, held.pop(0))
        got.append((obs_w, rw, iw["episode_done"]))
        want.append((obs_p, rp, ip["episode_done"]))
    return got, want, sw


def test_without_perturbation_it_is_the_env(env):
    got, want, _ = _drive(env, NONE, 30)  # one reset inside
    assert bool(np.any(got[-1][2] | np.any([g[2] for g in got[1:]], 0)))
    _assert_close(got, want)


def test_latency_delays_every_command_by_one_control_step(env):
    got, want, _ = _drive(env, dataclasses.replace(NONE, latency_steps=1), 20, delay=1)
    for (ow, rw, _), (op, rp, _) in zip(got[1:], want[1:], strict=True):
        _assert_close((ow, rw), (op, rp), atol=1e-5)


def test_episode_draws_lie_in_their_ranges_and_are_redrawn_at_reset(env):
    t = TransferConfig(estimator=None)  # the raw measurements
    wrapped, reset, step = _jitted(env, t)
    obs, s = reset(jax.random.key(1))
    base = np.asarray(dw.mass(_jitted(env)[1](_k(jax.random.key(1)))[1].sim))
    mass = np.asarray(dw.mass(s.sim))[:, 0] / base[:, 0]
    assert np.all(np.abs(mass - 1) <= t.mass_error + 1e-6) and mass.std() > 0.03
    assert np.all(np.abs(np.asarray(s.thrust_gain) - 1) <= t.thrust_error + 1e-6)
    assert np.all(np.abs(np.asarray(s.wheel_gain) - 1) <= t.wheel_speed_error + 1e-6)
    # Observations carry motion-capture noise of the configured size; MPC states agree.
    true_pos = np.asarray(env.frame(s.inner).drone_pos)
    err = np.asarray(obs["drone"][:, 0:3]) - true_pos
    assert 0.6 * t.position_noise < err.std() < 1.4 * t.position_noise  # 48 draws
    seen = wrapped.observed_frame(s)
    pad = jnp.concatenate([seen.rover_pos, jnp.full((N, 1), env.cfg.pad_height)], -1)
    np.testing.assert_allclose(wrapped.mpc_state(s)["drone"][:, :3], seen.drone_pos - pad,
                               atol=1e-6)  # fmt: skip
    first = np.asarray(s.thrust_gain)
    ended = np.zeros(N, bool)
    for i in range(26):
        _, s, _, _, info = step(jax.random.key(i), s, _actions(env, jax.random.key(50 + i)))
        ended |= np.asarray(info["episode_done"])
    assert ended.all()
    assert np.all(np.asarray(s.thrust_gain) != first)  # every world drew again


def test_thrust_and_wheel_errors_change_the_motion(env):
    """Thrust errors move the drone, wheel errors the rover (one run with both)."""
    key = jax.random.key(2)
    act = _actions(env, jax.random.key(3))
    both = dataclasses.replace(NONE, thrust_error=0.05, wheel_speed_error=0.05)
    states = {}
    for name, t in [("none", NONE), ("both", both)]:
        _, reset, step = _jitted(env, t)
        _, s = reset(key)
        for i in range(5):
            _, s, *_ = step(jax.random.key(i), s, act)
        states[name] = s
    z = {k: np.asarray(dw.position(s.sim))[:, 0, 2] for k, s in states.items()}
    xy = {k: np.asarray(s.rover.pos) for k, s in states.items()}
    assert np.abs(z["both"] - z["none"]).max() > 1e-4
    assert np.abs(xy["both"] - xy["none"]).max() > 1e-4
    assert np.all(np.asarray(states["both"].thrust_gain) != 1.0)


def test_drawn_latency_delays_each_world_by_its_own_steps(env):
    """latency 0..2 per episode: the command each world's drone receives is the one sent
    ``latency`` steps before (the hover command before the first)."""
    t = dataclasses.replace(NONE, latency_steps=2, latency_min_steps=0)
    _, reset, step = _jitted(env, t)
    _, s = reset(jax.random.key(3))
    lat = np.asarray(s.latency)
    assert set(lat) <= {0, 1, 2} and len(set(lat)) > 1
    hover = np.asarray(s.inner.drone_cmd)
    sent = []
    for i in range(6):  # well inside the 25-step episodes
        act = _actions(env, jax.random.key(60 + i))
        sent.append(np.asarray(env.drone_command(act["drone"])))
        _, s, *_ = step(jax.random.key(i), s, act)
        for w in range(N):
            want = sent[i - lat[w]][w] if i >= lat[w] else hover[w]
            np.testing.assert_allclose(np.asarray(s.inner.drone_cmd[w]), want, rtol=1e-6)


def test_estimator_filters_the_motion_capture_noise(env):
    """Estimate against truth and against the raw measurement, on the same noise draws."""
    t = TransferConfig(mass_error=0.0, thrust_error=0.0, latency_steps=0, wheel_speed_error=0.0)
    wrapped, reset, step = _jitted(env, t)
    _, s = reset(jax.random.key(4))
    errs = {"pos": [], "raw_pos": [], "vel": [], "att": [], "raw_att": []}
    for i in range(20):
        act = _actions(env, jax.random.key(80 + i))
        act["drone"] = 0.3 * act["drone"]
        _, s, *_ = step(jax.random.key(i), s, act)
        if i < 5:  # the filter settles
            continue
        true, seen, raw = env.frame(s.inner), wrapped.observed_frame(s), wrapped.measured_frame(s)
        errs["pos"].append(seen.drone_pos - true.drone_pos)
        errs["raw_pos"].append(raw.drone_pos - true.drone_pos)
        errs["vel"].append(seen.drone_vel - true.drone_vel)
        errs["att"].append(seen.drone_rpy - true.drone_rpy)
        errs["raw_att"].append(raw.drone_rpy - true.drone_rpy)
    rms = {k: float(np.sqrt(np.mean(np.square(v)))) for k, v in errs.items()}
    assert rms["pos"] < rms["raw_pos"]
    assert rms["att"] < 0.5 * rms["raw_att"]
    assert rms["vel"] < 0.5 * t.velocity_noise  # better than the raw differentiated mocap
    # the MPC starts from the same estimate
    pad = jnp.concatenate([seen.rover_pos, jnp.full((N, 1), env.cfg.pad_height)], -1)
    np.testing.assert_allclose(
        wrapped.mpc_state(s)["drone"][:, :3], seen.drone_pos - pad, atol=1e-5
    )


def test_estimator_gains_and_settings():
    k = position_gain(EstimatorConfig())
    assert np.all(k > 0) and k[0] < 1
    # a noisier accelerometer: the filter trusts the position measurement more
    assert position_gain(EstimatorConfig(accel_noise=0.5))[0] > k[0]
    assert (
        0
        < attitude_gain(EstimatorConfig())
        < attitude_gain(EstimatorConfig(attitude_drift=0.01))
        < 1
    )
    with pytest.raises(ValueError, match="accel_noise"):
        EstimatorConfig(accel_noise=0.0)
    with pytest.raises(ValueError, match="latency_min_steps"):
        TransferConfig(latency_steps=1, latency_min_steps=2)


def test_training_in_the_perturbed_world_through_make(env):
    robust = make(
        "landing",
        n_worlds=4,
        level=4,
        transfer={"latency_steps": 2, "latency_min_steps": 0, "estimator": {"accel_noise": 0.1}},
    )
    assert isinstance(robust, TransferLanding)
    assert robust.transfer.estimator == EstimatorConfig(accel_noise=0.1)
    half = with_worlds(robust, 2)
    assert isinstance(half, TransferLanding) and half.n_worlds == 2
    assert half.transfer == robust.transfer
    with pytest.raises(KeyError, match="latency_step'"):
        make("landing", n_worlds=2, transfer={"latency_step": 1})
    with pytest.raises(KeyError, match="estimator"):
        make("landing", n_worlds=2, transfer={"estimator": {"gain": 1.0}})
