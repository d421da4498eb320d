"""Pure-function plumbing around crazyflow for ``n_worlds`` x ``n_drones`` Crazyflies.

A :class:`DroneWorld` is built once (it holds only settings and crazyflow's composed step
pipeline); everything that changes lives in crazyflow's ``SimData`` pytree, which every
function here takes and returns. All functions are jittable, scannable and vmappable.

Physics: crazyflow ``first_principles`` at ``sim_freq`` (500 Hz) with the Mellinger attitude
controller at ``attitude_freq`` (500 Hz); one call of :meth:`DroneWorld.step` applies one
attitude command per drone and runs ``sim_freq // control_freq`` substeps in a ``lax.scan``.

Shapes (N = n_worlds, M = n_drones), units SI, world frame z up:

- ``pos``, ``vel``: (N, M, 3) m, m/s.  ``quat``: (N, M, 4) scalar-last [x, y, z, w].
- ``body_rates``: (N, M, 3) rad/s, body frame.  ``rotation_matrix``: (N, M, 3, 3) body->world.
- ``euler_rpy``: (N, M, 3) rad, scipy "xyz" convention R = Rz(yaw) Ry(pitch) Rx(roll).
- ``mpc_state``: (N, M, 12) [p, rpy, v, rpy rates] as in ``marlmpc.dynamics.quadrotor``.
- ``mass``: (N, M) kg.  ``inertia``: (N, M, 3) diagonal of J in kg m^2.
- ``force`` / ``torque`` disturbances: (N, M, 3) N and N m, world frame; they persist
  across steps until changed (crazyflow keeps them in ``data.states``).
- attitude command ``cmd``: (N, M, 4) [roll (rad), pitch (rad), yaw (rad), thrust (N)].

Typical use::

    world = DroneWorld(n_worlds=128, n_drones=4)
    data = world.init_data()
    data = world.reset(data, mask, pos, mass, inertia)   # rotors at hover rpm
    data = world.step(data, cmd)                          # one 50 Hz control step
    x = mpc_state(data)                                   # (N, M, 12)
"""

from __future__ import annotations

from typing import Any

import crazyflow  # noqa: F401  (must be imported before anything that imports scipy)
import jax
import jax.numpy as jnp
import numpy as np
from crazyflow.control import Control
from crazyflow.control.transform import motor_force2rotor_vel
from crazyflow.dynamics import load_params
from crazyflow.sim import Sim
from crazyflow.sim.data import SimData
from crazyflow.sim.sim import reset as crazyflow_reset

from marlmpc.dynamics.quadrotor import DRONE, NOMINAL_MASS_KG

Array = jax.Array

COLLISION_RADIUS = 0.0725
"""Radius (m) of the cf2x collision sphere in crazyflow's drone model. A drone whose centre
is lower than this counts as touching the ground (MJX already reports contact at z = 0)."""

GRAVITY = 9.81
"""|g| in m/s^2, as in crazyflow's parameter files."""


class DroneWorld:
    """Settings and crazyflow pipeline of N worlds with M Crazyflies each (see module doc).

    Args:
        n_worlds: number of parallel worlds N.
        n_drones: drones per world M.
        drone: crazyflow drone model name.
        sim_freq: physics frequency in Hz (first_principles integration).
        control_freq: frequency of :meth:`step` in Hz; ``sim_freq`` must be a multiple.
        attitude_freq: Mellinger attitude-controller frequency in Hz.
        nominal_mass: mass (kg) written into ``init_data``; crazyflow's own cf2x_T350 entry
            says 37.9 g, the paper flies 40.6 g.
    """

    def __init__(
        self,
        n_worlds: int,
        n_drones: int,
        drone: str = DRONE,
        sim_freq: int = 500,
        control_freq: int = 50,
        attitude_freq: int = 500,
        nominal_mass: float = NOMINAL_MASS_KG,
    ):
        if n_worlds < 1 or n_drones < 1:
            raise ValueError(f"need n_worlds >= 1 and n_drones >= 1, got {n_worlds}, {n_drones}")
        if sim_freq % control_freq != 0:
            raise ValueError(f"sim_freq {sim_freq} Hz is not a multiple of {control_freq} Hz")
        if sim_freq % attitude_freq != 0 or attitude_freq < control_freq:
            raise ValueError(
                f"attitude_freq {attitude_freq} Hz must divide sim_freq {sim_freq} Hz and be at"
                f" least control_freq {control_freq} Hz"
            )
        if not nominal_mass > 0:
            raise ValueError(f"nominal_mass must be positive (kg), got {nominal_mass!r}")
        self.n_worlds, self.n_drones = n_worlds, n_drones
        self.sim_freq, self.control_freq = sim_freq, control_freq
        self.n_substeps = sim_freq // control_freq
        self.dt = 1.0 / control_freq
        self.drone = drone
        self.nominal_mass = float(nominal_mass)
        sim = Sim(
            n_worlds=n_worlds,
            n_drones=n_drones,
            drone=drone,
            dynamics="first_principles",
            control=Control.attitude,
            freq=sim_freq,
            attitude_freq=attitude_freq,
            force_torque_freq=sim_freq,
        )
        self._pipeline = tuple(sim.step_pipeline.values())
        params = load_params("first_principles", drone)
        self._rpm2thrust = np.asarray(params["rpm2thrust"], dtype=np.float64)
        self.nominal_inertia = np.diag(np.asarray(params["J"], dtype=np.float64)).copy()
        # Batched parameters (N, M, ...) so that per-world/per-drone values broadcast in the
        # dynamics, and masked resets (which restore world-batched leaves) keep their shape.
        self._template = self._with_params(
            sim.data,
            jnp.full((n_worlds, n_drones), self.nominal_mass, jnp.float32),
            jnp.broadcast_to(
                jnp.asarray(self.nominal_inertia, jnp.float32), (n_worlds, n_drones, 3)
            ),
        )

    # ------------------------------------------------------------------ data lifecycle
    def init_data(self) -> SimData:
        """Fresh SimData: nominal mass and inertia, drones on crazyflow's grid at rest."""
        return jax.tree.map(lambda x: x, self._template)

    def hover_rotor_vel(self, mass: Array) -> Array:
        """Rotor speed (RPM) at which four rotors carry ``mass`` (kg), same shape as ``mass``."""
        thrust = jnp.asarray(mass) * GRAVITY / 4.0
        return motor_force2rotor_vel(thrust, jnp.asarray(self._rpm2thrust, jnp.float32))

    def reset(
        self,
        data: SimData,
        mask: Array,
        pos: Array,
        mass: Array | None = None,
        inertia: Array | None = None,
        vel: Array | None = None,
    ) -> SimData:
        """Reset the worlds where ``mask`` (N,) is true; others are returned unchanged.

        Reset worlds start level (identity attitude), at rest unless ``vel`` is given, with zero
        disturbances, fresh controller memory, and every rotor at the hover rpm of its drone's
        mass (otherwise first_principles rotors start at 0 rpm and the drone drops).

        Args:
            data: current SimData.
            mask: (N,) bool, worlds to reset.
            pos: (N, M, 3) start positions (m); rows of unmasked worlds are ignored.
            mass: (N, M) kg; ``None`` keeps the nominal mass.
            inertia: (N, M, 3) diagonal inertia (kg m^2); ``None`` keeps the nominal one.
            vel: (N, M, 3) start velocities (m/s); ``None`` means at rest.
        """
        n, m = self.n_worlds, self.n_drones
        check_shape("mask", mask, (n,))
        check_shape("pos", pos, (n, m, 3))
        mass = jnp.full((n, m), self.nominal_mass) if mass is None else mass
        inertia = (
            jnp.broadcast_to(jnp.asarray(self.nominal_inertia), (n, m, 3))
            if inertia is None
            else inertia
        )
        check_shape("mass", mass, (n, m))
        check_shape("inertia", inertia, (n, m, 3))
        fresh = crazyflow_reset(data, self._template, mask)
        fresh = self._with_params(fresh, mass, inertia)
        rotor = jnp.broadcast_to(self.hover_rotor_vel(fresh.params.mass), (n, m, 4))
        states = fresh.states.replace(
            pos=jnp.asarray(pos, jnp.float32),
            vel=jnp.zeros((n, m, 3), jnp.float32) if vel is None else jnp.asarray(vel, jnp.float32),
            rotor_vel=rotor.astype(jnp.float32),
        )
        fresh = fresh.replace(states=states)
        return select_worlds(mask, fresh, data)

    def step(
        self,
        data: SimData,
        cmd: Array,
        key: Array | None = None,
        force_std: Array | float = 0.0,
        torque_std: Array | float = 0.0,
    ) -> SimData:
        """One control step: stage ``cmd`` (N, M, 4) [roll, pitch, yaw rad, thrust N] and run
        ``n_substeps`` physics steps.

        With ``key``, every physics substep draws a fresh white-noise disturbance force
        ``force_std * N(0, 1)`` (N, world frame) and torque ``torque_std * N(0, 1)`` (N m)
        per drone and axis (stds broadcastable to (N, M, 1)), as the authors' pursuit-evasion
        runs did; without it the persistent ``data.states.force`` / ``torque`` act.
        """
        check_shape("cmd", cmd, (self.n_worlds, self.n_drones, 4))
        att = data.controls.attitude.replace(staged_cmd=jnp.asarray(cmd, jnp.float32))
        data = data.replace(controls=data.controls.replace(attitude=att))
        pipeline = self._pipeline
        shape = (self.n_worlds, self.n_drones, 3)
        f_std = jnp.asarray(force_std, jnp.float32)
        t_std = jnp.asarray(torque_std, jnp.float32)

        def substep(d: SimData, k: Array | None) -> tuple[SimData, None]:
            if k is not None:
                kf, kt = jax.random.split(k)
                d = set_disturbance(
                    d,
                    f_std * jax.random.normal(kf, shape),
                    t_std * jax.random.normal(kt, shape),
                )
            for fn in pipeline:
                d = fn(d)
            return d, None

        keys = None if key is None else jax.random.split(key, self.n_substeps)
        data, _ = jax.lax.scan(substep, data, keys, length=self.n_substeps)
        return data

    def _with_params(self, data: SimData, mass: Array, inertia: Array) -> SimData:
        """Write mass (N, M) kg and inertia diagonal (N, M, 3) into the params of ``data``."""
        mass = jnp.asarray(mass, jnp.float32)
        inertia = jnp.asarray(inertia, jnp.float32)
        J = inertia[..., :, None] * jnp.eye(3, dtype=jnp.float32)
        J_inv = (1.0 / inertia)[..., :, None] * jnp.eye(3, dtype=jnp.float32)
        params = data.params.replace(mass=mass[..., None], J=J, J_inv=J_inv)
        return data.replace(params=params)


# ---------------------------------------------------------------------- writers
def set_disturbance(data: SimData, force: Array, torque: Array) -> SimData:
    """Set the persistent disturbance force (N, M, 3) N and torque (N, M, 3) N m, world frame."""
    check_shape("force", force, data.states.force.shape)
    check_shape("torque", torque, data.states.torque.shape)
    states = data.states.replace(
        force=jnp.asarray(force, jnp.float32), torque=jnp.asarray(torque, jnp.float32)
    )
    return data.replace(states=states)


def freeze(data: SimData, frozen: Array, previous: SimData) -> SimData:
    """Keep the drone states of ``previous`` where ``frozen`` (N, M) is true (dead drones stay
    where they died, at rest) and take ``data`` elsewhere."""
    f3 = frozen[..., None]
    prev = previous.states
    states = data.states.replace(
        pos=jnp.where(f3, prev.pos, data.states.pos),
        quat=jnp.where(f3, prev.quat, data.states.quat),
        vel=jnp.where(f3, 0.0, data.states.vel),
        ang_vel=jnp.where(f3, 0.0, data.states.ang_vel),
        rotor_vel=jnp.where(f3, prev.rotor_vel, data.states.rotor_vel),
    )
    return data.replace(states=states)


# ---------------------------------------------------------------------- readers
def position(data: SimData) -> Array:
    """(N, M, 3) positions in m."""
    return data.states.pos


def velocity(data: SimData) -> Array:
    """(N, M, 3) world-frame velocities in m/s."""
    return data.states.vel


def body_rates(data: SimData) -> Array:
    """(N, M, 3) body-frame angular velocities in rad/s."""
    return data.states.ang_vel


def mass(data: SimData) -> Array:
    """(N, M) simulated masses in kg."""
    return data.params.mass[..., 0]


def rotation_matrix(data: SimData) -> Array:
    """(N, M, 3, 3) body-to-world rotation matrices."""
    return quat_to_matrix(data.states.quat)


def quat_to_matrix(quat: Array) -> Array:
    """(..., 3, 3) rotation matrix of scalar-last unit quaternions (..., 4)."""
    x, y, z, w = quat[..., 0], quat[..., 1], quat[..., 2], quat[..., 3]
    rows = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ]
    return jnp.stack([jnp.stack(r, axis=-1) for r in rows], axis=-2)


def matrix_to_rpy(rot: Array) -> Array:
    """(..., 3) [roll, pitch, yaw] of R = Rz(yaw) Ry(pitch) Rx(roll), from (..., 3, 3)."""
    roll = jnp.arctan2(rot[..., 2, 1], rot[..., 2, 2])
    pitch = jnp.arcsin(jnp.clip(-rot[..., 2, 0], -1.0, 1.0))
    yaw = jnp.arctan2(rot[..., 1, 0], rot[..., 0, 0])
    return jnp.stack([roll, pitch, yaw], axis=-1)


def euler_rpy(data: SimData) -> Array:
    """(N, M, 3) roll, pitch, yaw in rad (see :func:`matrix_to_rpy`)."""
    return matrix_to_rpy(rotation_matrix(data))


def body_rates_to_rpy_rates(rpy: Array, omega: Array) -> Array:
    """Euler-angle rates (..., 3) rad/s from body rates ``omega`` (..., 3) at angles ``rpy``."""
    sr, cr = jnp.sin(rpy[..., 0]), jnp.cos(rpy[..., 0])
    cp, tp = jnp.cos(rpy[..., 1]), jnp.tan(rpy[..., 1])
    wx, wy, wz = omega[..., 0], omega[..., 1], omega[..., 2]
    return jnp.stack(
        [wx + sr * tp * wy + cr * tp * wz, cr * wy - sr * wz, (sr * wy + cr * wz) / cp], axis=-1
    )


def mpc_state(data: SimData) -> Array:
    """(N, M, 12) [p, rpy, v, rpy rates], the state of the so_rpy MPC model."""
    rpy = euler_rpy(data)
    rates = body_rates_to_rpy_rates(rpy, data.states.ang_vel)
    return jnp.concatenate([data.states.pos, rpy, data.states.vel, rates], axis=-1)


def below_ground(data: SimData, radius: float = COLLISION_RADIUS) -> Array:
    """(N, M) bool: drone centre lower than ``radius`` (m) above the floor (a ground hit)."""
    return data.states.pos[..., 2] < radius


# ---------------------------------------------------------------------- helpers
def select_worlds(mask: Array, new: Any, old: Any) -> Any:
    """Leafwise select along the world axis: ``new`` where ``mask`` (N,), else ``old``.

    Leaves without a leading world axis (shared parameters, rng key) come from ``new``; so
    do leaves whose shapes differ between the trees. Shared leaves whose first axis happens to
    have length N are selected too, which is harmless because they agree in both trees.
    """
    n = mask.shape[0]

    def pick(a: Array, b: Array) -> Array:
        if not hasattr(a, "ndim") or a.ndim == 0 or a.shape[0] != n or a.shape != b.shape:
            return a
        return jnp.where(mask.reshape((n,) + (1,) * (a.ndim - 1)), a, b)

    return jax.tree.map(pick, new, old)


def check_shape(name: str, x: Any, shape: tuple[int, ...]) -> None:
    """Raise ``ValueError`` naming ``name`` unless ``x`` has exactly ``shape``."""
    got = tuple(np.shape(x))
    if got != tuple(shape):
        raise ValueError(f"{name} has shape {got}, expected {tuple(shape)}")
