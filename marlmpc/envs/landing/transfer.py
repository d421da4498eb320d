"""Transfer trials: the landing task in a perturbed world no policy trains in, our stand-in
for the paper's hardware trials (Table 5: MPC 5/5 landings, MLP 3/5).

:class:`TransferLanding` wraps a :class:`~marlmpc.envs.landing.env.LandingEnv` and changes,
per episode and world (draws held for the episode):

- drone mass: the episode's mass x U[1 - ``mass_error``, 1 + ``mass_error``] (inertia
  unchanged);
- thrust coefficient: the rotors produce U[1 - ``thrust_error``, 1 + ...] x the commanded
  collective thrust;
- latency: every command acts ``latency_steps`` control steps (20 ms each) late, or a
  per-episode draw in ``latency_min_steps..latency_steps``; until then the previous one
  holds (hover and the rover's spawn velocity at the start);
- motion-capture noise on everything the actors observe and their MPCs start from:
  positions (``position_noise``), attitude (a random rotation of ``attitude_noise`` rad
  per axis), velocities (``velocity_noise``), rover heading and yaw rate; the critic's
  state and the events stay exact;
- the drone's state estimator (``estimator``, :mod:`marlmpc.envs.landing.estimator`): the
  actors see its estimate of the drone's position, velocity and attitude, filtered from the
  noisy motion capture and the gyro, instead of the raw measurement (velocity is then not
  measured: ``velocity_noise`` applies to the rover's odometry only);
- rover wheel speeds: each wheel settles at U[1 - ``wheel_speed_error``, 1 + ...] x its
  target.

``TransferConfig()`` is the one perturbed world of ``marlmpc eval RUN --transfer``; its
fields' defaults are that world's errors. With every error zero and no estimator
(``NONE``) the wrapper steps exactly as the env it wraps (tested). Training in such a world
(robust presets): ``make("landing", transfer={...TransferConfig fields...})``.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
from flax import struct
from jax.scipy.spatial.transform import Rotation

from marlmpc.envs import drone_world as dw
from marlmpc.envs.base import SpecDims, with_worlds
from marlmpc.envs.landing.env import LandingEnv, LandingState
from marlmpc.envs.landing.estimator import DroneEstimator, Estimate, EstimatorConfig
from marlmpc.envs.landing.observations import LandingFrame

Array = jax.Array


@dataclass(frozen=True)
class TransferConfig:
    """The perturbed world (all errors are half-widths of uniform draws, or noise stds).

    Attributes:
        mass_error: relative drone mass error (0.10: +-10 %).
        thrust_error: relative thrust coefficient error (0.05: +-5 %).
        latency_steps: control steps (20 ms each) between a command and its effect (the
            largest, with ``latency_min_steps``).
        latency_min_steps: None: the latency is always ``latency_steps``; else each episode
            draws it uniformly from ``latency_min_steps..latency_steps``.
        position_noise: std of observed positions, m (motion capture: ~1 mm).
        attitude_noise: std of the observed attitude's error rotation per axis, rad.
        velocity_noise: std of observed linear velocities, m/s (differentiated mocap).
        accel_noise: std of the drone accelerometer's mean acceleration over a control
            step, m/s^2 (used by the estimator only).
        heading_noise: std of the rover's observed heading, rad.
        yaw_rate_noise: std of the rover's observed yaw rate, rad/s.
        wheel_speed_error: relative error of each rover wheel's speed (0.05: +-5 %).
        estimator: the drone's state estimator in front of the actors, or None for the raw
            (noisy) measurements.
    """

    mass_error: float = 0.10
    thrust_error: float = 0.05
    latency_steps: int = 1
    position_noise: float = 0.001
    attitude_noise: float = 0.01
    velocity_noise: float = 0.02
    heading_noise: float = 0.01
    yaw_rate_noise: float = 0.02
    wheel_speed_error: float = 0.05
    latency_min_steps: int | None = None
    accel_noise: float = 0.05
    estimator: EstimatorConfig | None = EstimatorConfig()

    def __post_init__(self):
        if self.latency_steps < 0:
            raise ValueError(f"latency_steps must be >= 0, got {self.latency_steps}")
        low = self.latency_min_steps
        if low is not None and not 0 <= low <= self.latency_steps:
            raise ValueError(
                f"latency_min_steps must be in 0..latency_steps ({self.latency_steps}), got {low}"
            )
        if isinstance(self.estimator, dict):
            estimator = _from_fields(EstimatorConfig, self.estimator, "transfer.estimator")
            object.__setattr__(self, "estimator", estimator)


NONE = TransferConfig(0.0, 0.0, 0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, estimator=None)
"""No perturbation: the wrapped env exactly."""

HARSH = TransferConfig(
    mass_error=0.20,
    thrust_error=0.10,
    latency_steps=2,
    position_noise=0.002,
    attitude_noise=0.02,
    velocity_noise=0.04,
    heading_noise=0.02,
    yaw_rate_noise=0.04,
    wheel_speed_error=0.10,
    accel_noise=0.10,
)
"""A harsher world than ``TransferConfig()`` (and than the robust presets' training draws):
twice its errors and noise, two steps (40 ms) of latency in every episode; the estimator
assumes ``TransferConfig()``'s noise."""


def _from_fields(cls: type, fields: dict, where: str):
    """``cls(**fields)``; unknown field names raise, naming them and the known ones."""
    known = set(cls.__dataclass_fields__)
    unknown = sorted(set(fields) - known)
    if unknown:
        raise KeyError(f"{where}: unknown fields {unknown}; known: {sorted(known)}")
    return cls(**fields)


def transfer_config(fields: dict | TransferConfig) -> TransferConfig:
    """A TransferConfig from a mapping of its fields (a preset's ``env_kwargs.transfer``;
    ``estimator`` a mapping of EstimatorConfig fields or None); unknown names raise."""
    if isinstance(fields, TransferConfig):
        return fields
    if not isinstance(fields, dict):
        raise TypeError(f"transfer: expected a mapping of TransferConfig fields, got {fields!r}")
    return _from_fields(TransferConfig, fields, "transfer")


@struct.dataclass
class Noise:
    """One step's observation errors (n worlds): drone position (n, 3) m, attitude (n, 3)
    rotation vector rad, velocity (n, 3) m/s, accelerometer (n, 3) m/s^2; rover position
    (n, 2) m, heading (n,) rad, body velocity (n, 3) [m/s, m/s, rad/s]."""

    drone_pos: Array
    drone_rot: Array
    drone_vel: Array
    drone_acc: Array
    rover_pos: Array
    rover_heading: Array
    rover_vel: Array


@struct.dataclass
class TransferState:
    """The wrapped env's state plus the episode's draws (n = n_worlds).

    Attributes:
        inner: LandingState of the wrapped env.
        thrust_gain: (n,) produced / commanded thrust.
        wheel_gain: (n, 4) rover wheel speed / target.
        pending_drone: (L, n, 4) the last L commands sent, oldest first (L =
            ``latency_steps``); a world of latency l acts on the one sent l steps ago.
        pending_rover: (L, n, 3).
        latency: (n,) int32 the episode's latency in control steps.
        noise: the errors of the current measurement.
        estimate: the drone estimator's state after the current measurement, or None.
    """

    inner: LandingState
    thrust_gain: Array
    wheel_gain: Array
    pending_drone: Array
    pending_rover: Array
    latency: Array
    noise: Noise
    estimate: Estimate | None

    @property
    def sim(self):
        return self.inner.sim

    @property
    def rover(self):
        return self.inner.rover

    @property
    def level(self):
        return self.inner.level


class TransferLanding(SpecDims):
    """A LandingEnv in the perturbed world of ``transfer`` (the env contract of
    ``marlmpc.envs.base``; infos are the wrapped env's, computed from the true state)."""

    def __init__(self, env: LandingEnv, transfer: TransferConfig | dict = TransferConfig()):
        transfer = transfer_config(transfer)
        self.env, self.transfer = env, transfer
        est = transfer.estimator
        self.estimator = None if est is None else DroneEstimator(est)
        for name in ("cfg", "n_worlds", "agents", "policy_groups", "state_dim", "specs"):
            setattr(self, name, getattr(env, name))
        self.n_levels, self.success_threshold = env.n_levels, env.success_threshold
        self.world, self.levels = env.world, env.levels

    def resized(self, n_worlds: int) -> TransferLanding:
        """The same perturbed world with ``n_worlds`` worlds (``envs.base.with_worlds``)."""
        return TransferLanding(with_worlds(self.env, n_worlds), self.transfer)

    def _uniform(self, key: Array, shape: tuple[int, ...], half: float) -> Array:
        return 1.0 + jax.random.uniform(key, shape, minval=-half, maxval=half)

    def _noise(self, key: Array) -> Noise:
        t, n = self.transfer, self.n_worlds
        k = jax.random.split(key, 8)
        g = jax.random.normal
        return Noise(
            drone_pos=t.position_noise * g(k[0], (n, 3)),
            drone_rot=t.attitude_noise * g(k[1], (n, 3)),
            drone_vel=t.velocity_noise * g(k[2], (n, 3)),
            drone_acc=t.accel_noise * g(k[7], (n, 3)),
            rover_pos=t.position_noise * g(k[3], (n, 2)),
            rover_heading=t.heading_noise * g(k[4], (n,)),
            rover_vel=jnp.concatenate(
                [t.velocity_noise * g(k[5], (n, 2)), t.yaw_rate_noise * g(k[6], (n, 1))], -1
            ),
        )

    def _draws(self, key: Array, inner: LandingState, mask: Array, old: TransferState | None):
        """Per-episode draws for the worlds in ``mask`` (the rest keep ``old``'s)."""
        t, n = self.transfer, self.n_worlds
        k_mass, k_thrust, k_wheel, k_lat = jax.random.split(key, 4)
        # Scale the episode's mass (nominal, or the level's draw with randomize) and keep
        # its inertia; the reset puts the rotors at the new mass's hover speed.
        mass = dw.mass(inner.sim) * self._uniform(k_mass, (n, 1), t.mass_error)
        inertia = jnp.diagonal(inner.sim.params.J, axis1=-2, axis2=-1)
        sim = self.world.reset(inner.sim, mask, dw.position(inner.sim), mass, inertia)
        thrust = self._uniform(k_thrust, (n,), t.thrust_error)
        wheel = self._uniform(k_wheel, (n, 4), t.wheel_speed_error)
        lat = t.latency_steps
        hold_drone = jnp.broadcast_to(inner.drone_cmd, (lat, n, 4))
        hold_rover = jnp.broadcast_to(inner.rover_cmd, (lat, n, 3))
        if t.latency_min_steps is None:
            latency = jnp.full((n,), lat, jnp.int32)
        else:
            latency = jax.random.randint(k_lat, (n,), t.latency_min_steps, lat + 1, jnp.int32)
        if old is not None:
            thrust = jnp.where(mask, thrust, old.thrust_gain)
            wheel = jnp.where(mask[:, None], wheel, old.wheel_gain)
            hold_drone = jnp.where(mask[None, :, None], hold_drone, old.pending_drone)
            hold_rover = jnp.where(mask[None, :, None], hold_rover, old.pending_rover)
            latency = jnp.where(mask, latency, old.latency)
        return inner.replace(sim=sim), thrust, wheel, hold_drone, hold_rover, latency

    def reset(self, key: Array, level: int | Array | None = None):
        k_env, k_draw, k_noise = jax.random.split(key, 3)
        _, inner = self.env.reset(k_env, level)
        everywhere = jnp.ones((self.n_worlds,), bool)
        inner, thrust, wheel, hold_d, hold_r, lat = self._draws(k_draw, inner, everywhere, None)
        state = TransferState(inner, thrust, wheel, hold_d, hold_r, lat, self._noise(k_noise), None)
        state = state.replace(estimate=self._estimate(state, everywhere, None))
        return self._obs(state), state

    def step(self, key: Array, state: TransferState, actions: dict[str, Array]):
        self.env._check_actions(actions)
        k_env, k_draw, k_noise = jax.random.split(key, 3)
        drone_cmd = self.env.drone_command(actions["drone"])
        rover_cmd = jnp.clip(actions["rover"], -1.0, 1.0) * self.env.rover_high
        if self.transfer.latency_steps:
            queue_d = jnp.concatenate([state.pending_drone, drone_cmd[None]])
            queue_r = jnp.concatenate([state.pending_rover, rover_cmd[None]])
            # Entry L - l of the queue (L + 1 long, newest last) was sent l steps ago.
            at = (self.transfer.latency_steps - state.latency)[None, :, None]
            drone_cmd = jnp.take_along_axis(queue_d, at, axis=0)[0]
            rover_cmd = jnp.take_along_axis(queue_r, at, axis=0)[0]
            pending_d, pending_r = queue_d[1:], queue_r[1:]
        else:
            pending_d, pending_r = state.pending_drone, state.pending_rover
        produced = drone_cmd.at[:, 3].multiply(state.thrust_gain)
        _, inner, rewards, dones, infos = self.env.step_commands(
            k_env, state.inner, produced, rover_cmd, wheel_gain=state.wheel_gain
        )
        carried = state.replace(pending_drone=pending_d, pending_rover=pending_r)
        done = infos["episode_done"]
        inner, thrust, wheel, hold_d, hold_r, lat = self._draws(k_draw, inner, done, carried)
        nxt = TransferState(
            inner, thrust, wheel, hold_d, hold_r, lat, self._noise(k_noise), state.estimate
        )
        nxt = nxt.replace(estimate=self._estimate(nxt, done, state))
        infos = {**infos, "mpc_state": self.mpc_state(nxt)}
        return self._obs(nxt), nxt, rewards, dones, infos

    def _estimate(
        self, state: TransferState, fresh: Array, before: TransferState | None
    ) -> Estimate | None:
        """The estimator after ``state``'s measurement, one step after ``before`` (None at
        the first reset); restarted where ``fresh`` (n,)."""
        if self.estimator is None:
            return None
        m = self.measured_frame(state)
        start = self.estimator.start(m.drone_pos, m.drone_rot, m.drone_rates)
        if before is None:
            return start
        # The accelerometer: the step's mean acceleration (worlds that reset restart).
        v0, v1 = self.env.frame(before.inner).drone_vel, self.env.frame(state.inner).drone_vel
        acc = (v1 - v0) / self.env.cfg.dt + state.noise.drone_acc
        upd = self.estimator.update(state.estimate, m.drone_pos, acc, m.drone_rot, m.drone_rates)
        return dw.select_worlds(fresh, start, upd)

    def observed_frame(self, state: TransferState) -> LandingFrame:
        """The kinematic snapshot the actors see: the drone estimator's estimate (with an
        estimator) on the measured rover."""
        seen = self.measured_frame(state)
        if self.estimator is None:
            return seen
        est = state.estimate
        return seen.replace(
            drone_pos=DroneEstimator.position(est),
            drone_vel=DroneEstimator.velocity(est),
            drone_rot=est.rot,
            drone_rpy=dw.matrix_to_rpy(est.rot),
        )

    def measured_frame(self, state: TransferState) -> LandingFrame:
        """The kinematic snapshot as the perturbed motion capture reports it."""
        f, e = self.env.frame(state.inner), state.noise
        rot = f.drone_rot @ Rotation.from_rotvec(e.drone_rot).as_matrix()
        return f.replace(
            drone_pos=f.drone_pos + e.drone_pos,
            drone_vel=f.drone_vel + e.drone_vel,
            drone_rot=rot,
            drone_rpy=dw.matrix_to_rpy(rot),
            rover_pos=f.rover_pos + e.rover_pos,
            rover_heading=f.rover_heading + e.rover_heading,
            rover_body_vel=f.rover_body_vel + e.rover_vel,
        )

    def _obs(self, state: TransferState) -> dict[str, Array]:
        return self.env._obs(self.observed_frame(state))

    def global_state(self, state: TransferState) -> Array:
        """The critic's input, exact (the critic is not used when acting)."""
        return self.env.global_state(state.inner)

    def mpc_state(self, state: TransferState) -> dict[str, Array]:
        """The MPC initial states from the observed snapshot, frames as the env's."""
        exact = self.env.mpc_state(state.inner)
        f, seen = self.env.frame(state.inner), self.observed_frame(state)
        d_pos = seen.drone_pos - f.drone_pos
        d_rover = seen.rover_pos - f.rover_pos
        d_rpy = dw.matrix_to_rpy(seen.drone_rot) - f.drone_rpy
        d_rpy = (d_rpy + jnp.pi) % (2 * jnp.pi) - jnp.pi
        drone = exact["drone"]
        drone = drone.at[:, 0:3].add(d_pos - jnp.pad(d_rover, ((0, 0), (0, 1))))
        drone = drone.at[:, 3:6].add(d_rpy)
        drone = drone.at[:, 6:9].add(seen.drone_vel - f.drone_vel)
        rover = exact["rover"]
        rover = rover.at[:, 0:2].add(d_rover - d_pos[:, :2])
        rover = rover.at[:, 2].add(seen.rover_heading - f.rover_heading)
        rover = rover.at[:, 3:6].add(seen.rover_body_vel - f.rover_body_vel)
        return {"drone": drone, "rover": rover}

    def set_level(self, state: TransferState, level: int | Array) -> TransferState:
        return state.replace(inner=self.env.set_level(state.inner, level))


def landing_env(transfer: dict | TransferConfig | None = None, **overrides) -> SpecDims:
    """``make("landing", ...)``: the landing env (``LandingConfig`` fields as
    ``overrides``), in the perturbed world of ``transfer`` when given (training robust
    policies; evaluation picks its own world)."""
    env = LandingEnv(**overrides)
    return env if transfer is None else TransferLanding(env, transfer)
