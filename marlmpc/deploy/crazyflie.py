"""The ``cflib`` backend of the control loop: a Crazyflie, through cflib, flying the
landing task's drone policy on motion capture. Never flown: see docs/deploying.md.

Each tick the plant (:class:`CrazyfliePlant`) reads the newest motion-capture poses of the
drone and the rover (``marlmpc.deploy.mocap``), forwards the drone's pose to the
Crazyflie's onboard estimator (``cf.extpos.send_extpose``, which its attitude controller
flies on), builds both agents' observations with the env's own functions, and sends the
drone policy's command as a legacy attitude setpoint (``cf.commander.send_setpoint``)
through :class:`SetpointMap`. The rover policy's command goes to ``rover_sink`` if one is
given (this package drives no rover) and is logged either way.

Units of ``send_setpoint(roll, pitch, yawrate, thrust)`` and how the firmware reads them
(crazyflie-firmware ``src/modules/src/crtp_commander_rpyt.c`` and
``controller/controller_mellinger.c``; cflib ``cflib/crazyflie/commander.py``):

- roll, pitch in degrees. cflib sends ``-pitch`` and the firmware's attitude controller
  negates it again, so both arguments are the right-handed angles of R = Rz Ry Rx, the
  convention of the policies' commands (positive pitch tilts the nose down and
  accelerates the drone along +x).
- yaw rate in deg/s, in the firmware's default rate mode, which inverts the legacy yaw
  rate (``attitudeRate.yaw = -values->yaw``): a positive argument turns clockwise seen
  from above. The policies command a yaw *angle*; the map turns it into a rate by a
  proportional law on the measured yaw (gain 1 / ``yaw_time_constant_s``), an assumption.
- thrust as a 16-bit value, the base PWM of every motor, capped by the firmware at 60000;
  a setpoint of thrust 0 must come first to unlock it (the firmware's thrust lock).

The thrust map (:func:`thrust_to_pwm`) is crazyflow's own: its Mellinger controller turns
the collective thrust command F (N) into the per-motor base PWM F / 4 / thrust_max * 65535
(``crazyflow.control.mellinger``, ``force2pwm``), with thrust_max = 0.18 N per motor of its
``cf2x_T350`` model (``control/mellinger/params.toml``), the drone the policies trained on.
It is linear and uncalibrated: a real Crazyflie's thrust is not linear in PWM and falls
with its battery voltage; identify the drone's curve before trusting it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from marlmpc.deploy.loop import Reading
from marlmpc.deploy.mocap import Kinematics, PoseSource, measured_landing_state, yaw_of
from marlmpc.envs.drone_world import GRAVITY

THRUST_MAX_PER_MOTOR_N = 0.18
"""crazyflow 0.4.0 ``control/mellinger/params.toml`` [cf2x_T350.core] ``thrust_max``, N."""
PWM_MAX = 65535
"""The same file's ``pwm_max``: the 16-bit PWM of full thrust."""
FIRMWARE_MAX_THRUST = 60000
"""crazyflie-firmware ``crtp_commander_rpyt.c`` ``MAX_THRUST``: larger thrusts are capped."""
EXTRA = "pip install 'marlmpc[cflib]'"


class CflibMissing(ImportError):
    """cflib is not installed (the message says how to install the extra)."""


class LinkError(RuntimeError):
    """The radio link to the Crazyflie could not be opened or was lost."""


class TrackingError(RuntimeError):
    """Motion capture did not report a body the flight needs."""


def thrust_to_pwm(thrust_n: float) -> int:
    """16-bit thrust setpoint of a collective thrust ``thrust_n`` (N, all four motors):
    ``round(thrust_n / 4 / THRUST_MAX_PER_MOTOR_N * PWM_MAX)`` clipped to [0,
    ``FIRMWARE_MAX_THRUST``] (the uncalibrated map of the module docstring)."""
    pwm = thrust_n / 4.0 / THRUST_MAX_PER_MOTOR_N * PWM_MAX
    return int(min(max(round(pwm), 0), FIRMWARE_MAX_THRUST))


def pwm_to_thrust(pwm: int) -> float:
    """Collective thrust (N) of a 16-bit thrust setpoint under the same map."""
    return 4.0 * THRUST_MAX_PER_MOTOR_N * pwm / PWM_MAX


@dataclass(frozen=True)
class Setpoint:
    """The arguments of ``cf.commander.send_setpoint``."""

    roll_deg: float
    pitch_deg: float
    yawrate_deg_s: float
    thrust: int


@dataclass(frozen=True)
class SetpointMap:
    """From a policy's physical command [roll, pitch, yaw (rad), collective thrust (N)] to a
    legacy setpoint (units and signs: module docstring).

    Attributes:
        yaw_time_constant_s: the yaw error is closed in about this time: commanded yaw
            rate = wrapped(yaw command - measured yaw) / this (an assumption, untuned).
        max_yaw_rate_deg_s: the commanded yaw rate's bound, deg/s.
    """

    yaw_time_constant_s: float = 0.5
    max_yaw_rate_deg_s: float = 90.0

    def __call__(self, command: np.ndarray, measured_yaw: float) -> Setpoint:
        roll, pitch, yaw, thrust = (float(x) for x in np.asarray(command).reshape(4))
        error = (yaw - measured_yaw + math.pi) % (2 * math.pi) - math.pi
        rate = math.degrees(error / self.yaw_time_constant_s)
        rate = min(max(rate, -self.max_yaw_rate_deg_s), self.max_yaw_rate_deg_s)
        # The firmware's legacy yaw rate is inverted: a counter-clockwise rate is negative.
        return Setpoint(math.degrees(roll), math.degrees(pitch), -rate, thrust_to_pwm(thrust))


class CrazyflieLink:
    """What the plant does with a Crazyflie: a thin layer over a cflib ``Crazyflie`` object
    (``.commander``, ``.extpos``, ``.supervisor`` or ``.platform``), so that a fake one
    can stand in for tests.

    Args:
        cf: the cflib ``Crazyflie`` (its link open).
        close: closes the link (``SyncCrazyflie.close_link``), or None.
    """

    def __init__(self, cf: Any, close: Callable[[], None] | None = None):
        self.cf, self._close = cf, close

    def send_pose(self, pos: np.ndarray, quat: np.ndarray) -> None:
        """External pose: position (3,) m, quaternion [qx, qy, qz, qw]."""
        x, y, z = (float(v) for v in pos)
        qx, qy, qz, qw = (float(v) for v in quat)
        self.cf.extpos.send_extpose(x, y, z, qx, qy, qz, qw)

    def send_setpoint(self, sp: Setpoint) -> None:
        self.cf.commander.send_setpoint(sp.roll_deg, sp.pitch_deg, sp.yawrate_deg_s, sp.thrust)

    def _arming(self, arm: bool) -> None:
        # cflib >= 0.1.32 arms through the supervisor; earlier through the platform service.
        service = getattr(self.cf, "supervisor", None) or self.cf.platform
        service.send_arming_request(arm)

    def arm(self) -> None:
        """Arm the motors and unlock the thrust (a setpoint of thrust 0)."""
        self._arming(True)
        self.cf.commander.send_setpoint(0.0, 0.0, 0.0, 0)

    def stop(self) -> None:
        """Motors off: a stop setpoint, then disarm."""
        self.cf.commander.send_stop_setpoint()
        self.cf.commander.send_notify_setpoint_stop()
        self._arming(False)

    def close(self) -> None:
        if self._close is not None:
            self._close()


def open_crazyflie(uri: str, cache_dir: str | None = None) -> CrazyflieLink:
    """Open a radio link to the Crazyflie at ``uri`` (e.g. ``radio://0/80/2M/E7E7E7E7E7``).

    Raises:
        CflibMissing: cflib is not installed.
        LinkError: the link did not open (no radio, no Crazyflie answering, ...).
    """
    try:
        import cflib.crtp
        from cflib.crazyflie import Crazyflie
        from cflib.crazyflie.syncCrazyflie import SyncCrazyflie
    except ImportError as err:
        raise CflibMissing(
            f"the cflib backend needs cflib, the Crazyflie Python driver ({err}): {EXTRA}"
        ) from None
    cflib.crtp.init_drivers()
    scf = SyncCrazyflie(uri, cf=Crazyflie(rw_cache=cache_dir))
    try:
        scf.open_link()
    except Exception as err:  # cflib raises a bare Exception with the driver's message
        raise LinkError(f"could not open a link to the Crazyflie at {uri}: {err}") from None
    return CrazyflieLink(scf.cf, scf.close_link)


@dataclass(frozen=True)
class Failsafe:
    """The controlled descent of a failsafe, and the end of a normal flight.

    Open loop: level attitude, zero yaw rate, collective thrust ``descent_fraction`` x the
    hover thrust (the mean thrust the policy commanded over its last ``hover_window``
    ticks, or ``hover_thrust_n`` before that), for ``descent_s``, then a stop setpoint and
    disarm. Untuned and never flown: the descent speed depends on the thrust map's error
    (at exactly 0.9 x hover the drone gains about 1 m/s of sink rate in 1 s).

    Attributes:
        descent_fraction: thrust during the descent, fraction of the hover thrust.
        descent_s: length of the descent, s (then the motors stop).
        hover_thrust_n: hover thrust before the policy has flown, N (None: the env's drone
            mass x g).
        hover_window: ticks of commanded thrust the hover thrust is averaged over.
    """

    descent_fraction: float = 0.9
    descent_s: float = 1.0
    hover_thrust_n: float | None = None
    hover_window: int = 25


class CrazyfliePlant:
    """The landing task's drone on a Crazyflie, as the loop's plant (module docstring).

    Args:
        env: a one-world landing env (``marlmpc.deploy.sim.card_env``): its observation
            functions, MPC state, events and time limit.
        link: the Crazyflie (:class:`CrazyflieLink`, or a fake with its methods).
        poses: the motion-capture source (``marlmpc.deploy.mocap.PoseSource``).
        drone_body, rover_body: rigid-body names of the drone and the rover (pad).
        rate_hz: the loop's rate (for the descent's setpoints), Hz.
        setpoints: the command-to-setpoint map.
        failsafe: the descent.
        rover_sink: called with the rover policy's command (3,) [vx, vy (m/s), yaw rate
            (rad/s)] every tick, or None.
        tracking_timeout_s: :meth:`start` waits this long for both bodies.
        settle_s: :meth:`start` then forwards the drone's pose this long before arming.
        clock: the clock poses' ``arrived_s`` are on (``time.perf_counter``), s.
        sleep: the pause of :meth:`start`'s waits and between the descent's setpoints
            (``time.sleep``); tests pass a fake clock and sleep.

    Attributes:
        outcome: after the flight, {"result": "landed" | "crashed" | "out_of_bounds" |
            "timeout" | "failsafe", "steps", ...}, the events decided by the env's own
            rules on the measured state.
        sent: (T, 4) setpoints sent by the policy's ticks [roll deg, pitch deg, yaw rate
            deg/s, thrust].
    """

    def __init__(
        self,
        env: Any,
        link: CrazyflieLink,
        poses: PoseSource,
        drone_body: str = "cf",
        rover_body: str = "rover",
        rate_hz: float = 50.0,
        setpoints: SetpointMap = SetpointMap(),
        failsafe: Failsafe = Failsafe(),
        rover_sink: Callable[[np.ndarray], None] | None = None,
        tracking_timeout_s: float = 2.0,
        settle_s: float = 1.0,
        clock: Callable[[], float] = time.perf_counter,
        sleep: Callable[[float], None] = time.sleep,
    ):
        import jax

        from marlmpc.deploy.mocap import landing_reading_fn
        from marlmpc.envs.landing.env import LandingEnv

        if not isinstance(env, LandingEnv) or env.n_worlds != 1:
            raise ValueError(
                "the cflib backend flies the landing task's drone: it needs the one-world"
                f" landing env, got {type(env).__name__}"
            )
        self.env, self.link, self.poses = env, link, poses
        self.bodies = (drone_body, rover_body)
        self.period_s = 1.0 / rate_hz
        self.setpoints, self.failsafe_settings = setpoints, failsafe
        self.rover_sink = rover_sink
        self.tracking_timeout_s, self.settle_s = tracking_timeout_s, settle_s
        self.clock, self.sleep = clock, sleep
        self.max_steps = env.cfg.max_steps
        self._template = jax.jit(env.reset)(jax.random.key(0))[1]
        self._reading = landing_reading_fn(env)
        self._kin = Kinematics(drone_body, rover_body)
        self._yaw = 0.0
        self._thrusts: list[float] = []
        self._ticks = 0
        self._ended: np.ndarray | None = None
        self._record: dict[str, np.ndarray] = {}
        self.sent: list[list[float]] = []
        self.outcome: dict[str, Any] | None = None

    def _fresh(self) -> tuple[dict, float]:
        poses = self.poses.latest()
        missing = [b for b in self.bodies if b not in poses]
        if missing:
            return poses, math.inf
        now = self.clock()
        return poses, max(now - poses[b].arrived_s for b in self.bodies)

    def start(self) -> None:
        """Wait for both bodies, then forward the drone's pose for ``settle_s``, so that the
        Crazyflie's estimator has converged when the loop arms it (motors off).

        Raises:
            TrackingError: a body was not seen within ``tracking_timeout_s``.
        """
        waited = 0.0
        while True:
            poses, age = self._fresh()
            if age <= self.tracking_timeout_s:
                break
            if waited >= self.tracking_timeout_s:
                missing = [b for b in self.bodies if b not in poses] or list(self.bodies)
                raise TrackingError(
                    f"motion capture reported no fresh pose of {', '.join(missing)} within"
                    f" {self.tracking_timeout_s} s (bodies seen: {sorted(poses) or 'none'})"
                )
            self.sleep(self.period_s)
            waited += self.period_s
        for _ in range(int(round(self.settle_s / self.period_s))):
            poses = self.poses.latest()
            drone = poses[self.bodies[0]]
            self.link.send_pose(drone.pos, drone.quat)
            self.sleep(self.period_s)

    def arm(self) -> None:
        self.link.arm()

    def read(self) -> Reading:
        import jax

        poses, age = self._fresh()
        if math.isinf(age):
            return Reading({}, {}, age)
        m = self._kin.update(poses)
        self.link.send_pose(m.drone_pos, m.drone_quat)
        self._yaw = yaw_of(m.drone_quat)
        state = measured_landing_state(self._template, m)
        obs, x0, ended = jax.device_get(self._reading(state))
        self._ended = np.asarray(ended)
        self._record = {
            "drone_pos": np.asarray(m.drone_pos),
            "drone_quat": np.asarray(m.drone_quat),
            "drone_vel": np.asarray(m.drone_vel),
            "rover_pos": np.asarray(m.rover_pos),
            "rover_heading": np.asarray(m.rover_heading),
            "pose_age_s": np.asarray(age),
        }
        return Reading(
            obs={a: np.asarray(v[0]) for a, v in obs.items()},
            mpc_x0={a: np.asarray(v[0]) for a, v in x0.items()},
            age_s=age,
        )

    def send(self, commands: dict[str, np.ndarray]) -> None:
        sp = self.setpoints(commands["drone"], self._yaw)
        self.link.send_setpoint(sp)
        self.sent.append([sp.roll_deg, sp.pitch_deg, sp.yawrate_deg_s, float(sp.thrust)])
        self._record["setpoint"] = np.asarray(self.sent[-1])
        self._thrusts.append(float(commands["drone"][3]))
        if self.rover_sink is not None and "rover" in commands:
            self.rover_sink(np.asarray(commands["rover"]))
        self._ticks += 1

    def finished(self) -> bool:
        if self._ended is not None and self._ended.any():
            names = ("landed", "crashed", "out_of_bounds")
            self.outcome = {"result": names[int(np.argmax(self._ended))], "steps": self._ticks}
            return True
        if self._ticks >= self.max_steps:
            self.outcome = {"result": "timeout", "steps": self._ticks}
            return True
        return False

    def hover_thrust_n(self) -> float:
        """The thrust the descent starts from (see :class:`Failsafe`), N."""
        fs = self.failsafe_settings
        window = self._thrusts[-fs.hover_window :]
        if window:
            return float(np.mean(window))
        if fs.hover_thrust_n is not None:
            return fs.hover_thrust_n
        return self.env.cfg.drone_mass * GRAVITY

    def descend(self) -> None:
        """The controlled descent, then motors off (:class:`Failsafe`)."""
        fs = self.failsafe_settings
        thrust = thrust_to_pwm(fs.descent_fraction * self.hover_thrust_n())
        for _ in range(int(round(fs.descent_s / self.period_s))):
            poses, age = self._fresh()
            if age <= self.period_s * 5:
                drone = poses[self.bodies[0]]
                self.link.send_pose(drone.pos, drone.quat)
            self.link.send_setpoint(Setpoint(0.0, 0.0, 0.0, thrust))
            self.sleep(self.period_s)
        self.link.stop()

    def stop(self) -> None:
        """A landing or a crash stops the motors at once; otherwise descend first."""
        if self.outcome is not None and self.outcome["result"] in ("landed", "crashed"):
            self.link.stop()
        else:
            self.descend()

    def failsafe(self, reason: str) -> None:
        self.outcome = {"result": "failsafe", "reason": reason, "steps": self._ticks}
        self.descend()

    def record(self) -> dict[str, np.ndarray]:
        """The measured kinematics and the setpoint of the tick."""
        return self._record
