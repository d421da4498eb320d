"""Motion-capture input of the ``cflib`` backend: rigid-body poses, the velocities derived
from them, and the landing env's observations built from them.

Poses arrive over UDP (:class:`UdpPoseSource`) from a bridge the user runs beside the
motion-capture system, one JSON object per rigid body and frame::

    {"body": "cf", "pos": [x, y, z], "quat": [qx, qy, qz, qw], "t": 12.345}

``pos`` in m and ``quat`` (scalar last, body to world) in the landing env's world frame (z
up, the arena's centre at the origin); ``t`` (s, optional) is the capture time on the
sender's clock, used to differentiate; freshness is judged by the arrival time on this
host. A datagram may hold a list of such objects.

Velocities are not measured: :class:`Kinematics` differentiates successive poses (world
velocity of the drone, the rover's body-frame velocity and yaw rate, the drone's body
rates) and smooths them with a first-order low-pass filter. The observation and MPC state
then come from the env's own functions (``env.frame``, the observation functions,
``env.mpc_state``) applied to an env state holding the measured kinematics
(:func:`measured_landing_state`), so they are laid out exactly as in training.
"""

from __future__ import annotations

import json
import socket
import threading
import time
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from marlmpc.dynamics.mecanum import inverse_kinematics
from marlmpc.envs.landing.env import LandingState
from marlmpc.envs.rover import wrap_angle


@dataclass(frozen=True)
class Pose:
    """One rigid body's pose.

    Attributes:
        pos: (3,) position, m, world frame.
        quat: (4,) orientation [qx, qy, qz, qw], body to world.
        arrived_s: arrival time on this host (``time.perf_counter``), s.
        captured_s: capture time on the sender's clock, s (``arrived_s`` if not sent).
    """

    pos: np.ndarray
    quat: np.ndarray
    arrived_s: float
    captured_s: float


class PoseSource(Protocol):
    def latest(self) -> dict[str, Pose]:
        """The newest pose of every body seen so far."""

    def close(self) -> None: ...


def parse_poses(data: bytes, arrived_s: float) -> dict[str, Pose]:
    """The poses in one datagram (see the module docstring).

    Raises:
        ValueError: not JSON, or a body without ``body``, a 3-vector ``pos`` and a nonzero
            4-vector ``quat``.
    """
    try:
        items = json.loads(data)
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"pose datagram is not JSON: {err}") from None
    out = {}
    for item in items if isinstance(items, list) else [items]:
        try:
            name = str(item["body"])
            pos = np.asarray(item["pos"], np.float64).reshape(3)
            quat = np.asarray(item["quat"], np.float64).reshape(4)
        except (KeyError, TypeError, ValueError):
            raise ValueError(f"pose needs body, pos (3) and quat (4): {item!r}") from None
        norm = np.linalg.norm(quat)
        if not norm > 0:
            raise ValueError(f"pose of {name!r}: zero quaternion")
        captured = float(item.get("t", arrived_s))
        out[name] = Pose(pos, quat / norm, arrived_s, captured)
    return out


class UdpPoseSource:
    """Poses received on a UDP port by a background thread.

    Args:
        port: UDP port to listen on.
        host: address to bind ("0.0.0.0": every interface).

    Attributes:
        errors: count of datagrams that could not be parsed (dropped).
    """

    def __init__(self, port: int, host: str = "0.0.0.0"):
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.bind((host, port))
        except OSError as err:
            self._sock.close()
            raise OSError(f"cannot listen for poses on udp {host}:{port}: {err}") from None
        self._sock.settimeout(0.05)
        self.port = self._sock.getsockname()[1]
        self._lock = threading.Lock()
        self._poses: dict[str, Pose] = {}
        self.errors = 0
        self._running = True
        self._thread = threading.Thread(target=self._receive, daemon=True)
        self._thread.start()

    def _receive(self) -> None:
        while self._running:
            try:
                data = self._sock.recv(65536)
            except TimeoutError:
                continue
            except OSError:
                return
            try:
                poses = parse_poses(data, time.perf_counter())
            except ValueError:
                self.errors += 1
                continue
            with self._lock:
                self._poses.update(poses)

    def latest(self) -> dict[str, Pose]:
        with self._lock:
            return dict(self._poses)

    def close(self) -> None:
        self._running = False
        self._thread.join(timeout=1.0)
        self._sock.close()


def _matrix(quat: np.ndarray) -> np.ndarray:
    """(3, 3) body-to-world rotation of a unit quaternion [qx, qy, qz, qw]."""
    x, y, z, w = quat
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _rotvec(rot: np.ndarray) -> np.ndarray:
    """(3,) rotation vector of a rotation matrix (angle < pi)."""
    angle = np.arccos(np.clip((np.trace(rot) - 1.0) / 2.0, -1.0, 1.0))
    axis = np.array([rot[2, 1] - rot[1, 2], rot[0, 2] - rot[2, 0], rot[1, 0] - rot[0, 1]])
    if angle < 1e-8:
        return axis / 2.0
    return axis * angle / (2.0 * np.sin(angle))


def yaw_of(quat: np.ndarray) -> float:
    """Yaw (rad) of R = Rz(yaw) Ry(pitch) Rx(roll) of a quaternion [qx, qy, qz, qw]."""
    rot = _matrix(quat)
    return float(np.arctan2(rot[1, 0], rot[0, 0]))


@dataclass
class Measured:
    """The kinematics the landing env observes, from motion capture (SI, world frame).

    Attributes:
        drone_pos: (3,) m.  drone_quat: (4,) [qx, qy, qz, qw].  drone_vel: (3,) m/s.
        drone_rates: (3,) body rates, rad/s.  rover_pos: (2,) m.  rover_heading: rad.
        rover_body_vel: (3,) [vx, vy (m/s, body frame), yaw rate (rad/s)].
    """

    drone_pos: np.ndarray
    drone_quat: np.ndarray
    drone_vel: np.ndarray
    drone_rates: np.ndarray
    rover_pos: np.ndarray
    rover_heading: float
    rover_body_vel: np.ndarray


class Kinematics:
    """Velocities of the drone and the rover from their successive poses.

    Each new capture (a pose with a later ``captured_s``) updates the finite-difference
    estimate, low-pass filtered: v <- v + alpha (v_new - v), alpha = dt / (tau + dt).
    Until two captures of a body have arrived its velocities are zero.

    Args:
        drone: the drone's rigid-body name.
        rover: the rover's (the pad's) rigid-body name.
        tau_s: time constant of the low-pass filter, s.
    """

    def __init__(self, drone: str, rover: str, tau_s: float = 0.02):
        self.drone, self.rover, self.tau_s = drone, rover, tau_s
        self._last: dict[str, Pose] = {}
        self._rate = {drone: np.zeros(6), rover: np.zeros(6)}  # [v world (3), omega body (3)]

    def _update(self, name: str, pose: Pose) -> None:
        last = self._last.get(name)
        if last is not None and pose.captured_s > last.captured_s:
            dt = pose.captured_s - last.captured_s
            vel = (pose.pos - last.pos) / dt
            omega = _rotvec(_matrix(last.quat).T @ _matrix(pose.quat)) / dt
            alpha = dt / (self.tau_s + dt)
            self._rate[name] += alpha * (np.concatenate([vel, omega]) - self._rate[name])
        if last is None or pose.captured_s > last.captured_s:
            self._last[name] = pose

    def update(self, poses: dict[str, Pose]) -> Measured:
        """The kinematics after ``poses`` (which must hold both bodies)."""
        for name in (self.drone, self.rover):
            if name not in poses:
                raise KeyError(f"no pose of rigid body {name!r} (seen: {sorted(poses)})")
            self._update(name, poses[name])
        d, r = self._last[self.drone], self._last[self.rover]
        heading = yaw_of(r.quat)
        c, s = np.cos(heading), np.sin(heading)
        v = self._rate[self.rover]
        body = np.array([c * v[0] + s * v[1], -s * v[0] + c * v[1], v[5]])
        return Measured(
            drone_pos=d.pos,
            drone_quat=d.quat,
            drone_vel=self._rate[self.drone][:3].copy(),
            drone_rates=self._rate[self.drone][3:].copy(),
            rover_pos=r.pos[:2],
            rover_heading=heading,
            rover_body_vel=body,
        )


def measured_landing_state(template: LandingState, m: Measured) -> LandingState:
    """``template`` (a one-world landing state, e.g. of the env's reset) holding the measured
    kinematics ``m``: drone position, attitude, velocity and body rates in the crazyflow
    state, rover position and heading, and wheel speeds that give its body velocity."""
    import jax.numpy as jnp

    f32 = lambda x, shape: jnp.asarray(np.asarray(x, np.float32).reshape(shape))  # noqa: E731
    states = template.sim.states.replace(
        pos=f32(m.drone_pos, (1, 1, 3)),
        quat=f32(m.drone_quat, (1, 1, 4)),
        vel=f32(m.drone_vel, (1, 1, 3)),
        ang_vel=f32(m.drone_rates, (1, 1, 3)),
    )
    rover = template.rover.replace(
        pos=f32(m.rover_pos, (1, 2)),
        heading=wrap_angle(f32(m.rover_heading, (1,))),
        wheel_speeds=inverse_kinematics(f32(m.rover_body_vel, (1, 3))).astype(jnp.float32),
    )
    return template.replace(sim=template.sim.replace(states=states), rover=rover)


def landing_reading_fn(env: Any):
    """Jitted ``f(state) -> (obs {agent: (1, obs_dim)}, mpc_x0 {agent: (1, nx)}, ended
    (3,) bool [landed, crashed, out_of_bounds])`` of a one-world landing env: its own
    observation functions, MPC state and landing events on a (measured) state."""
    import jax
    import jax.numpy as jnp

    from marlmpc.envs.curriculum import level_params
    from marlmpc.envs.landing.events import landing_events
    from marlmpc.envs.landing.observations import drone_observation, rover_observation

    cfg = env.cfg

    def f(state: LandingState):
        frame = env.frame(state)
        obs = {"drone": drone_observation(frame), "rover": rover_observation(frame)}
        row = level_params(env.levels, state.level)
        at_edge = jnp.any(jnp.abs(state.rover.pos) >= cfg.rover_arena_half_size, axis=-1)
        ev = landing_events(
            frame, at_edge, cfg, row.landing_zone_radius, row.landing_max_descent_speed
        )
        ended = jnp.stack([ev.landed[0], ev.crashed[0], ev.out_of_bounds[0]])
        return obs, env.mpc_state(state), ended

    return jax.jit(f)
