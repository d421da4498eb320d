"""The drone's state estimator of the transfer world: what the actors see instead of raw
motion capture, as a Crazyflie flying on motion capture sees its onboard filter's estimate
(it fuses the motion-capture pose with its IMU).

Measurements, each control step (20 ms): the motion-capture position (noise std
``position_noise``, m) and attitude (a random rotation of ``attitude_noise`` rad per axis),
the accelerometer's mean acceleration over the step (world frame, gravity removed, noise
std ``accel_noise``, m/s^2) and the gyroscope's body rates (exact: the transfer world has no
gyro noise). Velocities are not measured; the estimator infers them.

- **Position and velocity**: per world axis a steady-state Kalman filter on [p, v] with
  the measured acceleration as its input (p += v dt + a dt^2 / 2, v += a dt; process noise
  from the accelerometer's noise) and the position as its measurement. The gain is the
  stationary solution of the discrete Riccati recursion, computed once (numpy) when the env
  is built. The filter starts at the first measurement at rest (the drone spawns at rest).
- **Attitude**: a complementary filter on SO(3): the estimate is propagated with the gyro's
  body rates (mean of the two samples of the step) and pulled toward the measured attitude
  by the fraction ``attitude_gain`` of the error rotation, the stationary Kalman gain of a
  random-walk attitude error of std ``attitude_drift`` rad per step measured with std
  ``attitude_noise``.

The rover's position, heading and odometry velocities are used as measured. The filter
assumes the transfer world's noise levels (``EstimatorConfig`` defaults equal
``TransferConfig()``'s); ``studies/estimator_tuning.py`` measures its errors on recorded
landings.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct
from jax.scipy.spatial.transform import Rotation

Array = jax.Array


@dataclass(frozen=True)
class EstimatorConfig:
    """Settings of the drone's state estimator (the noise levels it assumes).

    Attributes:
        position_noise: std of the measured position, m.
        accel_noise: std of the measured mean acceleration over a step, m/s^2.
        attitude_noise: std of the measured attitude, rad per axis.
        attitude_drift: std of the attitude propagation error per step, rad.
        dt: filter step, s (the control period).
    """

    position_noise: float = 0.001
    accel_noise: float = 0.05
    attitude_noise: float = 0.01
    attitude_drift: float = 0.001
    dt: float = 0.02

    def __post_init__(self):
        for name in ("position_noise", "accel_noise", "attitude_noise", "attitude_drift", "dt"):
            value = getattr(self, name)
            if not value > 0:
                raise ValueError(f"EstimatorConfig.{name} must be positive, got {value}")


def transition(dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(F (2, 2), G (2,)) of [p, v] driven by the acceleration over ``dt`` s."""
    return np.array([[1.0, dt], [0.0, 1.0]]), np.array([0.5 * dt * dt, dt])


def position_gain(cfg: EstimatorConfig, iterations: int = 10000) -> np.ndarray:
    """(2,) stationary Kalman gain of the [p, v] filter measuring p."""
    F, G = transition(cfg.dt)
    Q = cfg.accel_noise**2 * np.outer(G, G)
    H = np.array([[1.0, 0.0]])
    R = np.array([[cfg.position_noise**2]])
    P, K = np.eye(2) * cfg.position_noise**2, np.zeros((2, 1))
    for _ in range(iterations):
        Pp = F @ P @ F.T + Q
        K_new = Pp @ H.T @ np.linalg.inv(H @ Pp @ H.T + R)
        P = (np.eye(2) - K_new @ H) @ Pp
        done = np.max(np.abs(K_new - K)) < 1e-15
        K = K_new
        if done:
            break
    return K[:, 0]


def attitude_gain(cfg: EstimatorConfig) -> float:
    """Stationary Kalman gain of a random-walk attitude error (per axis, scalar)."""
    w2, r2 = cfg.attitude_drift**2, cfg.attitude_noise**2
    # The stationary predicted variance P solves P = P r2 / (P + r2) + w2.
    p = 0.5 * (w2 + np.sqrt(w2 * w2 + 4.0 * w2 * r2))
    return float(p / (p + r2))


@struct.dataclass
class Estimate:
    """The estimator's state (n worlds): ``kin`` (n, 3, 2) [p, v] per world axis (rows x,
    y, z), ``rot`` (n, 3, 3) body->world attitude, ``rates`` (n, 3) last gyro sample."""

    kin: Array
    rot: Array
    rates: Array


class DroneEstimator:
    """The filter of the module docstring for n worlds of one drone."""

    def __init__(self, cfg: EstimatorConfig = EstimatorConfig()):
        self.cfg = cfg
        F, G = transition(cfg.dt)
        self.F = jnp.asarray(F, jnp.float32)
        self.G = jnp.asarray(G, jnp.float32)
        self.K = jnp.asarray(position_gain(cfg), jnp.float32)
        self.alpha = attitude_gain(cfg)

    def start(self, pos: Array, rot: Array, rates: Array) -> Estimate:
        """Estimate of fresh episodes from the first measurement: positions (n, 3),
        attitudes (n, 3, 3), gyro rates (n, 3); at rest."""
        kin = jnp.zeros(pos.shape + (2,), jnp.float32).at[..., 0].set(pos)
        return Estimate(kin=kin, rot=rot.astype(jnp.float32), rates=rates.astype(jnp.float32))

    def update(self, est: Estimate, pos: Array, acc: Array, rot: Array, rates: Array) -> Estimate:
        """One step: predict over ``dt`` with the measured mean acceleration ``acc`` (n, 3)
        and correct with the new measurement (other shapes as ``start``)."""
        pred = jnp.einsum("ij,naj->nai", self.F, est.kin) + acc[..., None] * self.G
        kin = pred + self.K * (pos - pred[..., 0])[..., None]
        omega = 0.5 * (est.rates + rates) * self.cfg.dt
        r_pred = est.rot @ Rotation.from_rotvec(omega).as_matrix()
        err = Rotation.from_matrix(jnp.swapaxes(r_pred, -1, -2) @ rot).as_rotvec()
        r_new = r_pred @ Rotation.from_rotvec(self.alpha * err).as_matrix()
        return Estimate(kin=kin, rot=r_new.astype(jnp.float32), rates=rates.astype(jnp.float32))

    @staticmethod
    def position(est: Estimate) -> Array:
        """(n, 3) estimated position, m."""
        return est.kin[..., 0]

    @staticmethod
    def velocity(est: Estimate) -> Array:
        """(n, 3) estimated world velocity, m/s."""
        return est.kin[..., 1]
