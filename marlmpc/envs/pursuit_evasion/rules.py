"""Death rules, outcomes and Table 1 rewards of pursuit-evasion, as pure array functions.

Drone order: 0, 1 = evaders, 2, 3 = pursuers. Shapes: N worlds; ``pos``/``vel`` (N, 4, 3)
in m and m/s; ``alive`` (N, 4) bool. Each function looks only at its arguments, so the tests
check them on crafted states.

As in the authors' published runs, every rule is evaluated at once on the positions after
the step and on who was alive before it: one evader may be captured and leave the geofence
in the same step, and each cause is counted (and rewarded) separately.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from marlmpc.envs.pursuit_evasion.config import PursuitEvasionConfig

Array = jax.Array
N_EVADERS = 2
N_PURSUERS = 2


@struct.dataclass
class Deaths:
    """What killed whom during one step, for drones alive before it (all bool).

    Causes are not exclusive (all rules see the same positions).

    Attributes:
        captured: (N, 2) evader within the capture distance of a live pursuer.
        evader_collision: (N, 2) evader within d_ee of its live teammate.
        ground: (N, 2) evader below the geofence floor.
        geofence: (N, 2) evader outside any other side of the geofence box.
        capturing: (N, 2) pursuer that captured an evader (it dies too).
        pursuer_collision: (N, 2) pursuer within d_pp of its live teammate.
        alive: (N, 4) who is alive after the step.
    """

    captured: Array
    evader_collision: Array
    ground: Array
    geofence: Array
    capturing: Array
    pursuer_collision: Array
    alive: Array


def pairwise_distance(a: Array, b: Array) -> Array:
    """(N, A, B) distances between (N, A, 3) and (N, B, 3) points."""
    return jnp.linalg.norm(a[:, :, None, :] - b[:, None, :, :], axis=-1)


def apply_death_rules(
    cfg: PursuitEvasionConfig,
    pos: Array,
    alive: Array,
    capture_distance: Array,
    evader_collision_distance: Array,
) -> Deaths:
    """Evaluate every death rule on the positions after a step.

    Args:
        pos: (N, 4, 3) positions after the step.
        alive: (N, 4) alive before the step; dead drones take part in no rule.
        capture_distance: d_pe = d_pp in m (scalar or (N,)).
        evader_collision_distance: d_ee in m (scalar or (N,)).
    """
    e_pos, p_pos = pos[:, :N_EVADERS], pos[:, N_EVADERS:]
    e_alive, p_alive = alive[:, :N_EVADERS], alive[:, N_EVADERS:]
    d_pe = jnp.broadcast_to(capture_distance, pos.shape[:1])[:, None, None]
    d_ee = jnp.broadcast_to(evader_collision_distance, pos.shape[:1])[:, None]

    near = pairwise_distance(e_pos, p_pos) < d_pe
    near &= e_alive[:, :, None] & p_alive[:, None, :]
    captured = near.any(axis=2)
    capturing = near.any(axis=1)

    ee = (jnp.linalg.norm(e_pos[:, 0] - e_pos[:, 1], axis=-1)[:, None] < d_ee) & e_alive.all(
        axis=1, keepdims=True
    )
    evader_collision = jnp.broadcast_to(ee, e_alive.shape)
    low = jnp.asarray(cfg.geofence_low, pos.dtype)
    high = jnp.asarray(cfg.geofence_high, pos.dtype)
    ground = (e_pos[..., 2] < low[2]) & e_alive
    outside = (e_pos[..., :2] < low[:2]).any(axis=-1) | (e_pos > high).any(axis=-1)
    geofence = outside & e_alive & ~ground

    pp = jnp.linalg.norm(p_pos[:, 0] - p_pos[:, 1], axis=-1)[:, None] < d_pe[:, 0]
    pursuer_collision = jnp.broadcast_to(pp & p_alive.all(axis=1, keepdims=True), p_alive.shape)

    e_dead = captured | evader_collision | ground | geofence
    p_dead = capturing | pursuer_collision
    new_alive = alive & ~jnp.concatenate([e_dead, p_dead], axis=1)
    return Deaths(
        captured=captured,
        evader_collision=evader_collision,
        ground=ground,
        geofence=geofence,
        capturing=capturing,
        pursuer_collision=pursuer_collision,
        alive=new_alive,
    )


def outcome(alive: Array) -> tuple[Array, Array]:
    """(evader_win, pursuer_win), each (N,) bool, from who is alive after the step.

    Pursuers win once every evader is dead, even if every pursuer is dead too; evaders win
    when every pursuer is dead and at least one evader lives.
    """
    pursuer_win = ~alive[:, :N_EVADERS].any(axis=1)
    evader_win = ~alive[:, N_EVADERS:].any(axis=1) & ~pursuer_win
    return evader_win, pursuer_win


def reward_terms(
    cfg: PursuitEvasionConfig,
    deaths: Deaths,
    alive: Array,
    pos: Array,
    vel: Array,
    evader_rpy: Array,
    cmd: Array,
    prev_cmd: Array,
) -> dict[str, Array]:
    """Table 1 terms of the shared evader reward, each (N,), signed and divided by n_pairs.

    Event scaling (team values with n_pairs = 2): a captured evader -2.5, an evader that hit
    the ground or left the geofence -2.5, a colliding evader pair -2.5, a colliding pursuer
    pair +15 plus half its closing speed (m/s). The proximity term counts every step, dead
    pursuers included. Penalties sum over evaders alive before the step and use physical
    commands: attitude |rpy| (rad), velocity |v|^2 (m^2/s^2), hover (T - m g)^2 (N^2,
    nominal m), thrust smoothness (T - T_prev)^2 (N^2), control smoothness
    |rpy_cmd - rpy_cmd,prev|^2 (rad^2).

    Args:
        deaths: this step's deaths.
        alive: (N, 4) alive before the step ("active agents").
        pos, vel: (N, 4, 3) after the step.
        evader_rpy: (N, 2, 3) evader Euler angles after the step, rad.
        cmd, prev_cmd: (N, 2, 4) the evaders' physical commands [roll, pitch, yaw (rad),
            thrust (N)] of this and the previous step.
    """
    e_alive = alive[:, :N_EVADERS].astype(pos.dtype)
    p_pos, p_vel = pos[:, N_EVADERS:], vel[:, N_EVADERS:]
    count = lambda flags: flags.sum(axis=1).astype(pos.dtype)  # noqa: E731

    pp_collided = deaths.pursuer_collision.any(axis=1).astype(pos.dtype)
    ee_collided = deaths.evader_collision.any(axis=1).astype(pos.dtype)
    r = p_pos[:, 0] - p_pos[:, 1]
    r_hat = r / jnp.maximum(jnp.linalg.norm(r, axis=-1, keepdims=True), 1e-6)
    closing = jnp.maximum(-jnp.sum((p_vel[:, 0] - p_vel[:, 1]) * r_hat, axis=-1), 0.0)
    proximity = jnp.exp(-cfg.proximity_decay * jnp.linalg.norm(r, axis=-1))

    e_vel = vel[:, :N_EVADERS]
    d_cmd = cmd - prev_cmd
    hover = cfg.nominal_mass * 9.81
    per_evader = {
        "attitude": cfg.attitude_coef * jnp.linalg.norm(evader_rpy, axis=-1),
        "velocity": cfg.velocity_coef * jnp.sum(e_vel * e_vel, axis=-1),
        "hover_thrust": cfg.hover_thrust_coef * (cmd[..., 3] - hover) ** 2,
        "thrust_smoothness": cfg.thrust_smoothness_coef * d_cmd[..., 3] ** 2,
        "control_smoothness": cfg.control_smoothness_coef * jnp.sum(d_cmd[..., :3] ** 2, -1),
    }
    terms = {
        "capture": cfg.capture_reward * count(deaths.captured),
        "evader_collision": cfg.evader_collision_reward * ee_collided,
        "pursuer_collision": cfg.pursuer_collision_reward * pp_collided,
        "closing_velocity": cfg.closing_velocity_coef * closing * pp_collided,
        "boundary": cfg.boundary_reward * count(deaths.geofence | deaths.ground),
        "proximity": cfg.proximity_coef * proximity,
    }
    for name, value in per_evader.items():
        terms[name] = -jnp.sum(value * e_alive, axis=1)
    return {name: value / cfg.n_pairs for name, value in terms.items()}
