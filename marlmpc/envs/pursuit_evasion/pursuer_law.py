"""The pursuers' fixed guidance law and its conversion to attitude commands.

Proportional navigation without target-acceleration feedback plus a line-of-sight
acceleration (the paper's pursuit law; no switch to pure pursuit). With r and v the target
position and velocity minus the pursuer's, u = r / |r| and Omega = r x v / |r|^2 (the LOS
rotation rate):

    a = N |v| (Omega x u) + max(0, K_v (V_min - v_p . u)) u + g e_z

The first term turns the pursuer's velocity with the rotating line of sight, the second
keeps its speed along the line of sight at least ``V_min`` (so it closes in on a slow or
hovering target, where PN alone gives no acceleration), the third cancels gravity. As in
the authors' published runs, the force F = m a (nominal m) is flown as an attitude command:
the desired body z axis along F, the body x axis as close to world x as that allows
(heading 0), converted to roll, pitch, yaw (scipy 'xyz') and clipped to +-``max_tilt`` and
+-``max_yaw``; the thrust is F projected on the pursuer's *current* body z axis, clipped to
[thrust_min, thrust_max] x m g.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp

from marlmpc.envs.drone_world import matrix_to_rpy

Array = jax.Array


@dataclass(frozen=True)
class PursuerGains:
    """Gains and limits of the pursuit law (floats fixed when the env is built).

    Attributes:
        nav_constant: N, the proportional-navigation gain (dimensionless).
        los_gain: K_v, line-of-sight speed gain in 1/s.
        los_speed: V_min, desired closing speed along the line of sight in m/s.
        max_tilt: roll/pitch command limit in rad.
        max_yaw: yaw command limit in rad.
        thrust_min: lowest thrust command as a multiple of m g.
        thrust_max: highest thrust command as a multiple of m g.
    """

    nav_constant: float = 5.0
    los_gain: float = 3.0
    los_speed: float = 0.75
    max_tilt: float = 0.2
    max_yaw: float = 0.1
    thrust_min: float = 0.5
    thrust_max: float = 1.5


def guidance_acceleration(
    gains: PursuerGains,
    pursuer_pos: Array,
    pursuer_vel: Array,
    target_pos: Array,
    target_vel: Array,
    gravity: float = 9.81,
) -> Array:
    """Commanded acceleration (..., 3) in m/s^2 (gravity compensation included).

    All inputs (..., 3), world frame, m and m/s.
    """
    r = target_pos - pursuer_pos
    v = target_vel - pursuer_vel
    dist2 = jnp.maximum(jnp.sum(r * r, axis=-1, keepdims=True), 1e-6)
    u = r / jnp.sqrt(dist2)
    omega = jnp.cross(r, v) / dist2
    speed = jnp.linalg.norm(v, axis=-1, keepdims=True)
    pn = gains.nav_constant * speed * jnp.cross(omega, u)
    closing = jnp.sum(pursuer_vel * u, axis=-1, keepdims=True)
    los = jnp.maximum(0.0, gains.los_gain * (gains.los_speed - closing)) * u
    return pn + los + jnp.asarray([0.0, 0.0, gravity], r.dtype)


def acceleration_to_attitude(
    gains: PursuerGains,
    acc: Array,
    mass: Array | float,
    body_z: Array,
    gravity: float = 9.81,
) -> Array:
    """Attitude command (..., 4) [roll, pitch, yaw (rad), thrust (N)] flying ``acc``.

    Args:
        acc: (..., 3) desired acceleration including gravity compensation, m/s^2.
        mass: kg, broadcastable to acc[..., 0] (the pursuer's nominal mass).
        body_z: (..., 3) the pursuer's current body z axis in the world frame.
    """
    force = jnp.asarray(mass)[..., None] * acc
    z = force / jnp.maximum(jnp.linalg.norm(force, axis=-1, keepdims=True), 1e-9)
    x_c = jnp.broadcast_to(jnp.asarray([1.0, 0.0, 0.0], acc.dtype), z.shape)
    y = jnp.cross(z, x_c)
    y = y / jnp.maximum(jnp.linalg.norm(y, axis=-1, keepdims=True), 1e-9)
    x = jnp.cross(y, z)
    rot = jnp.stack([x, y, z], axis=-1)  # columns: body axes in the world frame
    roll, pitch, yaw = jnp.moveaxis(matrix_to_rpy(rot), -1, 0)
    weight = jnp.asarray(mass) * gravity
    thrust = jnp.clip(
        jnp.sum(force * body_z, axis=-1), gains.thrust_min * weight, gains.thrust_max * weight
    )
    lim, ylim = gains.max_tilt, gains.max_yaw
    return jnp.stack(
        [
            jnp.clip(roll, -lim, lim),
            jnp.clip(pitch, -lim, lim),
            jnp.clip(yaw, -ylim, ylim),
            thrust,
        ],
        axis=-1,
    )


def pursuer_commands(
    gains: PursuerGains,
    pursuer_pos: Array,
    pursuer_vel: Array,
    target_pos: Array,
    target_vel: Array,
    mass: Array | float,
    body_z: Array,
    gravity: float = 9.81,
) -> Array:
    """Attitude commands (..., 4) of pursuers chasing their targets (inputs (..., 3);
    ``body_z`` the pursuers' current body z axes)."""
    acc = guidance_acceleration(gains, pursuer_pos, pursuer_vel, target_pos, target_vel, gravity)
    return acceleration_to_attitude(gains, acc, mass, body_z, gravity)


def nearest_live_target(
    target: Array, pursuer_pos: Array, evader_pos: Array, evader_alive: Array
) -> Array:
    """Retarget pursuers whose target evader died to the nearest live evader.

    Args:
        target: (N, P) int, current target evader of each pursuer.
        pursuer_pos: (N, P, 3); evader_pos: (N, E, 3); evader_alive: (N, E) bool.

    Returns:
        (N, P) int targets; unchanged where the target lives or no evader is alive.
    """
    dist = jnp.linalg.norm(pursuer_pos[:, :, None, :] - evader_pos[:, None, :, :], axis=-1)
    dist = jnp.where(evader_alive[:, None, :], dist, jnp.inf)
    nearest = jnp.argmin(dist, axis=-1).astype(target.dtype)
    target_alive = jnp.take_along_axis(evader_alive, target, axis=1)
    any_alive = evader_alive.any(axis=1, keepdims=True)
    return jnp.where(~target_alive & any_alive, nearest, target)
