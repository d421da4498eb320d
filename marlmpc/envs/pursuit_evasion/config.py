"""Settings of the pursuit-evasion environment and its curriculum (paper Tables 1 and 2).

Drone order everywhere in this environment: index 0, 1 = evaders, 2, 3 = pursuers.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
from flax import struct

from marlmpc.dynamics.quadrotor import NOMINAL_MASS_KG
from marlmpc.envs.drone_world import GRAVITY

Array = jax.Array
Vec3 = tuple[float, float, float]


DRAWS = ("mass", "inertia", "force", "torque")
"""The randomized quantities of Table 2, each drawn with the level's ``sigma_<name>``."""


@struct.dataclass
class PursuitEvasionLevels:
    """Table 2 as arrays, one row per level (leading axis n_levels); SI units.

    Attributes:
        pursuer_spawn_xy: half-width of the pursuers' spawn boxes in x and y, m.
        pursuer_spawn_z: half-height of the pursuers' spawn boxes, m.
        evader_collision: d_ee, evader-evader collision distance, m.
        pursuer_collision: d_pp = d_pe, pursuer-pursuer collision and capture distance, m.
        sigma_mass: mass randomization std, kg.
        sigma_inertia: inertia (diagonal entries) randomization std, kg m^2.
        sigma_force: disturbance force std per component, N.
        sigma_torque: disturbance torque std per component, N m.
        evader_spawn: half-width of the evaders' spawn boxes (all axes), m.
    """

    pursuer_spawn_xy: Array
    pursuer_spawn_z: Array
    evader_collision: Array
    pursuer_collision: Array
    sigma_mass: Array
    sigma_inertia: Array
    sigma_force: Array
    sigma_torque: Array
    evader_spawn: Array


def paper_levels() -> PursuitEvasionLevels:
    """The ten levels of the paper's Table 2 (converted from g, 1e-6 kg m^2, mN, uN m)."""

    def col(*values: float, scale: float = 1.0) -> Array:
        return jnp.asarray(values, jnp.float32) * scale

    return PursuitEvasionLevels(
        pursuer_spawn_xy=col(0.10, 0.25, 0.35, 0.40, 0.40, 0.40, 0.50, 0.50, 0.50, 0.50),
        pursuer_spawn_z=col(0.10, 0.25, 0.35, 0.40, 0.40, 0.40, 0.40, 0.40, 0.40, 0.40),
        evader_collision=col(0.20, 0.30, 0.30, 0.30, 0.30, 0.30, 0.30, 0.30, 0.20, 0.20),
        pursuer_collision=col(0.50, 0.40, 0.40, 0.40, 0.40, 0.40, 0.35, 0.30, 0.20, 0.20),
        sigma_mass=col(0, 0, 0, 1.0, 2.0, 2.0, 2.0, 2.0, 2.0, 2.0, scale=1e-3),
        sigma_inertia=col(0, 0, 0, 0.5, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, scale=1e-6),
        sigma_force=col(0, 0, 0, 0, 0, 5.0, 5.0, 5.0, 5.0, 5.0, scale=1e-3),
        sigma_torque=col(0, 0, 0, 0, 0, 50.0, 50.0, 50.0, 50.0, 50.0, scale=1e-6),
        evader_spawn=col(0, 0, 0, 0, 0, 0, 0, 0, 0, 0.1),
    )


def drawn_levels(levels: PursuitEvasionLevels, draws: tuple[str, ...]) -> PursuitEvasionLevels:
    """``levels`` with the sigma of every quantity in ``DRAWS`` but ``draws`` set to 0."""
    off = {f"sigma_{n}": jnp.zeros_like(getattr(levels, f"sigma_{n}")) for n in DRAWS}
    return levels.replace(**{k: v for k, v in off.items() if k.removeprefix("sigma_") not in draws})


@dataclass(frozen=True)
class PursuitEvasionConfig:
    """Pursuit-evasion settings; ``make("pursuit_evasion", **fields)`` overrides any of them.

    Defaults are the paper's Tables 1 and 2 and, where the paper is silent, the authors'
    published run (action box, units, pursuer gains, spawn points, geofence; see
    ``docs/fidelity.md``).
    """

    n_worlds: int = 128
    """Parallel worlds."""
    level: int = 1
    """Curriculum level (1-10) that ``reset`` starts at; ``set_level`` changes it later."""
    episode_seconds: float = 20.0
    """Time limit of an episode in s (1000 steps at 50 Hz); reaching it is not an evader win."""
    control_freq: int = 50
    """Agent (and pursuer-law) command frequency in Hz."""
    sim_freq: int = 500
    """first_principles physics frequency in Hz."""
    attitude_freq: int = 500
    """Inner Mellinger attitude-controller frequency in Hz (the firmware's rate; evaders and
    pursuers command attitude at ``control_freq``)."""
    nominal_mass: float = NOMINAL_MASS_KG
    """Nominal drone mass in kg (also the mass the action box, hover penalty and pursuer law
    assume)."""
    randomize: bool = True
    """Draw mass, inertia and disturbances from the level's sigmas; False: nominal, none."""
    draws: tuple[str, ...] = DRAWS
    """Which of the level's draws ``randomize`` makes, any of ``DRAWS`` (mass, inertia,
    force, torque); the others keep the nominal mass and inertia, or no disturbance."""
    evader_mass: tuple[float, float] | None = None
    """Evaluation override: simulated masses (kg) of evader 0 and 1 (only the simulator's;
    MPC models keep the nominal mass). Overrides the mass draw of the evaders."""
    evader_tilt_limit: float = 0.2
    """Evader roll and pitch command box +-this, rad (action -1/+1)."""
    evader_yaw_limit: float = 0.1
    """Evader yaw command box +-this, rad (an absolute attitude set point)."""
    evader_thrust_range: tuple[float, float] = (0.5, 1.5)
    """Evader collective thrust command box as multiples of nominal m g."""
    evader_spawn: tuple[Vec3, Vec3] = ((0.0, -0.5, 1.0), (0.0, 0.5, 1.0))
    """Nominal evader positions in m (centres of their spawn boxes)."""
    pursuer_spawn: tuple[Vec3, Vec3] = ((3.0, -0.25, 1.0), (3.0, 0.25, 1.0))
    """Nominal pursuer positions in m (centres of their spawn boxes)."""
    random_targets: bool = True
    """Each episode assigns the pursuers a random permutation of the evaders as targets
    (False: pursuer i chases evader i)."""
    spawn_check: bool = False
    """Redraw spawns until teammates start farther apart than their collision distance plus
    ``spawn_margin`` (as the paper describes). The published runs never checked: at level 1
    the pursuers then start inside their collision distance in about 44 % of episodes (free
    evader wins)."""
    spawn_margin: float = 0.1
    """Margin (m) of the spawn check."""
    spawn_tries: int = 8
    """Candidate spawns drawn per world in each round of the spawn check (rounds repeat until
    every world has a passing one; see ``env.SPAWN_ROUNDS``)."""
    geofence_low: Vec3 = (-5.0, -5.0, 0.5)
    """Lower corner of the geofence box in m: an evader below its floor hit the ground, one
    outside any other side left the geofence; both die."""
    geofence_high: Vec3 = (5.0, 5.0, 2.0)
    """Upper corner of the geofence box in m."""
    # Pursuer law (pursuer_law.py).
    pursuer_nav_constant: float = 5.0
    """N, proportional-navigation gain."""
    pursuer_los_gain: float = 3.0
    """K_v, line-of-sight speed gain in 1/s."""
    pursuer_los_speed: float = 0.75
    """V_min, closing speed (m/s) the line-of-sight term keeps up."""
    pursuer_max_tilt: float = 0.2
    """Pursuer roll/pitch command limit in rad."""
    pursuer_max_yaw: float = 0.1
    """Pursuer yaw command limit in rad."""
    pursuer_thrust_range: tuple[float, float] = (0.5, 1.5)
    """Pursuer thrust command range as multiples of m g."""
    # Table 1 rewards; the team reward is their sum divided by n_pairs.
    capture_reward: float = -5.0
    """Per captured evader."""
    evader_collision_reward: float = -5.0
    """Per colliding evader pair (both die; team: -5 / n_pairs)."""
    pursuer_collision_reward: float = 30.0
    """Per colliding pursuer pair (both die; team: 30 / n_pairs)."""
    closing_velocity_coef: float = 1.0
    """Times the closing speed max(-(v_1 - v_2) . r_12 / |r_12|, 0) (m/s) of a colliding
    pursuer pair, on the collision step."""
    boundary_reward: float = -5.0
    """Per evader that hit the ground or left the geofence."""
    proximity_coef: float = 0.3
    """Times exp(-proximity_decay |p_p1 - p_p2|), every step, dead pursuers included."""
    proximity_decay: float = 2.5
    """lambda of the proximity term in 1/m."""
    attitude_coef: float = 0.01
    """Penalty times |[roll, pitch, yaw]| (rad, the evader's attitude) per live evader."""
    velocity_coef: float = 0.03
    """Penalty times |v|^2 (m^2/s^2) per live evader."""
    hover_thrust_coef: float = 0.5
    """Penalty times (T - m g)^2 (N^2, commanded thrust, nominal m) per live evader."""
    thrust_smoothness_coef: float = 5.0
    """Penalty times (T - T_prev)^2 (N^2, commanded thrust) per live evader."""
    control_smoothness_coef: float = 1.0
    """Penalty times |rpy_cmd - rpy_cmd,prev|^2 (rad^2, commanded attitude) per live evader."""
    n_pairs: int = 2
    """N_pairs, the normalization of the team reward."""
    success_threshold: float = 0.7
    """Evader win rate at which the curriculum advances."""

    def __post_init__(self):
        if self.n_worlds < 1:
            raise ValueError(f"n_worlds must be at least 1, got {self.n_worlds}")
        if not 1 <= self.level <= 10:
            raise ValueError(f"level must be in 1..10 (Table 2), got {self.level}")
        if self.evader_mass is not None and (
            len(self.evader_mass) != 2 or min(self.evader_mass) <= 0
        ):
            raise ValueError(
                f"evader_mass must be two positive masses in kg, got {self.evader_mass}"
            )
        if any(lo >= hi for lo, hi in zip(self.geofence_low, self.geofence_high, strict=True)):
            raise ValueError(
                f"geofence_low {self.geofence_low} must lie below {self.geofence_high}"
            )
        unknown = sorted(set(self.draws) - set(DRAWS))
        if unknown:
            raise ValueError(f"draws: unknown {unknown}; choose from {list(DRAWS)}")
        if self.spawn_tries < 1:
            raise ValueError(f"spawn_tries must be at least 1, got {self.spawn_tries}")
        lo, hi = self.evader_thrust_range
        if not 0 < lo < hi:
            raise ValueError(f"evader_thrust_range must be 0 < low < high, got {(lo, hi)}")
        if not (self.evader_tilt_limit > 0 and self.evader_yaw_limit > 0):
            raise ValueError("evader_tilt_limit and evader_yaw_limit must be positive (rad)")

    @property
    def episode_steps(self) -> int:
        """Steps in one episode."""
        return int(round(self.episode_seconds * self.control_freq))

    def evader_action_box(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """(low, high) physical evader commands [roll, pitch, yaw (rad), thrust (N)] of
        actions -1 and +1."""
        a, y = self.evader_tilt_limit, self.evader_yaw_limit
        weight = self.nominal_mass * GRAVITY
        lo, hi = self.evader_thrust_range
        return (-a, -a, -y, lo * weight), (a, a, y, hi * weight)
