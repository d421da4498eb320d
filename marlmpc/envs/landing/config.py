"""Settings of the drone-on-rover landing environment: geometry, event thresholds, reward
coefficients (paper Table 3) and the curriculum levels (paper Table 4).

Everything here is fixed when the env is built, except the level table, which is data: the
env picks a row with the traced level in its state, so changing the level never recompiles.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import jax.numpy as jnp
from flax import struct

from marlmpc.dynamics.quadrotor import DRONE, NOMINAL_MASS_KG


@dataclass(frozen=True)
class LandingRewardConfig:
    """Coefficients and constants of the paper's Table 3 (signs as in the table).

    Attributes:
        progress: c_prog, weight of the xy and gated z distance progress (team).
        landing_bonus: r_land, paid once on a landing (team).
        landing_rel_speed: c_lv, landing bonus reduction per m/s of |v_rel| (team).
        landing_precision: c_prec, bonus times max(1 - d_xy / r_lz, 0) (team).
        crash: r_crash, drone-only, on a crash (negative).
        boundary: r_bnd, drone-only, on leaving the arena (negative).
        descent_speed: c_desc, on sigma_c max(v_desc - v_max, 0)^2.
        altitude_hold: c_alt, on (1 - sigma_c)(z_cruise - z_d)^2.
        velocity: c_v, on max(|v_d| - v_max^d, 0)^2.
        corridor_velocity: c_xy, on sigma_c |v_d,xy|^2.
        attitude: c_Phi, on roll^2 + pitch^2 (rad^2).
        thrust_smoothness: c_dT, on the squared change of the thrust command (N^2).
        rpy_smoothness: c_drpy, on the squared change of the [roll, pitch, yaw] command
            (rad^2). Table 3 gives no units; the authors' runs charge physical commands,
            which over their action box costs about 0.11 per step at the initial noise.
        rover_stillness: c_still, on sigma_c v_r^2 (rover body speed).
        rover_yaw_rate: c_omega, on sigma_c omega_r^2.
        rover_lateral: c_lat, on v_y,r^2 + max(-v_x,r, 0)^2.
        rover_vx_smoothness: c_dvx, on the squared change of the vx command (m^2/s^2).
        rover_vy_smoothness: c_dvy, on the squared change of the vy command (m^2/s^2).
        rover_omega_smoothness: c_domega, on the squared change of the omega command
            (rad^2/s^2).
        rover_boundary: c_rb, per step with the rover at the arena edge.
        v_max: descent speed above which the descent penalty starts, m/s.
        v_max_drone: drone speed above which the velocity penalty starts, m/s.
        z_cruise: altitude (m) the drone should hold outside the corridor.
        corridor_radius: r_corr of the gate sigma_c = sigmoid((r_corr - d_xy) / w), m.
        corridor_width: w of the gate, m.
    """

    progress: float = 10.0
    landing_bonus: float = 100.0
    landing_rel_speed: float = 2.0
    landing_precision: float = 10.0
    crash: float = -50.0
    boundary: float = -50.0
    descent_speed: float = 2.0
    altitude_hold: float = 0.3
    velocity: float = 2.0
    corridor_velocity: float = 5.0
    attitude: float = 0.01
    thrust_smoothness: float = 3.0
    rpy_smoothness: float = 5.0
    rover_stillness: float = 0.5
    rover_yaw_rate: float = 0.5
    rover_lateral: float = 0.2
    rover_vx_smoothness: float = 0.03
    rover_vy_smoothness: float = 0.03
    rover_omega_smoothness: float = 0.001
    rover_boundary: float = 1.0
    v_max: float = 0.3
    v_max_drone: float = 0.6
    z_cruise: float = 1.0
    corridor_radius: float = 0.3
    corridor_width: float = 0.1


@dataclass(frozen=True)
class LandingConfig:
    """Keyword overrides of ``make("landing", ...)``.

    Defaults are the paper's Tables 3 and 4 and, where it is silent, the authors' published
    run (action box, success tolerances, arena, rover spawn and disturbances; see
    ``docs/fidelity.md``).

    Frames: world z up, floor at z = 0. The pad is a disc of radius ``pad_radius`` whose
    surface is at height ``pad_height`` (h_r), centred above the rover's (x, y); it moves
    with the rover.

    Attributes:
        n_worlds: parallel worlds.
        level: curriculum level the env starts at (1-based, Table 4).
        drone: crazyflow drone model (``cf2x_T350``; ``cf21B_500`` is the brushless Crazyflie).
        drone_mass: nominal drone mass in kg (the simulator's).
        sim_freq: physics rate in Hz (drone and rover).
        control_freq: agent decision rate in Hz.
        attitude_freq: rate of crazyflow's inner Mellinger attitude controller in Hz.
        episode_seconds: time limit in s; reaching it truncates the episode.
        drone_tilt_limit: drone roll and pitch command box +-this, rad.
        drone_yaw_limit: drone yaw command box +-this, rad.
        drone_thrust_range: drone collective thrust command box, N (the motors' range).
        pad_height: h_r, height of the landing pad surface above the floor, m.
        pad_radius: radius of the landing pad, m (the authors' square pad has half-width
            0.127 m).
        contact_height: the drone touches the pad when its centre is at most this far above
            the pad surface (or below it), m.
        crash_height: the drone crashed when its centre is below this height anywhere, m
            (the authors: half the pad height).
        landing_max_rel_xy_speed: a landing needs a horizontal drone-minus-pad speed below
            this, m/s.
        landing_max_tilt: a landing needs |roll| and |pitch| below this, rad.
        arena_half_size: drone out of bounds when |x| or |y| exceeds it, m.
        arena_max_height: drone out of bounds above this height, m.
        rover_arena_half_size: the rover is held inside |x|, |y| <= this; touching it is the
            "rover at edge" event, m.
        randomize: draw mass, inertia and disturbances from the level's sigmas (off for
            evaluation).
        disturbance_theta: mean-reversion rate (1/s) of the Ornstein-Uhlenbeck disturbance
            force and torque on the drone (levels with sigma_force > 0).
        success_threshold: landing rate at which the curriculum advances (the authors: 0.65).
        rewards: reward coefficients (Table 3); a mapping of field overrides is accepted too
            (as from a preset's ``env_kwargs``).
    """

    n_worlds: int = 128
    level: int = 1
    drone: str = DRONE
    drone_mass: float = NOMINAL_MASS_KG
    sim_freq: int = 500
    control_freq: int = 50
    attitude_freq: int = 500
    episode_seconds: float = 25.0
    drone_tilt_limit: float = 0.1
    drone_yaw_limit: float = 0.001
    drone_thrust_range: tuple[float, float] = (0.076905, 0.72)
    pad_height: float = 0.216
    pad_radius: float = 0.127
    contact_height: float = 0.03
    crash_height: float = 0.1065
    landing_max_rel_xy_speed: float = 0.1
    landing_max_tilt: float = 0.05
    arena_half_size: float = 7.5
    arena_max_height: float = 3.0
    rover_arena_half_size: float = 7.5
    randomize: bool = True
    disturbance_theta: float = 0.5
    success_threshold: float = 0.65
    rewards: LandingRewardConfig = field(default_factory=LandingRewardConfig)

    def __post_init__(self) -> None:
        if isinstance(self.rewards, dict):
            object.__setattr__(self, "rewards", LandingRewardConfig(**self.rewards))
        positive = (
            "n_worlds",
            "sim_freq",
            "control_freq",
            "episode_seconds",
            "pad_radius",
            "contact_height",
            "arena_half_size",
            "arena_max_height",
            "rover_arena_half_size",
            "drone_tilt_limit",
            "drone_yaw_limit",
        )
        for name in positive:
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)!r}")
        if float(LEVELS.landing_zone_radius.max()) > self.pad_radius:
            raise ValueError(
                f"the levels' landing zone radii exceed pad_radius {self.pad_radius} m"
            )
        if not 1 <= self.level <= len(LEVELS.spawn_dxy):
            raise ValueError(f"level must be in 1..{len(LEVELS.spawn_dxy)}, got {self.level}")
        if self.sim_freq % self.control_freq:
            raise ValueError(f"sim_freq {self.sim_freq} is not a multiple of {self.control_freq}")
        lo, hi = self.drone_thrust_range
        if not 0 < lo < hi:
            raise ValueError(f"drone_thrust_range must be 0 < low < high N, got {(lo, hi)}")

    @property
    def dt(self) -> float:
        """Control period in s."""
        return 1.0 / self.control_freq

    @property
    def max_steps(self) -> int:
        """Control steps per episode at the time limit."""
        return round(self.episode_seconds * self.control_freq)

    def drone_action_box(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """(low, high) physical drone commands [roll, pitch, yaw (rad), thrust (N)] of
        actions -1 and +1."""
        a, y = self.drone_tilt_limit, self.drone_yaw_limit
        lo, hi = self.drone_thrust_range
        return (-a, -a, -y, lo), (a, a, y, hi)


@struct.dataclass
class LandingLevels:
    """Table 4 as data (with the published run's tolerances): one row per level.

    Attributes:
        spawn_dxy: the drone spawns uniformly in |x|, |y| <= spawn_dxy (world frame), m.
        spawn_z_low, spawn_z_high: drone spawn height range above the floor, m.
        rover_spawn_xy: the rover spawns uniformly in |x|, |y| <= this, heading uniform, m.
        rover_v_max: the rover starts with body velocities vx, vy uniform in +-v_max (m/s)
            and yaw rate in +-5 v_max (rad/s); 0 = at rest ("stationary"). Its commands are
            never limited by the level.
        landing_zone_radius: r_lz, a landing must touch down within this horizontal
            distance of the pad centre, m.
        landing_max_descent_speed: a landing needs a sink rate below this, m/s.
        sigma_mass: std of the drone mass draw, kg.
        sigma_inertia: std of each diagonal inertia entry, kg m^2.
        sigma_force: stationary std of each Ornstein-Uhlenbeck disturbance force, N.
        sigma_torque: stationary std of each disturbance torque, N m.
    """

    spawn_dxy: jnp.ndarray
    spawn_z_low: jnp.ndarray
    spawn_z_high: jnp.ndarray
    rover_spawn_xy: jnp.ndarray
    rover_v_max: jnp.ndarray
    landing_zone_radius: jnp.ndarray
    landing_max_descent_speed: jnp.ndarray
    sigma_mass: jnp.ndarray
    sigma_inertia: jnp.ndarray
    sigma_force: jnp.ndarray
    sigma_torque: jnp.ndarray


def _levels() -> LandingLevels:
    f = jnp.float32
    return LandingLevels(
        spawn_dxy=jnp.asarray([0.5, 1.0, 1.5, 2.5, 3.5, 4.5], f),
        spawn_z_low=jnp.asarray([0.5, 0.5, 0.5, 0.5, 0.5, 0.5], f),
        spawn_z_high=jnp.asarray([1.0, 1.5, 1.5, 1.5, 1.5, 2.0], f),
        rover_spawn_xy=jnp.asarray([0.3, 0.5, 0.5, 0.7, 1.0, 2.0], f),
        rover_v_max=jnp.asarray([0.0, 0.3, 0.6, 0.9, 0.9, 1.0], f),
        landing_zone_radius=jnp.asarray([0.10, 0.09, 0.08, 0.07, 0.06, 0.05], f),
        landing_max_descent_speed=jnp.asarray([0.08, 0.08, 0.08, 0.08, 0.05, 0.05], f),
        sigma_mass=jnp.asarray([0.0, 0.0, 0.0, 2.0, 2.0, 5.0], f) * 1e-3,
        sigma_inertia=jnp.asarray([0.0, 0.0, 0.0, 1.0, 1.0, 1.0], f) * 1e-6,
        sigma_force=jnp.asarray([0.0, 0.0, 0.0, 5.0, 5.0, 5.0], f) * 1e-3,
        sigma_torque=jnp.asarray([0.0, 0.0, 0.0, 50.0, 50.0, 50.0], f) * 1e-6,
    )


LEVELS = _levels()
"""The six curriculum levels of Table 4."""
