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

Every crash carries the causes it was decided by, a bit mask over ``CRASH_CAUSES``: the
ground (below ``crash_height`` without pad contact) or, on the pad, each landing criterion
it failed (under the pad surface, outside the zone, too fast down, sliding, tilted, rising).
A crash has at least one cause; its first in ``CRASH_CAUSES`` order is its primary cause.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from marlmpc.envs.landing.config import LandingConfig
from marlmpc.envs.landing.observations import LandingFrame

Array = jax.Array

# Crash causes in priority order: bit i of ``LandingEvents.crash_causes`` is cause i.
CRASH_CAUSES = (
    "ground",
    "under_pad",
    "outside_zone",
    "fast_descent",
    "sliding",
    "tilted",
    "rising",
)


@struct.dataclass
class LandingEvents:
    """(n,) bool flags per world; ``landed``, ``crashed`` and ``out_of_bounds`` exclude each
    other, and any of them ends the episode; ``crash_causes`` (n,) int32, the bit mask of a
    crash's causes over ``CRASH_CAUSES`` (0 where no crash)."""

    pad_contact: Array
    landed: Array
    crashed: Array
    out_of_bounds: Array
    rover_at_edge: Array
    crash_causes: Array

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
    vz = f.drone_vel[:, 2]
    failed = {  # each landing criterion, True where it fails
        "under_pad": z < cfg.pad_height,
        "outside_zone": d_xy >= zone_radius,
        "fast_descent": -vz >= max_descent_speed,
        "sliding": jnp.linalg.norm(rel[:, :2], axis=-1) >= cfg.landing_max_rel_xy_speed,
        "tilted": tilt >= cfg.landing_max_tilt,
        "rising": vz > 0.0,
    }
    gentle = ~jnp.any(jnp.stack(list(failed.values())), axis=0)
    landed = pad_contact & gentle
    ground = (z < cfg.crash_height) & ~pad_contact
    crashed = (pad_contact & ~gentle) | (z < cfg.crash_height)
    causes = {"ground": ground} | {k: pad_contact & v for k, v in failed.items()}
    crash_causes = sum(
        jnp.where(causes[name], 1 << i, 0) for i, name in enumerate(CRASH_CAUSES)
    ).astype(jnp.int32)
    xy_out = jnp.any(jnp.abs(f.drone_pos[:, :2]) > cfg.arena_half_size, axis=-1)
    oob = (xy_out | (z > cfg.arena_max_height)) & ~landed & ~crashed
    return LandingEvents(
        pad_contact=pad_contact,
        landed=landed,
        crashed=crashed,
        out_of_bounds=oob,
        rover_at_edge=jnp.asarray(rover_at_edge, bool),
        crash_causes=jnp.where(crashed, crash_causes, 0),
    )
