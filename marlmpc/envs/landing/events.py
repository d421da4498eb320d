"""Events of the landing task, decided on a :class:`LandingFrame` after each control step.

- Pad contact: the drone is over the pad (d_xy <= pad_radius) and its centre is at most
  ``contact_height`` above the pad surface (or below it: the rover body under the pad is
  solid too).
- Landing (the authors' published criteria): pad contact with the centre not below the pad
  surface, d_xy below the level's landing-zone radius, horizontal speed relative to the pad
  below ``landing_max_rel_xy_speed``, not rising and sinking slower than the level's
  ``landing_max_descent_speed``, |roll| and |pitch| below ``landing_max_tilt``.
- Crash: pad contact that is not a landing, or the drone's centre below ``crash_height``
  anywhere.
- Out of bounds: the drone leaves |x|, |y| <= arena_half_size or rises above
  arena_max_height (checked only when neither of the above happened).
- Rover at edge: the rover touches |x|, |y| = rover_arena_half_size (it is held there).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from marlmpc.envs.landing.config import LandingConfig
from marlmpc.envs.landing.observations import LandingFrame

Array = jax.Array


@struct.dataclass
class LandingEvents:
    """(n,) bool flags per world; ``landed``, ``crashed`` and ``out_of_bounds`` exclude each
    other, and any of them ends the episode."""

    pad_contact: Array
    landed: Array
    crashed: Array
    out_of_bounds: Array
    rover_at_edge: Array

    @property
    def terminated(self) -> Array:
        return self.landed | self.crashed | self.out_of_bounds


def landing_events(
    f: LandingFrame,
    rover_at_edge: Array,
    cfg: LandingConfig,
    zone_radius: Array | float,
    max_descent_speed: Array | float,
) -> LandingEvents:
    """Decide the events of ``f`` (see the module docstring); ``rover_at_edge`` (n,) bool;
    ``zone_radius`` (m) and ``max_descent_speed`` (m/s) of the current level."""
    d_xy = f.d_xy
    z = f.drone_pos[:, 2]
    over_pad = d_xy <= cfg.pad_radius
    pad_contact = over_pad & (z - cfg.pad_height <= cfg.contact_height)
    rel = f.rel_vel
    tilt = jnp.max(jnp.abs(f.drone_rpy[:, :2]), axis=-1)
    gentle = (
        (z >= cfg.pad_height)
        & (d_xy < zone_radius)
        & (jnp.linalg.norm(rel[:, :2], axis=-1) < cfg.landing_max_rel_xy_speed)
        & (f.drone_vel[:, 2] <= 0.0)
        & (-f.drone_vel[:, 2] < max_descent_speed)
        & (tilt < cfg.landing_max_tilt)
    )
    landed = pad_contact & gentle
    crashed = (pad_contact & ~gentle) | (z < cfg.crash_height)
    xy_out = jnp.any(jnp.abs(f.drone_pos[:, :2]) > cfg.arena_half_size, axis=-1)
    oob = (xy_out | (z > cfg.arena_max_height)) & ~landed & ~crashed
    return LandingEvents(
        pad_contact=pad_contact,
        landed=landed,
        crashed=crashed,
        out_of_bounds=oob,
        rover_at_edge=jnp.asarray(rover_at_edge, bool),
    )
