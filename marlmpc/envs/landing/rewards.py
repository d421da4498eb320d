"""Reward terms of the landing task, exactly the paper's Table 3.

Every term is an (n,) array (already carrying its sign and coefficient) in
:func:`reward_terms`; the drone receives the sum of the team and drone terms, the rover the
sum of the team and rover terms (:func:`agent_rewards`). Distances use the frame after the
step (t) and the distances stored from the previous step (t - 1); the corridor gate
sigma_c = sigmoid((r_corr - d_xy^t) / w). Command changes (the smoothness terms) are taken
between the physical commands applied at t - 1 and t (drone rad and N, rover m/s and
rad/s), as in the authors' published runs; Table 3 does not state the units.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from marlmpc.envs.landing.config import LandingConfig
from marlmpc.envs.landing.events import LandingEvents
from marlmpc.envs.landing.observations import LandingFrame

Array = jax.Array

TEAM_TERMS = ("xy_progress", "z_progress", "landing_bonus")
DRONE_TERMS = (
    "crash",
    "boundary",
    "descent_speed",
    "altitude_hold",
    "velocity",
    "xy_corridor_velocity",
    "attitude",
    "thrust_smoothness",
    "rpy_smoothness",
)
ROVER_TERMS = (
    "rover_stillness",
    "rover_yaw_rate",
    "rover_lateral",
    "rover_vx_smoothness",
    "rover_vy_smoothness",
    "rover_omega_smoothness",
    "rover_boundary",
)
ALL_TERMS = TEAM_TERMS + DRONE_TERMS + ROVER_TERMS


def corridor_gate(d_xy: Array, cfg: LandingConfig) -> Array:
    """sigma_c = sigmoid((r_corr - d_xy) / w), (n,)."""
    r = cfg.rewards
    return jax.nn.sigmoid((r.corridor_radius - d_xy) / r.corridor_width)


def reward_terms(
    f: LandingFrame,
    prev_d_xy: Array,
    prev_d_z: Array,
    events: LandingEvents,
    drone_cmd: Array,
    prev_drone_cmd: Array,
    rover_cmd: Array,
    prev_rover_cmd: Array,
    cfg: LandingConfig,
    zone_radius: Array | float,
) -> dict[str, Array]:
    """All Table 3 terms, {name: (n,)}.

    Args:
        f: frame after the step.
        prev_d_xy, prev_d_z: (n,) d_xy and d_z before the step, m.
        events: events of ``f``.
        drone_cmd, prev_drone_cmd: (n, 4) physical [roll, pitch, yaw (rad), thrust (N)]
            commands applied at t and t - 1.
        rover_cmd, prev_rover_cmd: (n, 3) [vx, vy (m/s), omega (rad/s)] commands at t, t - 1.
        zone_radius: r_lz of the current level, m.
    """
    r = cfg.rewards
    d_xy, d_z = f.d_xy, f.d_z
    gate = corridor_gate(d_xy, cfg)
    vel = f.drone_vel
    landed = events.landed.astype(vel.dtype)
    rel_speed = jnp.linalg.norm(f.rel_vel, axis=-1)
    precision = jnp.maximum(1.0 - d_xy / zone_radius, 0.0)
    v_desc = jnp.maximum(-vel[:, 2], 0.0)
    speed = jnp.linalg.norm(vel, axis=-1)
    d_drone = drone_cmd - prev_drone_cmd
    d_rover = rover_cmd - prev_rover_cmd
    rover_v = f.rover_body_vel
    return {
        "xy_progress": r.progress * (prev_d_xy - d_xy),
        "z_progress": r.progress * gate * (prev_d_z - d_z),
        "landing_bonus": landed
        * (r.landing_bonus - r.landing_rel_speed * rel_speed + r.landing_precision * precision),
        "crash": r.crash * events.crashed.astype(vel.dtype),
        "boundary": r.boundary * events.out_of_bounds.astype(vel.dtype),
        "descent_speed": -r.descent_speed * gate * jnp.maximum(v_desc - r.v_max, 0.0) ** 2,
        "altitude_hold": -r.altitude_hold * (1.0 - gate) * (r.z_cruise - f.drone_pos[:, 2]) ** 2,
        "velocity": -r.velocity * jnp.maximum(speed - r.v_max_drone, 0.0) ** 2,
        "xy_corridor_velocity": -r.corridor_velocity * gate * jnp.sum(vel[:, :2] ** 2, axis=-1),
        "attitude": -r.attitude * jnp.sum(f.drone_rpy[:, :2] ** 2, axis=-1),
        "thrust_smoothness": -r.thrust_smoothness * d_drone[:, 3] ** 2,
        "rpy_smoothness": -r.rpy_smoothness * jnp.sum(d_drone[:, :3] ** 2, axis=-1),
        "rover_stillness": -r.rover_stillness * gate * jnp.sum(rover_v[:, :2] ** 2, axis=-1),
        "rover_yaw_rate": -r.rover_yaw_rate * gate * rover_v[:, 2] ** 2,
        "rover_lateral": -r.rover_lateral
        * (rover_v[:, 1] ** 2 + jnp.maximum(-rover_v[:, 0], 0.0) ** 2),
        "rover_vx_smoothness": -r.rover_vx_smoothness * d_rover[:, 0] ** 2,
        "rover_vy_smoothness": -r.rover_vy_smoothness * d_rover[:, 1] ** 2,
        "rover_omega_smoothness": -r.rover_omega_smoothness * d_rover[:, 2] ** 2,
        "rover_boundary": -r.rover_boundary * events.rover_at_edge.astype(vel.dtype),
    }


def agent_rewards(terms: dict[str, Array]) -> tuple[Array, Array]:
    """(drone, rover) rewards (n,): team + drone terms, team + rover terms."""
    team = sum(terms[k] for k in TEAM_TERMS)
    drone = team + sum(terms[k] for k in DRONE_TERMS)
    rover = team + sum(terms[k] for k in ROVER_TERMS)
    return drone, rover
