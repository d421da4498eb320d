"""The X3 rover simulator: kinematics round trip, wheel saturation, lag and heading."""

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from marlmpc.dynamics.mecanum import X3, forward_kinematics, inverse_kinematics
from marlmpc.envs.rover import (
    body_velocity,
    rover_init,
    rover_mpc_state,
    rover_step,
    world_velocity,
)


@partial(jax.jit, static_argnames=("steps", "dt"))
def _drive(state, cmd, steps: int, dt: float = 0.02):
    """Hold ``cmd`` for ``steps`` control periods; returns the final state and positions."""

    def body(s, _):
        s = rover_step(s, cmd, dt)
        return s, s.pos

    return jax.lax.scan(body, state, None, length=steps)


def _at_rest(n: int = 1, heading: float = 0.0):
    return rover_init(jnp.zeros((n, 2)), jnp.full((n,), heading))


def test_ik_then_fk_returns_command_when_no_wheel_saturates():
    rng = np.random.default_rng(0)
    cmd = rng.uniform([-1.0, -1.0, -5.0], [1.0, 1.0, 5.0], size=(256, 3)).astype(np.float32)
    raw = cmd @ np.asarray([[1, -1, -X3.K], [1, 1, X3.K], [1, 1, -X3.K], [1, -1, X3.K]]).T
    cmd = cmd[np.max(np.abs(raw), axis=1) / X3.wheel_radius < X3.omega_max - 0.1]
    assert len(cmd) > 50
    wheels = inverse_kinematics(jnp.asarray(cmd))
    np.testing.assert_allclose(forward_kinematics(wheels), cmd, atol=1e-5)


def test_saturation_clips_each_wheel():
    # vx = 1 m/s alone is 30.8 rad/s a wheel; adding omega pushes FR/BR past 34.9.
    cmd = jnp.asarray([[1.0, 0.0, 5.0]])
    raw = (1.0 + np.array([-1, 1, -1, 1]) * X3.K * 5.0) / X3.wheel_radius
    wheels = np.asarray(inverse_kinematics(cmd))[0]
    np.testing.assert_allclose(wheels, np.clip(raw, -X3.omega_max, X3.omega_max), rtol=1e-6)
    assert wheels[1] == pytest.approx(X3.omega_max) and wheels[0] < X3.omega_max


def test_step_command_reaches_63_percent_in_tau():
    state = _at_rest()
    cmd = jnp.asarray([[0.5, 0.0, 0.0]])
    dt = 0.02
    state, _ = _drive(state, cmd, round(X3.tau / dt), dt)
    vx = float(body_velocity(state)[0, 0])
    assert vx == pytest.approx(0.5 * (1.0 - np.exp(-1.0)), rel=1e-4)


def test_heading_integrates_the_lagged_yaw_rate():
    state = _at_rest(heading=0.3)
    w, dt, steps = 2.0, 0.02, 40
    state, _ = _drive(state, jnp.asarray([[0.0, 0.0, w]]), steps, dt)
    t = steps * dt
    expected = 0.3 + w * (t - X3.tau * (1.0 - np.exp(-t / X3.tau)))
    assert float(state.heading[0]) == pytest.approx(expected, abs=1e-4)


def test_straight_drive_follows_heading_and_wraps():
    theta0 = np.pi / 3
    state = _at_rest(heading=theta0)
    v, dt, steps = 0.4, 0.02, 100
    state, _ = _drive(state, jnp.asarray([[v, 0.0, 0.0]]), steps, dt)
    t = steps * dt
    dist = v * (t - X3.tau * (1.0 - np.exp(-t / X3.tau)))
    np.testing.assert_allclose(
        state.pos[0], [dist * np.cos(theta0), dist * np.sin(theta0)], atol=1e-4
    )
    np.testing.assert_allclose(world_velocity(state)[0], v * np.array([0.5, np.sqrt(3) / 2]), 1e-3)
    spun = rover_init(jnp.zeros((1, 2)), jnp.asarray([3.1]))
    spun, _ = _drive(spun, jnp.asarray([[0.0, 0.0, 5.0]]), 10)
    assert -np.pi <= float(spun.heading[0]) < 0.0  # passed +pi, wrapped


def test_circle_radius_matches_v_over_omega():
    state = _at_rest(n=1)
    v, w = 0.5, 1.0
    state, xs = _drive(state, jnp.asarray([[v, 0.0, w]]), 700)  # 14 s, two laps
    pts = np.asarray(xs[200:, 0], dtype=np.float64)  # after the lag has settled
    # Least-squares circle: x^2 + y^2 = 2 a x + 2 b y + c.
    design = np.column_stack([2 * pts, np.ones(len(pts))])
    a, b, _ = np.linalg.lstsq(design, (pts**2).sum(axis=1), rcond=None)[0]
    centre = np.array([a, b])
    radii = np.linalg.norm(pts - centre, axis=1)
    np.testing.assert_allclose(radii, v / w, rtol=5e-3)
    mpc = np.asarray(rover_mpc_state(state))[0]
    np.testing.assert_allclose(mpc[3:], [v, 0.0, w], atol=1e-5)


def test_bad_shapes_raise_clear_errors():
    with pytest.raises(ValueError, match="body_cmd"):
        rover_step(_at_rest(n=2), jnp.zeros((3, 3)), 0.02)
    with pytest.raises(ValueError, match="pos"):
        rover_init(jnp.zeros((2, 3)), jnp.zeros(2))
    with pytest.raises(ValueError, match="dt"):
        rover_step(_at_rest(), jnp.zeros((1, 3)), 0.0)
