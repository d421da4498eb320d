"""Small dense linear algebra with an explicit batch axis, unrolled over columns.

XLA's CPU Cholesky and triangular solves run problem by problem under vmap; for the MPC's
n <= ~16 a column-by-column factorization on (B, n, n) arrays is much faster. Pivots are
clamped, so the factorization of a (nearly) singular matrix stays finite.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

_UNROLL_MAX = 16


def cholesky(a: jax.Array, pivot_floor: float) -> list[jax.Array] | jax.Array:
    """Lower Cholesky factor of SPD a (B, n, n), as its n columns, each (B, n).

    A pivot below ``pivot_floor * |a_jj|`` is raised to that floor. Above
    n = 16 the unrolled code would grow too large: XLA's factorization of a + floor I is
    returned instead, as one (B, n, n) array.
    """
    n = a.shape[-1]
    floor = pivot_floor * jnp.maximum(
        1.0, jnp.max(jnp.abs(jnp.diagonal(a, axis1=-2, axis2=-1)), -1)
    )
    if n > _UNROLL_MAX:
        return jnp.linalg.cholesky(a + floor[:, None, None] * jnp.eye(n, dtype=a.dtype))
    # Relative to each column's own diagonal: a stiff (large sigma) column must not raise
    # the floor of the free directions, whose curvature can be 1e-5 of the largest entry.
    diag = jnp.abs(jnp.diagonal(a, axis1=-2, axis2=-1))
    floor_col = pivot_floor * diag + jnp.finfo(a.dtype).tiny
    rows = jnp.arange(n)
    cols: list[jax.Array] = []
    for j in range(n):
        c = a[:, :, j]
        for k in range(j):
            c = c - cols[k] * cols[k][:, j : j + 1]
        pivot = jnp.sqrt(jnp.maximum(c[:, j], floor_col[:, j]))
        cols.append(jnp.where(rows >= j, c / pivot[:, None], 0.0))
    return cols


def cho_solve(cols: list[jax.Array] | jax.Array, b: jax.Array) -> jax.Array:
    """Solve (L L^T) x = b for b (B, n), with L given by ``cholesky``."""
    if not isinstance(cols, list):
        return jax.vmap(lambda c, r: jax.scipy.linalg.cho_solve((c, True), r))(cols, b)
    n = len(cols)
    y = b
    ys = []
    for j in range(n):
        yj = y[:, j] / cols[j][:, j]
        ys.append(yj)
        y = y - cols[j] * yj[:, None]
    x = [None] * n
    for j in reversed(range(n)):
        acc = ys[j]
        for k in range(j + 1, n):
            acc = acc - cols[j][:, k] * x[k]
        x[j] = acc / cols[j][:, j]
    return jnp.stack(x, axis=-1)
