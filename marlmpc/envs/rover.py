"""Yahboom ROSMASTER X3 mecanum rover simulated in JAX (paper, landing section).

State: world position (x, y), heading theta and the four wheel speeds (FL, FR, BL, BR).
A command [vx, vy, omega_z] (body frame, m/s and rad/s) becomes target wheel speeds by the
mecanum inverse kinematics, each clipped to +-omega_max; every wheel follows its target
with a first-order lag of time constant tau; the body velocity is the forward kinematics
of the wheel speeds and moves the rover in the world:

    x' = vx cos(theta) - vy sin(theta),  y' = vx sin(theta) + vy cos(theta),  theta' = omega_z,
    w_i' = (w_target_i - w_i) / tau.

Integration: one call advances one control period ``dt`` in ``n_substeps`` equal substeps
(the env uses the drone's 500 Hz sim rate, ten substeps of a 50 Hz step). The command is
held over the period, so the wheel lag and the heading are integrated exactly (closed-form
exponential); the position uses the midpoint rule on each substep (local error O(h^3)).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from marlmpc.dynamics.mecanum import X3, MecanumParams, forward_kinematics, inverse_kinematics

Array = jax.Array


@struct.dataclass
class RoverState:
    """Rover state for a batch of worlds.

    Attributes:
        pos: (n_worlds, 2) world-frame position [x, y] in m.
        heading: (n_worlds,) heading theta in rad, wrapped to [-pi, pi).
        wheel_speeds: (n_worlds, 4) wheel speeds (FL, FR, BL, BR) in rad/s.
    """

    pos: Array
    heading: Array
    wheel_speeds: Array


def rover_init(pos: Array, heading: Array) -> RoverState:
    """A rover at rest: ``pos`` (n, 2) in m, ``heading`` (n,) in rad, wheels at 0 rad/s."""
    pos = jnp.asarray(pos)
    if pos.ndim != 2 or pos.shape[-1] != 2:
        raise ValueError(f"rover pos must have shape (n_worlds, 2), got {pos.shape}")
    heading = jnp.broadcast_to(jnp.asarray(heading, pos.dtype), pos.shape[:1])
    return RoverState(
        pos=pos, heading=wrap_angle(heading), wheel_speeds=jnp.zeros((pos.shape[0], 4), pos.dtype)
    )


def wrap_angle(angle: Array) -> Array:
    """Angle in rad wrapped to [-pi, pi)."""
    return (angle + jnp.pi) % (2.0 * jnp.pi) - jnp.pi


def body_velocity(state: RoverState, params: MecanumParams = X3) -> Array:
    """(n, 3) body-frame [vx, vy, omega_z] in m/s, m/s, rad/s from the wheel speeds."""
    return forward_kinematics(state.wheel_speeds, params)


def body_to_world(v_body_xy: Array, heading: Array) -> Array:
    """Rotate body-frame planar velocities (n, 2) into the world frame by ``heading`` (n,)."""
    c, s = jnp.cos(heading), jnp.sin(heading)
    vx, vy = v_body_xy[..., 0], v_body_xy[..., 1]
    return jnp.stack([vx * c - vy * s, vx * s + vy * c], axis=-1)


def world_velocity(state: RoverState, params: MecanumParams = X3) -> Array:
    """(n, 2) world-frame planar velocity [x', y'] in m/s."""
    return body_to_world(body_velocity(state, params)[..., :2], state.heading)


def rover_mpc_state(state: RoverState, params: MecanumParams = X3) -> Array:
    """(n, 6) state of the rover MPC model: [x, y, theta, vx, vy, omega_z] (body velocities)."""
    v = body_velocity(state, params)
    return jnp.concatenate([state.pos, state.heading[:, None], v], axis=-1)


def rover_step(
    state: RoverState,
    body_cmd: Array,
    dt: float,
    n_substeps: int = 10,
    params: MecanumParams = X3,
    wheel_gain: Array | None = None,
) -> RoverState:
    """Advance the rover by one control period ``dt`` (s) holding ``body_cmd`` (n, 3).

    ``body_cmd`` is the commanded body velocity [vx, vy, omega_z] in m/s, m/s, rad/s; the
    wheel targets are its inverse kinematics clipped to +-omega_max. ``wheel_gain`` (n, 4):
    each wheel settles at this multiple of its target (a wheel-speed error; None: exact).
    """
    if body_cmd.shape != (*state.pos.shape[:1], 3):
        raise ValueError(f"body_cmd must have shape (n_worlds, 3), got {body_cmd.shape}")
    if n_substeps < 1 or dt <= 0:
        raise ValueError(f"need dt > 0 and n_substeps >= 1, got dt={dt}, n_substeps={n_substeps}")
    target = inverse_kinematics(body_cmd.astype(state.wheel_speeds.dtype), params)
    if wheel_gain is not None:
        target = target * wheel_gain
    v_target = forward_kinematics(target, params)  # (n, 3) velocity the wheels settle at
    h = dt / n_substeps
    decay_full = jnp.exp(-h / params.tau)
    decay_half = jnp.exp(-0.5 * h / params.tau)

    def heading_after(v0: Array, theta0: Array, t: float, decay: Array) -> Array:
        # Exact integral of omega(t) = w_bar + (w0 - w_bar) exp(-t / tau).
        w0, w_bar = v0[:, 2], v_target[:, 2]
        return theta0 + w_bar * t + (w0 - w_bar) * params.tau * (1.0 - decay)

    def substep(_: int, carry: tuple[Array, Array, Array]) -> tuple[Array, Array, Array]:
        pos, theta, wheels = carry
        v0 = forward_kinematics(wheels, params)
        v_mid = v_target + (v0 - v_target) * decay_half
        theta_mid = heading_after(v0, theta, 0.5 * h, decay_half)
        pos = pos + h * body_to_world(v_mid[:, :2], theta_mid)
        theta = heading_after(v0, theta, h, decay_full)
        wheels = target + (wheels - target) * decay_full
        return pos, theta, wheels

    pos, theta, wheels = jax.lax.fori_loop(
        0, n_substeps, substep, (state.pos, state.heading, state.wheel_speeds)
    )
    return RoverState(pos=pos, heading=wrap_angle(theta), wheel_speeds=wheels)
