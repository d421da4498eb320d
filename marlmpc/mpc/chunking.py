"""Run a batched solver chunk by chunk, so each chunk stops at its own slowest problem.

The interior point's ``while_loop`` runs until every problem of its batch has converged
(or the iteration bound): in a large batch one hard problem keeps thousands of converged
ones iterating. Splitting the batch into chunks that run one after another (``lax.map``)
confines that cost to the hard problem's chunk. Measured in ``benchmarks/mpc.py``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp


def map_chunks(fn: Callable[..., Any], args: tuple, batch: int, chunk: int | None) -> Any:
    """``fn(*args)`` on chunks of ``chunk`` problems; every leaf of args has leading axis batch.

    The last chunk is padded by repeating the first problem (a valid problem, so the padded
    lanes stay finite) and the padding is dropped from the outputs, whose leaves must also
    have the leading batch axis. ``chunk`` None or >= batch calls ``fn`` once.
    """
    if chunk is None or batch <= chunk:
        return fn(*args)
    count = -(-batch // chunk)
    pad = count * chunk - batch

    def split(a: jax.Array) -> jax.Array:
        if pad:
            a = jnp.concatenate([a, jnp.broadcast_to(a[:1], (pad,) + a.shape[1:])], axis=0)
        return a.reshape((count, chunk) + a.shape[1:])

    out = jax.lax.map(lambda chunk_args: fn(*chunk_args), jax.tree.map(split, args))
    return jax.tree.map(lambda a: a.reshape((count * chunk,) + a.shape[2:])[:batch], out)
