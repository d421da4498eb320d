"""Curriculum levels as data and the success-rate rule that moves between them.

A level table is any pytree whose leaves have a leading axis of length ``n_levels``
(row k - 1 holds level k); :func:`level_params` picks one row with a traced level, so
changing the level never recompiles.

The advance rule is the authors' published one: count the episodes that end, and how many
of them succeed, over a block of world-steps (5000 vectorized steps of 128 worlds =
640,000 world-steps in their runs); once a block is complete, advance one level if the
success rate over the block reaches the threshold (or, optionally, go back one if it falls
to a regress threshold), then reset the counters and start the next block. MAPPO calls
:func:`record_episodes` with the ``episode_done`` / ``success`` flags of every env step and
:func:`update_level` once per iteration; both are pure and jittable.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

Array = jax.Array


def level_params(table: Any, level: Array | int) -> Any:
    """Row of ``table`` for the 1-based ``level`` (a traced int is fine); clipped to the table."""
    n_levels = jax.tree.leaves(table)[0].shape[0]
    index = jnp.clip(jnp.asarray(level, jnp.int32) - 1, 0, n_levels - 1)
    return jax.tree.map(lambda x: x[index], table)


def table_size(table: Any) -> int:
    """Number of levels of ``table``; raises if its leaves disagree."""
    sizes = {x.shape[0] for x in jax.tree.leaves(table)}
    if len(sizes) != 1:
        raise ValueError(f"level table leaves have different numbers of levels: {sorted(sizes)}")
    return sizes.pop()


@struct.dataclass
class CurriculumState:
    """Current level and the counters of the current block.

    Attributes:
        level: () int32, 1-based.
        episodes: () int32, episodes that ended in the current block.
        successes: () int32, of which succeeded.
        steps: () int32, world-steps taken in the current block.
        last_rate: () float32, success rate of the last completed block (-1 before the
            first).
    """

    level: Array
    episodes: Array
    successes: Array
    steps: Array
    last_rate: Array


def init_curriculum(level: int = 1) -> CurriculumState:
    """Curriculum at ``level`` with empty counters."""
    if level < 1:
        raise ValueError(f"levels are 1-based, got {level}")
    zero = jnp.asarray(0, jnp.int32)
    return CurriculumState(
        level=jnp.asarray(level, jnp.int32),
        episodes=zero,
        successes=zero,
        steps=zero,
        last_rate=jnp.asarray(-1.0, jnp.float32),
    )


def record_episodes(state: CurriculumState, done: Array, success: Array) -> CurriculumState:
    """Count one vectorized env step: its world-steps and the episodes that ended in it.

    Args:
        done: (n_worlds,) bool, episode ended (``infos["episode_done"]``).
        success: (n_worlds,) bool, it ended in a success (``infos["success"]``).
    """
    done = jnp.asarray(done, bool)
    won = done & jnp.asarray(success, bool)
    return state.replace(
        episodes=state.episodes + done.sum(dtype=jnp.int32),
        successes=state.successes + won.sum(dtype=jnp.int32),
        steps=state.steps + done.shape[0],
    )


def success_rate(state: CurriculumState) -> Array:
    """() float32: success rate over the episodes of the current block (0 while none)."""
    return jnp.where(
        state.episodes > 0, state.successes / jnp.maximum(state.episodes, 1), 0.0
    ).astype(jnp.float32)


def update_level(
    state: CurriculumState,
    n_levels: int,
    advance_threshold: float,
    block_world_steps: int,
    regress_threshold: float | None = None,
) -> tuple[CurriculumState, Array]:
    """At the end of a block, move one level up (down) if its success rate reaches (falls
    to) the threshold; then reset the counters. Before the block's end nothing changes.

    Args:
        n_levels: highest level; the level never leaves [1, n_levels].
        advance_threshold: success rate at which the level advances (e.g. 0.7).
        block_world_steps: world-steps per block (the authors: 640,000).
        regress_threshold: success rate at or below which it regresses; ``None`` (the
            published runs) never regresses.

    Returns:
        The new state and the () int32 level change (-1, 0 or +1).
    """
    end = state.steps >= block_world_steps
    rate = success_rate(state)
    up = end & (rate >= advance_threshold) & (state.level < n_levels)
    down = jnp.asarray(False)
    if regress_threshold is not None:
        down = end & (rate <= regress_threshold) & (state.level > 1) & ~up
    change = up.astype(jnp.int32) - down.astype(jnp.int32)
    zero = jnp.asarray(0, jnp.int32)
    new = state.replace(
        level=state.level + change,
        episodes=jnp.where(end, zero, state.episodes),
        successes=jnp.where(end, zero, state.successes),
        steps=jnp.where(end, zero, state.steps),
        last_rate=jnp.where(end, rate, state.last_rate),
    )
    return new, change
