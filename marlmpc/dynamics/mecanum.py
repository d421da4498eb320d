"""Mecanum-wheel kinematics of the Yahboom ROSMASTER X3 rover (paper, landing section).

Wheel order is (FL, FR, BL, BR). Body velocities are [vx (forward, m/s), vy (lateral,
m/s), omega_z (yaw rate, rad/s)]; wheel speeds are in rad/s.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np


@dataclass(frozen=True)
class MecanumParams:
    """X3 parameters from its URDF and ROS 2 controller configuration.

    Attributes:
        wheel_radius: r_w in m.
        half_wheelbase: l in m.
        half_track: d in m.
        tau: first-order wheel/velocity time constant in s.
        omega_max: wheel speed limit in rad/s.
    """

    wheel_radius: float = 0.0325
    half_wheelbase: float = 0.08
    half_track: float = 0.0845
    tau: float = 0.1
    omega_max: float = 34.9

    @property
    def K(self) -> float:  # noqa: N802 - the paper's symbol
        """Combined kinematic parameter K = l + d in m (45 degree rollers)."""
        return self.half_wheelbase + self.half_track


X3 = MecanumParams()


def wheel_matrix(params: MecanumParams = X3) -> np.ndarray:
    """D_wheel, (4, 3): wheel speeds [rad/s] = D_wheel @ [vx, vy, omega_z] (inverse kinematics)."""
    k = params.K
    rows = [[1.0, -1.0, -k], [1.0, 1.0, k], [1.0, 1.0, -k], [1.0, -1.0, k]]
    return np.asarray(rows) / params.wheel_radius


def forward_matrix(params: MecanumParams = X3) -> np.ndarray:
    """(3, 4) left inverse of ``wheel_matrix``: body velocity from the four wheel speeds."""
    return np.linalg.pinv(wheel_matrix(params))


def inverse_kinematics(body_vel: jnp.ndarray, params: MecanumParams = X3) -> jnp.ndarray:
    """Target wheel speeds (..., 4) in rad/s, each clipped to +-omega_max, from (..., 3)."""
    omega = body_vel @ jnp.asarray(wheel_matrix(params).T, dtype=body_vel.dtype)
    return jnp.clip(omega, -params.omega_max, params.omega_max)


def forward_kinematics(wheel_speeds: jnp.ndarray, params: MecanumParams = X3) -> jnp.ndarray:
    """Body velocity (..., 3) [vx, vy, omega_z] from wheel speeds (..., 4) in rad/s."""
    m = jnp.asarray(forward_matrix(params).T, dtype=wheel_speeds.dtype)
    return wheel_speeds @ m
