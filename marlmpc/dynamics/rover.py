"""The paper's MPC model of the X3 rover (eq. x3_mpc_dynamics).

State x (6,): [x, y (m, world), theta (rad), vx, vy (m/s, body), omega (rad/s)].
Control u (3,): [vx_cmd, vy_cmd (m/s), omega_cmd (rad/s)], followed with a first-order
lag of time constant tau. Wheel limits enter the MPC as the linear constraints
-omega_max <= D_wheel u <= omega_max (``marlmpc.dynamics.mecanum.wheel_matrix``).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from marlmpc.dynamics.mecanum import X3, MecanumParams

NX = 6
NU = 3
VELOCITY_LIMIT = 1.0
"""|vx_cmd|, |vy_cmd| bound in m/s (the rover's command interface)."""
YAW_RATE_LIMIT = 5.0
"""|omega_cmd| bound in rad/s."""


def action_bounds() -> tuple[np.ndarray, np.ndarray]:
    """Command bounds (low, high), each (3,): [vx, vy (m/s), omega (rad/s)]."""
    high = np.array([VELOCITY_LIMIT, VELOCITY_LIMIT, YAW_RATE_LIMIT])
    return -high, high


def rover_dynamics(params: MecanumParams = X3):
    """Continuous dynamics ``f(x (6,), u (3,)) -> xdot (6,)`` with lag tau = params.tau."""
    tau = params.tau

    def f(x: jnp.ndarray, u: jnp.ndarray) -> jnp.ndarray:
        theta, vx, vy, om = x[..., 2], x[..., 3], x[..., 4], x[..., 5]
        c, s = jnp.cos(theta), jnp.sin(theta)
        pos_dot = jnp.stack([vx * c - vy * s, vx * s + vy * c, om], axis=-1)
        vel_dot = (u - x[..., 3:6]) / tau
        return jnp.concatenate([pos_dot, vel_dot], axis=-1)

    return f
