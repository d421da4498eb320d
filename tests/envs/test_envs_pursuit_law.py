"""Pursuer guidance law (PN + line of sight), attitude conversion and retargeting."""

import jax.numpy as jnp
import numpy as np
import pytest
from rotations import rot_rpy

from marlmpc.envs.drone_world import quat_to_matrix
from marlmpc.envs.pursuit_evasion import pursuer_law as law
from marlmpc.envs.pursuit_evasion.config import PursuitEvasionConfig

G = law.PursuerGains(
    nav_constant=3.0, los_gain=2.0, los_speed=1.5, max_tilt=0.2, thrust_min=0.5, thrust_max=1.5
)
M = 0.0406
UP = jnp.array([0.0, 0.0, 1.0])


def test_published_gains_are_the_defaults():
    cfg = PursuitEvasionConfig()
    got = (cfg.pursuer_nav_constant, cfg.pursuer_los_gain, cfg.pursuer_los_speed)
    assert got == (5.0, 3.0, 0.75)
    assert (cfg.pursuer_max_tilt, cfg.pursuer_max_yaw, cfg.pursuer_thrust_range) == (
        0.2,
        0.1,
        (0.5, 1.5),
    )
    d = law.PursuerGains()
    assert (d.nav_constant, d.los_gain, d.los_speed, d.max_yaw) == (5.0, 3.0, 0.75, 0.1)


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


def test_attitude_of_hand_computed_accelerations():
    # Forward: body z = (sin t, 0, cos t), a pure pitch t = atan(1 / 9.81).
    cmd = law.acceleration_to_attitude(G, jnp.array([1.0, 0.0, 9.81]), M, UP)
    np.testing.assert_allclose(cmd[:3], [0.0, np.arctan2(1.0, 9.81), 0.0], atol=1e-6)
    # Towards +y: a negative roll (body z = (0, -sin r, cos r)), no pitch.
    cmd = law.acceleration_to_attitude(G, jnp.array([0.0, 1.0, 9.81]), M, UP)
    np.testing.assert_allclose(cmd[:3], [-np.arctan2(1.0, 9.81), 0.0, 0.0], atol=1e-6)
    # Both at once: with heading x_c = [1, 0, 0] the body y axis is z x x_c (normalized), so
    # roll = atan2(-b / |(b, c)|, c / |a|), pitch = asin(a c / (|a| |(b, c)|)), and a small
    # yaw atan2(-a b, b^2 + c^2) appears.
    a, b, c = 1.0, -0.5, 9.81
    n, bc = np.linalg.norm([a, b, c]), np.hypot(b, c)
    want = [np.arctan2(-b / bc, c / n), np.arcsin(a * c / (n * bc)), np.arctan2(-a * b, bc**2)]
    cmd = np.asarray(law.acceleration_to_attitude(G, jnp.array([a, b, c]), M, UP))
    np.testing.assert_allclose(cmd[:3], want, atol=1e-6)
    assert want[2] == pytest.approx(0.0051, abs=1e-4)
    # The angles rebuild the desired body z axis, and the body y axis lies in the world's
    # y-z plane (the body x axis as close to world x as the thrust direction allows).
    rot = rot_rpy(*cmd[:3])
    np.testing.assert_allclose(rot[:, 2], np.array([a, b, c]) / n, atol=1e-6)
    assert abs(rot[0, 1]) < 1e-6


def test_thrust_is_the_force_projected_on_the_current_body_z_axis():
    # Tilted 0.1 rad in pitch, asked to hover: thrust m g cos(0.1), not m g.
    body_z = jnp.array([np.sin(0.1), 0.0, np.cos(0.1)])
    cmd = law.acceleration_to_attitude(G, jnp.array([0.0, 0.0, 9.81]), M, body_z)
    assert float(cmd[3]) == pytest.approx(M * 9.81 * np.cos(0.1), rel=1e-6)
    np.testing.assert_allclose(cmd[:3], 0.0, atol=1e-7)  # the attitude ignores the current one
    # Level, asked to accelerate forward: only the vertical component, m 9.81 (not m |a|).
    cmd = law.acceleration_to_attitude(G, jnp.array([1.0, 0.0, 9.81]), M, UP)
    assert float(cmd[3]) == pytest.approx(M * 9.81, rel=1e-6)
    # Tilted towards the requested force: the full projection m (a . z).
    z = np.array([1.0, 0.0, 9.81]) / np.hypot(1.0, 9.81)
    cmd = law.acceleration_to_attitude(G, jnp.array([1.0, 0.0, 9.81]), M, jnp.asarray(z))
    assert float(cmd[3]) == pytest.approx(M * np.hypot(1.0, 9.81), rel=1e-6)
    # From a real quaternion (scalar last): 0.15 rad roll about x.
    q = jnp.array([np.sin(0.075), 0.0, 0.0, np.cos(0.075)])
    body_z = quat_to_matrix(q)[:, 2]
    cmd = law.acceleration_to_attitude(G, jnp.array([0.0, 0.5, 9.81]), M, body_z)
    want = M * (0.5 * -np.sin(0.15) + 9.81 * np.cos(0.15))
    assert float(cmd[3]) == pytest.approx(want, rel=1e-5)


def test_limits_clip_tilt_yaw_and_thrust():
    # A large diagonal request: roll and pitch at +-0.2, the yaw atan2(-100, 196) = -0.47
    # clipped to -0.1.
    a, b, c = 10.0, 10.0, 9.81
    cmd = law.acceleration_to_attitude(G, jnp.array([a, b, c]), M, UP)
    assert np.arctan2(-a * b, b**2 + c**2) < -0.4
    np.testing.assert_allclose(cmd[:3], [-0.2, 0.2, -0.1], atol=1e-6)
    gains = law.PursuerGains(max_yaw=0.3, max_tilt=1.5)
    cmd = law.acceleration_to_attitude(gains, jnp.array([a, b, c]), M, UP)
    assert float(cmd[2]) == pytest.approx(-0.3, abs=1e-6)
    # Thrust between 0.5 and 1.5 m g.
    cmd = law.acceleration_to_attitude(G, jnp.array([0.0, 0.0, 40.0]), M, UP)
    assert float(cmd[3]) == pytest.approx(1.5 * M * 9.81, rel=1e-6)
    cmd = law.acceleration_to_attitude(G, jnp.array([0.0, 0.0, 0.1]), M, UP)
    assert float(cmd[3]) == pytest.approx(0.5 * M * 9.81, rel=1e-6)
    # Body z perpendicular to the requested force: projection 0, clipped up to 0.5 m g.
    cmd = law.acceleration_to_attitude(G, jnp.array([0.0, 0.0, 9.81]), M, jnp.array([1.0, 0, 0]))
    assert float(cmd[3]) == pytest.approx(0.5 * M * 9.81, rel=1e-6)


def test_pursuer_commands_chain_guidance_and_attitude():
    z = jnp.zeros(3)
    target = jnp.array([2.0, 0.0, 0.0])
    cmd = law.pursuer_commands(G, z, z, target, z, M, UP)
    acc = law.guidance_acceleration(G, z, z, target, z)
    np.testing.assert_allclose(cmd, law.acceleration_to_attitude(G, acc, M, UP), atol=1e-7)
    # Pitch atan(3 / 9.81) = 0.297 rad, clipped to the 0.2 rad tilt limit; thrust m g.
    assert float(cmd[1]) == pytest.approx(0.2, rel=1e-6)
    assert float(cmd[3]) == pytest.approx(M * 9.81, rel=1e-6)


def test_retarget_to_nearest_live_evader():
    target = jnp.array([[0, 1], [1, 1], [0, 0]], jnp.int32)
    p_pos = jnp.array([[[0.0, 0, 0], [5.0, 0, 0]]] * 3)
    e_pos = jnp.array([[[1.0, 0, 0], [4.0, 0, 0]]] * 3)
    alive = jnp.array([[True, True], [True, False], [False, False]])
    new = law.nearest_live_target(target, p_pos, e_pos, alive)
    np.testing.assert_array_equal(new, [[0, 1], [0, 0], [0, 0]])
    alive = jnp.array([[False, True]] * 3)
    np.testing.assert_array_equal(law.nearest_live_target(target, p_pos, e_pos, alive)[0], [1, 1])
