"""Curriculum levels as data and the success-rate rule that moves between them.

A level table is any pytree whose leaves have a leading axis of length ``n_levels``
(row k - 1 holds level k); :func:`level_params` picks one row with a traced level, so
changing the level never recompiles. The advance rule keeps the outcomes of the last
``window`` completed episodes in a ring buffer (:class:`CurriculumState`) and moves one level
up when their success rate reaches ``advance_threshold`` (or down when it falls to
``regress_threshold``), then starts a fresh window. MAPPO calls :func:`record_episodes` with
the ``episode_done`` / ``success`` flags of every env step and :func:`update_level` whenever it
likes (e.g. once per rollout); both are pure and jittable.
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
    """Current level and the outcomes of recently completed episodes.

    Attributes:
        level: () int32, 1-based.
        outcomes: (window,) float32, 1.0 for a success, in a ring buffer.
        count: () int32, episodes recorded since the level last changed (may exceed window).
    """

    level: Array
    outcomes: Array
    count: Array

    @property
    def window(self) -> int:
        return self.outcomes.shape[0]


def init_curriculum(level: int = 1, window: int = 100) -> CurriculumState:
    """Curriculum at ``level`` with an empty window of ``window`` episodes."""
    if window < 1:
        raise ValueError(f"window must be at least one episode, got {window}")
    if level < 1:
        raise ValueError(f"levels are 1-based, got {level}")
    return CurriculumState(
        level=jnp.asarray(level, jnp.int32),
        outcomes=jnp.zeros((window,), jnp.float32),
        count=jnp.asarray(0, jnp.int32),
    )


def record_episodes(state: CurriculumState, done: Array, success: Array) -> CurriculumState:
    """Append the outcomes of the episodes that ended this step.

    Args:
        done: (n_worlds,) bool, episode ended (``infos["episode_done"]``).
        success: (n_worlds,) bool, it ended in a success (``infos["success"]``).
    """
    done = jnp.asarray(done, bool)
    n_done = done.sum(dtype=jnp.int32)
    rank = jnp.cumsum(done, dtype=jnp.int32) - 1  # order of each finished world among this step's
    # When more episodes end at once than the window holds, keep the last ``window`` of them.
    keep = done & (rank >= n_done - state.window)
    index = jnp.where(keep, (state.count + rank) % state.window, state.window)
    outcomes = state.outcomes.at[index].set(jnp.asarray(success, jnp.float32), mode="drop")
    return state.replace(outcomes=outcomes, count=state.count + n_done)


def success_rate(state: CurriculumState) -> Array:
    """() float32: success rate over the recorded window (0 while it is empty)."""
    filled = jnp.minimum(state.count, state.window)
    return jnp.where(filled > 0, state.outcomes.sum() / jnp.maximum(filled, 1), 0.0)


def update_level(
    state: CurriculumState,
    n_levels: int,
    advance_threshold: float,
    regress_threshold: float | None = None,
) -> tuple[CurriculumState, Array]:
    """Move one level up (down) once a full window reaches (falls to) the threshold.

    Only a full window (``count >= window``) decides. A level change empties the window.

    Args:
        n_levels: highest level; the level never leaves [1, n_levels].
        advance_threshold: success rate at which the level advances (e.g. 0.7).
        regress_threshold: success rate at or below which it regresses; ``None`` never
            regresses.

    Returns:
        The new state and the () int32 level change (-1, 0 or +1).
    """
    full = state.count >= state.window
    rate = success_rate(state)
    up = full & (rate >= advance_threshold) & (state.level < n_levels)
    down = jnp.asarray(False)
    if regress_threshold is not None:
        down = full & (rate <= regress_threshold) & (state.level > 1) & ~up
    change = up.astype(jnp.int32) - down.astype(jnp.int32)
    changed = change != 0
    new = state.replace(
        level=state.level + change,
        outcomes=jnp.where(changed, 0.0, state.outcomes),
        count=jnp.where(changed, 0, state.count),
    )
    return new, change
