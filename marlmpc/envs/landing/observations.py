"""What the landing env sees each step: a kinematic snapshot of drone and rover, and the
observations built from it exactly as the paper's equations (landing section).

Drone observation o_d, 29-D:
    [0:3] p_d, [3:6] v_d (world), [6:15] vec(R_d) (body->world, row-major),
    [15:18] omega_d (body rates), [18:26] z_r, [26:29] p_dr,
    with z_r = [x_r, y_r, v_r^w (2), sin theta_r, cos theta_r, v_r, v_y,r].
Rover observation o_r, 15-D:
    [0:7] x_r = [x_r, y_r, cos theta_r, sin theta_r, v_x,r, v_y,r, omega_r],
    [7:10] p_dr, [10:13] v_d, [13] |v_d|, [14] |p_dr|.
Global (critic) state, 24-D:
    [0:3] p_d, [3:6] v_d, [6:9] drone roll, pitch, yaw, [9:12] omega_d,
    [12:19] x_r, [19:22] p_dr, [22] d_xy, [23] d_z.
Here p_dr = p_d - [x_r, y_r, 0], d_xy = |p_dr[:2]|, d_z = |z_d - h_r|; rover velocities
v_x,r, v_y,r are body-frame, v_r^w world-frame, v_r = |[v_x,r, v_y,r]|.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from crazyflow.sim.data import SimData
from flax import struct

from marlmpc.envs import drone_world as dw
from marlmpc.envs.rover import RoverState, body_to_world, body_velocity

Array = jax.Array

DRONE_OBS_DIM = 29
ROVER_OBS_DIM = 15
STATE_DIM = 24
DRONE_OBS_LAYOUT: dict[str, slice] = {
    "drone_pos [m]": slice(0, 3),
    "drone_vel_world [m/s]": slice(3, 6),
    "drone_rot_body_to_world_row_major": slice(6, 15),
    "drone_body_rates [rad/s]": slice(15, 18),
    "rover_motion z_r [x, y (m), v_world (2, m/s), sin, cos heading, speed, vy_body (m/s)]": (
        slice(18, 26)
    ),
    "drone_minus_pad_xy0 [m]": slice(26, 29),
}
ROVER_OBS_LAYOUT: dict[str, slice] = {
    "rover_state x_r [x, y (m), cos, sin heading, vx, vy body (m/s), yaw rate (rad/s)]": (
        slice(0, 7)
    ),
    "drone_minus_pad_xy0 [m]": slice(7, 10),
    "drone_vel_world [m/s]": slice(10, 13),
    "drone_speed [m/s]": slice(13, 14),
    "drone_pad_distance [m]": slice(14, 15),
}


@struct.dataclass
class LandingFrame:
    """Kinematic snapshot of one drone and one rover per world (world frame, SI units).

    Attributes:
        drone_pos: (n, 3) m.
        drone_vel: (n, 3) m/s.
        drone_rot: (n, 3, 3) body->world rotation.
        drone_rpy: (n, 3) roll, pitch, yaw in rad.
        drone_rates: (n, 3) body angular velocity in rad/s.
        rover_pos: (n, 2) m.
        rover_heading: (n,) rad.
        rover_body_vel: (n, 3) [v_x,r, v_y,r, omega_r] body frame, m/s and rad/s.
        pad_height: () h_r in m.
    """

    drone_pos: Array
    drone_vel: Array
    drone_rot: Array
    drone_rpy: Array
    drone_rates: Array
    rover_pos: Array
    rover_heading: Array
    rover_body_vel: Array
    pad_height: Array

    @property
    def rover_world_vel(self) -> Array:
        """(n, 2) v_r^w in m/s."""
        return body_to_world(self.rover_body_vel[:, :2], self.rover_heading)

    @property
    def rel_pos(self) -> Array:
        """(n, 3) p_dr = p_d - [x_r, y_r, 0]."""
        return self.drone_pos - jnp.pad(self.rover_pos, ((0, 0), (0, 1)))

    @property
    def d_xy(self) -> Array:
        """(n,) horizontal drone-pad distance in m."""
        return jnp.linalg.norm(self.rel_pos[:, :2], axis=-1)

    @property
    def d_z(self) -> Array:
        """(n,) |z_d - h_r| in m."""
        return jnp.abs(self.drone_pos[:, 2] - self.pad_height)

    @property
    def rel_vel(self) -> Array:
        """(n, 3) v_rel = [x_d' - v_r,x^w, y_d' - v_r,y^w, z_d'] in m/s."""
        return self.drone_vel - jnp.pad(self.rover_world_vel, ((0, 0), (0, 1)))

    @property
    def cos_tilt(self) -> Array:
        """(n,) cosine of the angle between the drone's thrust axis and world z."""
        return self.drone_rot[:, 2, 2]


def landing_frame(sim: SimData, rover: RoverState, pad_height: float) -> LandingFrame:
    """Snapshot of drone 0 of each world in ``sim`` and the rover."""
    rot = dw.rotation_matrix(sim)[:, 0]
    return LandingFrame(
        drone_pos=dw.position(sim)[:, 0],
        drone_vel=dw.velocity(sim)[:, 0],
        drone_rot=rot,
        drone_rpy=dw.matrix_to_rpy(rot),
        drone_rates=dw.body_rates(sim)[:, 0],
        rover_pos=rover.pos,
        rover_heading=rover.heading,
        rover_body_vel=body_velocity(rover),
        pad_height=jnp.asarray(pad_height, jnp.float32),
    )


def rover_state_features(f: LandingFrame) -> Array:
    """(n, 7) x_r = [x_r, y_r, cos theta, sin theta, v_x,r, v_y,r, omega_r]."""
    th = f.rover_heading[:, None]
    return jnp.concatenate([f.rover_pos, jnp.cos(th), jnp.sin(th), f.rover_body_vel], axis=-1)


def rover_motion_features(f: LandingFrame) -> Array:
    """(n, 8) z_r = [x_r, y_r, v_r^w (2), sin theta, cos theta, v_r, v_y,r]."""
    th = f.rover_heading[:, None]
    v_body = f.rover_body_vel[:, :2]
    speed = jnp.linalg.norm(v_body, axis=-1, keepdims=True)
    return jnp.concatenate(
        [f.rover_pos, f.rover_world_vel, jnp.sin(th), jnp.cos(th), speed, v_body[:, 1:2]], axis=-1
    )


def drone_observation(f: LandingFrame) -> Array:
    """(n, 29) o_d (slices in the module docstring)."""
    n = f.drone_pos.shape[0]
    parts = [
        f.drone_pos,
        f.drone_vel,
        f.drone_rot.reshape(n, 9),
        f.drone_rates,
        rover_motion_features(f),
        f.rel_pos,
    ]
    return jnp.concatenate(parts, axis=-1).astype(jnp.float32)


def rover_observation(f: LandingFrame) -> Array:
    """(n, 15) o_r (slices in the module docstring)."""
    rel = f.rel_pos
    parts = [
        rover_state_features(f),
        rel,
        f.drone_vel,
        jnp.linalg.norm(f.drone_vel, axis=-1, keepdims=True),
        jnp.linalg.norm(rel, axis=-1, keepdims=True),
    ]
    return jnp.concatenate(parts, axis=-1).astype(jnp.float32)


def global_state(f: LandingFrame) -> Array:
    """(n, 24) critic input (slices in the module docstring)."""
    parts = [
        f.drone_pos,
        f.drone_vel,
        f.drone_rpy,
        f.drone_rates,
        rover_state_features(f),
        f.rel_pos,
        f.d_xy[:, None],
        f.d_z[:, None],
    ]
    return jnp.concatenate(parts, axis=-1).astype(jnp.float32)
