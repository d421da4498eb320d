"""A scripted landing controller: the feasibility baseline of the landing env.

Drone: PD on the horizontal pad error (closing speed capped) with the rover's velocity, its
(circular-motion) acceleration and the drone's own linear drag fed forward; it holds its
altitude until it is over the pad centre and matches the pad's velocity, then sinks at a
speed that shrinks near the pad to below the landing tolerance (0.05 m/s at levels 5-6).
The desired acceleration becomes an attitude command (yaw held at 0) and a collective
thrust for the drone's mass. Rover: stands still, or drives the scripted path "circle"
(constant forward command and yaw rate). The controller reads the env state (it is a
baseline, not an agent: it uses the rover's true velocity and, by default, the simulated
mass and disturbance force) and returns normalized actions for ``env.step``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import jax
import jax.numpy as jnp
from crazyflow.dynamics import load_params

from marlmpc.envs import drone_world as dw
from marlmpc.envs.drone_world import GRAVITY
from marlmpc.envs.landing.env import LandingEnv, LandingState

Array = jax.Array


@dataclass(frozen=True)
class ScriptedLanding:
    """Gains of the scripted controller.

    Attributes:
        kp_xy: horizontal position gain, 1/s^2.
        kd_xy: horizontal relative-velocity gain, 1/s.
        approach_speed: largest closing speed the position error asks for, m/s.
        max_xy_acc: horizontal acceleration limit, m/s^2.
        max_tilt: attitude command limit, rad.
        align_radius: descend only within this horizontal distance of the pad centre, m.
        align_speed: ... and with a relative horizontal speed below this, m/s.
        min_clearance: below this height above the pad, a misaligned drone climbs back, m.
        descent_gain: sink-rate reference per m of height above the pad, 1/s.
        descent_min, descent_max: bounds of the sink-rate reference, m/s (at touchdown,
            3 cm above the pad, the reference is max(0.03 descent_gain, descent_min)).
        kv_z: vertical velocity gain, 1/s.
        drag_per_mass: linear body drag over mass fed forward, 1/s; ``None`` reads the
            horizontal drag of the env's drone from crazyflow's first_principles parameters
            (cf2x_T350: 0.0152 N s/m) and divides by the nominal mass.
        rover_path: "still" (zero commands) or "circle".
        rover_speed: forward command on the circle, normalized [-1, 1] (x 1 m/s). A landing
            must be level within 0.05 rad, and following the circle takes a tilt of about
            v omega / g (0.015 rad at 0.3 m/s and 0.5 rad/s; 0.05 rad at 1 m/s).
        rover_yaw_rate: yaw-rate command on the circle, rad/s.
        knows_physics: fly the simulated mass and cancel the simulated disturbance force
            (randomized from level 4); False: the nominal mass, no disturbance feedforward.
    """

    kp_xy: float = 3.0
    kd_xy: float = 3.0
    approach_speed: float = 1.0
    max_xy_acc: float = 4.0
    max_tilt: float = 0.4
    align_radius: float = 0.04
    align_speed: float = 0.05
    min_clearance: float = 0.3
    descent_gain: float = 1.0
    descent_min: float = 0.03
    descent_max: float = 0.45
    kv_z: float = 10.0
    drag_per_mass: float | None = None
    rover_path: str = "still"
    rover_speed: float = 0.3
    rover_yaw_rate: float = 0.5
    knows_physics: bool = True

    def __post_init__(self) -> None:
        if self.rover_path not in ("still", "circle"):
            raise ValueError(f"rover_path must be 'still' or 'circle', got {self.rover_path!r}")


def scripted_actions(
    env: LandingEnv, state: LandingState, ctrl: ScriptedLanding = ScriptedLanding()
) -> dict[str, Array]:
    """Normalized actions {drone: (n, 4), rover: (n, 3)} of the scripted controller."""
    f = env.frame(state)
    n = f.drone_pos.shape[0]
    rover_v = f.rover_world_vel
    omega = f.rover_body_vel[:, 2:3]
    rover_acc = omega * jnp.stack([-rover_v[:, 1], rover_v[:, 0]], axis=-1)
    err = -f.rel_pos[:, :2]
    rel_v = -f.rel_vel[:, :2]
    drag = ctrl.drag_per_mass
    if drag is None:
        drag = -float(load_params("first_principles", env.cfg.drone)["drag_matrix"][0][0])
        drag /= env.cfg.drone_mass
    drag_ff = drag * f.drone_vel[:, :2]
    # kp err + kd rel_v, with the closing speed the position error asks for capped.
    closing = (ctrl.kp_xy / ctrl.kd_xy) * err
    speed = jnp.linalg.norm(closing, axis=-1, keepdims=True)
    closing = closing * jnp.minimum(1.0, ctrl.approach_speed / jnp.maximum(speed, 1e-9))
    acc_xy = ctrl.kd_xy * (closing + rel_v) + rover_acc + drag_ff
    if ctrl.knows_physics:  # cancel the disturbance force (levels 4-6) and fly the true mass
        mass = dw.mass(state.sim)[:, 0]
        dist_acc = state.sim.states.force[:, 0] / mass[:, None]
    else:
        mass = jnp.full((n,), env.cfg.drone_mass)
        dist_acc = jnp.zeros((n, 3))
    acc_xy = acc_xy - dist_acc[:, :2]
    norm = jnp.linalg.norm(acc_xy, axis=-1, keepdims=True)
    acc_xy = acc_xy * jnp.minimum(1.0, ctrl.max_xy_acc / jnp.maximum(norm, 1e-9))

    height = f.drone_pos[:, 2] - env.cfg.pad_height
    aligned = (f.d_xy < ctrl.align_radius) & (
        jnp.linalg.norm(f.rel_vel[:, :2], axis=-1) < ctrl.align_speed
    )
    sink = jnp.clip(ctrl.descent_gain * height, ctrl.descent_min, ctrl.descent_max)
    climb = jnp.maximum(ctrl.min_clearance - height, 0.0)
    vz_ref = jnp.where(aligned, -sink, climb)
    acc_z = ctrl.kv_z * (vz_ref - f.drone_vel[:, 2]) - dist_acc[:, 2]

    # Desired force direction in the drone's yaw frame -> roll, pitch (R = Rz Ry Rx).
    yaw = f.drone_rpy[:, 2]
    c, s = jnp.cos(yaw), jnp.sin(yaw)
    ax = c * acc_xy[:, 0] + s * acc_xy[:, 1]
    ay = -s * acc_xy[:, 0] + c * acc_xy[:, 1]
    az = jnp.maximum(GRAVITY + acc_z, 0.2 * GRAVITY)
    total = jnp.sqrt(ax**2 + ay**2 + az**2)
    roll = jnp.clip(jnp.arcsin(-ay / total), -ctrl.max_tilt, ctrl.max_tilt)
    pitch = jnp.clip(jnp.arctan2(ax, az), -ctrl.max_tilt, ctrl.max_tilt)
    thrust = mass * total
    cmd = jnp.stack([roll, pitch, jnp.zeros(n), thrust], axis=-1)

    if ctrl.rover_path == "circle":
        rover = jnp.broadcast_to(
            jnp.asarray([ctrl.rover_speed, 0.0, ctrl.rover_yaw_rate / env.rover_high[2]]), (n, 3)
        )
    else:
        rover = jnp.zeros((n, 3))
    return {"drone": env.drone_action(cmd), "rover": rover.astype(jnp.float32)}


@partial(jax.jit, static_argnames=("env", "ctrl"))
def first_episode_outcomes(
    env: LandingEnv, key: Array, ctrl: ScriptedLanding = ScriptedLanding(), level: int | Array = 1
) -> dict[str, Array]:
    """Run every world's first episode at ``level`` under the scripted controller.

    One jitted ``lax.scan`` of ``env.cfg.max_steps`` steps over all worlds (compiled once per
    env and controller; the level is traced); a world's outcome is that of its first episode.

    Returns:
        {landed, crashed, out_of_bounds, timed_out: (n,) bool, length: (n,) int32 steps,
        landing_error: (n,) d_xy at touchdown in m (nan unless landed)}.
    """
    k_reset, k_run = jax.random.split(key)
    _, state = env.reset(k_reset, level)
    n = env.n_worlds

    def body(carry, k):
        st, seen, out = carry
        _, st2, _, _, info = env.step(k, st, scripted_actions(env, st, ctrl))
        ev = info["events"]
        new = info["episode_done"] & ~seen
        out = {
            "landed": out["landed"] | (new & ev["landed"]),
            "crashed": out["crashed"] | (new & ev["crashed"]),
            "out_of_bounds": out["out_of_bounds"] | (new & ev["out_of_bounds"]),
            "timed_out": out["timed_out"] | (new & info["truncated"]),
            "length": jnp.where(new, info["episode_length"], out["length"]),
            "landing_error": jnp.where(
                new & ev["landed"], info["final_global_state"][:, 22], out["landing_error"]
            ),
        }
        return (st2, seen | info["episode_done"], out), None

    zeros = jnp.zeros((n,), bool)
    out0 = {
        "landed": zeros,
        "crashed": zeros,
        "out_of_bounds": zeros,
        "timed_out": zeros,
        "length": jnp.zeros((n,), jnp.int32),
        "landing_error": jnp.full((n,), jnp.nan, jnp.float32),
    }
    keys = jax.random.split(k_run, env.cfg.max_steps)
    (_, _, out), _ = jax.lax.scan(body, (state, zeros, out0), keys)
    return out
