"""Pursuer guidance law (PN + line of sight), attitude conversion and retargeting."""

import jax.numpy as jnp
import numpy as np
import pytest

from marlmpc.envs.pursuit_evasion import pursuer_law as law

G = law.PursuerGains(
    nav_constant=3.0, los_gain=2.0, los_speed=1.5, max_tilt=0.2, thrust_min=0.5, thrust_max=1.5
)


def test_hovering_target_ahead_gives_pure_line_of_sight_acceleration():
    z = jnp.zeros(3)
    acc = law.guidance_acceleration(G, z, z, jnp.array([2.0, 0.0, 0.0]), z)
    np.testing.assert_allclose(acc, [2.0 * 1.5, 0.0, 9.81], rtol=1e-6)
    # Already closing faster than V_min: no line-of-sight push, and no LOS rotation.
    acc = law.guidance_acceleration(G, z, jnp.array([2.0, 0, 0]), jnp.array([2.0, 0, 0]), z)
    np.testing.assert_allclose(acc, [0.0, 0.0, 9.81], atol=1e-6)


def test_proportional_navigation_term_on_a_crossing_target():
    # Target 2 m ahead on x moving +y at 1 m/s; pursuer at rest. Omega = r x v / |r|^2 =
    # (0, 0, 0.5); Omega x u = (0, 0.5, 0); PN = 3 * 1 * (0, 0.5, 0).
    z = jnp.zeros(3)
    acc = law.guidance_acceleration(G, z, z, jnp.array([2.0, 0, 0]), jnp.array([0.0, 1.0, 0]))
    np.testing.assert_allclose(acc, [3.0, 1.5, 9.81], rtol=1e-6)


def test_attitude_conversion_and_limits():
    m = 0.0406
    cmd = law.acceleration_to_attitude(G, jnp.array([1.0, 0.0, 9.81]), m)
    np.testing.assert_allclose(cmd[:3], [0.0, np.arctan2(1.0, 9.81), 0.0], atol=1e-6)
    assert float(cmd[3]) == pytest.approx(m * np.hypot(1.0, 9.81), rel=1e-6)
    # Acceleration towards +y needs negative roll (body z = [.., -sin roll, ..]).
    cmd = law.acceleration_to_attitude(G, jnp.array([0.0, 1.0, 9.81]), m)
    assert float(cmd[0]) == pytest.approx(-np.arcsin(1.0 / np.hypot(1.0, 9.81)), rel=1e-5)
    cmd = law.acceleration_to_attitude(G, jnp.array([20.0, -20.0, 40.0]), m)
    np.testing.assert_allclose(cmd[:2], [0.2, 0.2], atol=1e-6)
    assert float(cmd[3]) == pytest.approx(1.5 * m * 9.81, rel=1e-6)
    cmd = law.acceleration_to_attitude(G, jnp.array([0.0, 0.0, 0.1]), m)
    assert float(cmd[3]) == pytest.approx(0.5 * m * 9.81, rel=1e-6)


def test_retarget_to_nearest_live_evader():
    target = jnp.array([[0, 1], [1, 1], [0, 0]], jnp.int32)
    p_pos = jnp.array([[[0.0, 0, 0], [5.0, 0, 0]]] * 3)
    e_pos = jnp.array([[[1.0, 0, 0], [4.0, 0, 0]]] * 3)
    alive = jnp.array([[True, True], [True, False], [False, False]])
    new = law.nearest_live_target(target, p_pos, e_pos, alive)
    np.testing.assert_array_equal(new, [[0, 1], [0, 0], [0, 0]])
    alive = jnp.array([[False, True]] * 3)
    np.testing.assert_array_equal(law.nearest_live_target(target, p_pos, e_pos, alive)[0], [1, 1])
