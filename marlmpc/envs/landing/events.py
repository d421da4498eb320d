"""Events of the landing task, decided on a :class:`LandingFrame` after each control step.

- Pad contact: the drone is over the pad (d_xy <= pad_radius) and its centre is at most
  ``contact_height`` above the pad surface (or below it: the rover body under the pad is
  solid too).
- Landing: pad contact from above (centre not below the pad surface) with d_xy <= r_lz,
  horizontal speed relative to the pad at most
  ``landing_max_rel_xy_speed``, sink rate at most ``landing_max_descent_speed`` and a tilt
  of at most ``landing_max_tilt``.
- Crash: pad contact that is not a landing, or the drone's centre within ``contact_height``
  of the floor anywhere off the pad.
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


def landing_events(f: LandingFrame, rover_at_edge: Array, cfg: LandingConfig) -> LandingEvents:
    """Decide the events of ``f`` (see the module docstring); ``rover_at_edge`` (n,) bool."""
    d_xy = f.d_xy
    z = f.drone_pos[:, 2]
    over_pad = d_xy <= cfg.pad_radius
    pad_contact = over_pad & (z - cfg.pad_height <= cfg.contact_height)
    rel = f.rel_vel
    gentle = (
        (z >= cfg.pad_height)
        & (d_xy <= cfg.landing_zone_radius)
        & (jnp.linalg.norm(rel[:, :2], axis=-1) <= cfg.landing_max_rel_xy_speed)
        & (-rel[:, 2] <= cfg.landing_max_descent_speed)
        & (f.cos_tilt >= jnp.cos(cfg.landing_max_tilt))
    )
    landed = pad_contact & gentle
    ground = ~over_pad & (z <= cfg.contact_height)
    crashed = (pad_contact & ~gentle) | ground
    xy_out = jnp.any(jnp.abs(f.drone_pos[:, :2]) > cfg.arena_half_size, axis=-1)
    oob = (xy_out | (z > cfg.arena_max_height)) & ~landed & ~crashed
    return LandingEvents(
        pad_contact=pad_contact,
        landed=landed,
        crashed=crashed,
        out_of_bounds=oob,
        rover_at_edge=jnp.asarray(rover_at_edge, bool),
    )
