"""crazyflow's fitted ``so_rpy`` quadrotor model in Euler-angle form, for the MPC.

State x (12,): [p (3, m, world), rpy (3, rad, XYZ Euler), v (3, m/s, world),
rpy rates (3, rad/s)]. Control u (4,): [roll cmd (rad), pitch cmd (rad), yaw cmd (rad),
collective thrust (N)]. The coefficients are read from the installed crazyflow
(``crazyflow/dynamics/so_rpy/params.toml``, drone ``cf2x_T350``) so that the MPC model
matches the simulator; only the mass is ours (the paper's nominal 40.6 g).

The action bounds below are shared with the environments, which map normalized actions in
[-1, 1] onto them (``low + (a + 1) / 2 * (high - low)``).
"""

from __future__ import annotations

from dataclasses import dataclass

import crazyflow  # noqa: F401  (must precede scipy users, see REFERENCE.md)
import jax.numpy as jnp
import numpy as np
from crazyflow.dynamics.core import load_params

DRONE = "cf2x_T350"
NOMINAL_MASS_KG = 0.0406
"""The paper's nominal evader/drone mass (crazyflow's own cf2x_T350 entry says 37.9 g)."""

ATTITUDE_LIMIT_RAD = np.pi / 6
"""|roll|, |pitch| command limit: 30 degrees, the usual Crazyflie attitude-mode limit."""
YAW_LIMIT_RAD = np.pi
"""|yaw| command limit: the full heading range."""
THRUST_MIN_FRAC = 0.25
"""Lowest collective thrust command as a multiple of the hover thrust m g."""
THRUST_MAX_FRAC = 1.75
"""Highest collective thrust command as a multiple of m g; at the nominal mass 1.75 m g =
0.70 N, just inside the four T350 motors' 4 x 0.18 N (see ``action_bounds``)."""

NX = 12
NU = 4


@dataclass(frozen=True)
class SoRpyParams:
    """so_rpy coefficients (float64 numpy, read from crazyflow) and the model mass.

    Attributes:
        mass: kg.
        gravity: |g| in m/s^2 (gravity points along -z).
        acc_coef: thrust offset in N.
        cmd_f_coef: thrust scaling, dimensionless.
        rpy_coef: (3,) angle stiffness in 1/s^2.
        rpy_rates_coef: (3,) rate damping in 1/s.
        cmd_rpy_coef: (3,) command gain in 1/s^2.
        thrust_min_total: lowest collective thrust the four motors produce, N.
        thrust_max_total: highest collective thrust the four motors produce, N.
    """

    mass: float
    gravity: float
    acc_coef: float
    cmd_f_coef: float
    rpy_coef: tuple[float, float, float]
    rpy_rates_coef: tuple[float, float, float]
    cmd_rpy_coef: tuple[float, float, float]
    thrust_min_total: float
    thrust_max_total: float


def so_rpy_params(mass: float = NOMINAL_MASS_KG, drone: str = DRONE) -> SoRpyParams:
    """Load crazyflow's so_rpy coefficients of ``drone`` and override the mass (kg)."""
    if not mass > 0.0:
        raise ValueError(f"mass must be positive (kg), got {mass!r}")
    p = load_params("so_rpy", drone)

    def vec3(name: str) -> tuple[float, float, float]:
        a = np.asarray(p[name], dtype=np.float64).reshape(3)
        return (float(a[0]), float(a[1]), float(a[2]))

    return SoRpyParams(
        mass=float(mass),
        gravity=float(-np.asarray(p["gravity_vec"], dtype=np.float64)[2]),
        acc_coef=float(p["acc_coef"]),
        cmd_f_coef=float(p["cmd_f_coef"]),
        rpy_coef=vec3("rpy_coef"),
        rpy_rates_coef=vec3("rpy_rates_coef"),
        cmd_rpy_coef=vec3("cmd_rpy_coef"),
        thrust_min_total=4.0 * float(p["thrust_min"]),
        thrust_max_total=4.0 * float(p["thrust_max"]),
    )


def hover_thrust(params: SoRpyParams) -> float:
    """Collective thrust command (N) that holds the model still: (m g - acc_coef) / cmd_f_coef."""
    return (params.mass * params.gravity - params.acc_coef) / params.cmd_f_coef


def action_bounds(mass: float = NOMINAL_MASS_KG) -> tuple[np.ndarray, np.ndarray]:
    """Physical command bounds (low, high), each (4,) float64: [roll, pitch, yaw (rad), thrust (N)].

    Thrust spans [THRUST_MIN_FRAC, THRUST_MAX_FRAC] x m g, clipped to what the four motors
    of crazyflow's cf2x_T350 can produce.
    """
    params = so_rpy_params(mass)
    weight = params.mass * params.gravity
    f_lo = max(THRUST_MIN_FRAC * weight, params.thrust_min_total)
    f_hi = min(THRUST_MAX_FRAC * weight, params.thrust_max_total)
    a, y = ATTITUDE_LIMIT_RAD, YAW_LIMIT_RAD
    return np.array([-a, -a, -y, f_lo]), np.array([a, a, y, f_hi])


def rotation_z_axis(rpy: jnp.ndarray) -> jnp.ndarray:
    """Third column of R = Rz(yaw) Ry(pitch) Rx(roll) (scipy 'xyz'), (..., 3) from (..., 3)."""
    cr, sr = jnp.cos(rpy[..., 0]), jnp.sin(rpy[..., 0])
    cp, sp = jnp.cos(rpy[..., 1]), jnp.sin(rpy[..., 1])
    cy, sy = jnp.cos(rpy[..., 2]), jnp.sin(rpy[..., 2])
    return jnp.stack([cy * sp * cr + sy * sr, sy * sp * cr - cy * sr, cp * cr], axis=-1)


def so_rpy_dynamics(params: SoRpyParams):
    """Continuous so_rpy dynamics ``f(x (12,), u (4,)) -> xdot (12,)`` for the given params.

    m v' = -m g e_z + (acc_coef + cmd_f_coef F) R e_z;
    rpy'' = rpy_coef * rpy + rpy_rates_coef * rpy' + cmd_rpy_coef * u_rpy (elementwise).
    """

    def f(x: jnp.ndarray, u: jnp.ndarray) -> jnp.ndarray:
        return _so_rpy(params, x, u, 1.0)

    return f


NX_ADAPTIVE = NX + 1


def so_rpy_adaptive_dynamics(params: SoRpyParams):
    """so_rpy with the thrust gain as a 13th state: ``f(x (13,), u (4,)) -> xdot (13,)``.

    x[12] = theta, dimensionless: the drone's true specific thrust over the model's, so that
    m v' = -m g e_z + theta (acc_coef + cmd_f_coef F) R e_z. A heavier drone (mass m / theta)
    or weaker rotors have theta < 1. theta is constant over the prediction (theta' = 0); an
    estimator outside the MPC sets it at x0.
    """

    def f(x: jnp.ndarray, u: jnp.ndarray) -> jnp.ndarray:
        theta = x[..., NX : NX + 1]
        return jnp.concatenate([_so_rpy(params, x[..., :NX], u, theta), 0.0 * theta], axis=-1)

    return f


def _so_rpy(params: SoRpyParams, x: jnp.ndarray, u: jnp.ndarray, theta) -> jnp.ndarray:
    """so_rpy xdot (..., 12) of x (..., 12), u (..., 4), with the thrust scaled by theta."""
    dt = x.dtype
    rpy, vel, rates = x[..., 3:6], x[..., 6:9], x[..., 9:12]
    thrust = theta * (params.acc_coef + params.cmd_f_coef * u[..., 3:4])
    gravity = jnp.asarray([0.0, 0.0, -params.gravity], dt)
    acc = thrust / params.mass * rotation_z_axis(rpy) + gravity
    k_a = jnp.asarray(params.rpy_coef, dt)
    k_r = jnp.asarray(params.rpy_rates_coef, dt)
    k_u = jnp.asarray(params.cmd_rpy_coef, dt)
    ang_acc = k_a * rpy + k_r * rates + k_u * u[..., 0:3]
    return jnp.concatenate([vel, rates, acc, ang_acc], axis=-1)
