"""Plain MLPs and the diagonal Gaussian that both actor types share.

Parameters are pytrees of arrays (no framework state), so they pass through ``jit``,
``grad`` and checkpoints unchanged.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import jax
import jax.numpy as jnp

Params = dict


def mlp_init(key: jax.Array, sizes: Sequence[int], out_gain: float = 1.0) -> Params:
    """Orthogonal-initialized ReLU MLP with layer sizes ``sizes`` = (in, hidden..., out).

    Hidden layers get gain sqrt(2) (ReLU); the output layer ``out_gain`` (small for policy
    heads so the initial policy is near its bias). Biases start at zero.
    """
    if len(sizes) < 2 or any(int(s) < 1 for s in sizes):
        raise ValueError(f"MLP sizes must be >= 2 positive ints, got {tuple(sizes)}")
    keys = jax.random.split(key, len(sizes) - 1)
    layers = []
    for i, (k, n_in, n_out) in enumerate(zip(keys, sizes[:-1], sizes[1:], strict=True)):
        gain = out_gain if i == len(sizes) - 2 else math.sqrt(2.0)
        w = jax.nn.initializers.orthogonal(gain)(k, (n_in, n_out), jnp.float32)
        layers.append({"w": w, "b": jnp.zeros((n_out,), jnp.float32)})
    return {"layers": tuple(layers)}


def mlp_apply(params: Params, x: jax.Array) -> jax.Array:
    """(..., in) -> (..., out): ReLU between layers, linear output."""
    layers = params["layers"]
    for layer in layers[:-1]:
        x = jax.nn.relu(x @ layer["w"] + layer["b"])
    return x @ layers[-1]["w"] + layers[-1]["b"]


_HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)


def gaussian_log_prob(mean: jax.Array, log_std: jax.Array, action: jax.Array) -> jax.Array:
    """Log-density of a diagonal Gaussian, summed over the last axis: (..., d) -> (...)."""
    z = (action - mean) * jnp.exp(-log_std)
    return jnp.sum(-0.5 * z**2 - log_std - _HALF_LOG_2PI, axis=-1)


def gaussian_entropy(log_std: jax.Array, batch_shape: tuple[int, ...] = ()) -> jax.Array:
    """Entropy of a diagonal Gaussian with state-independent ``log_std`` (d,), shape batch."""
    ent = jnp.sum(0.5 + _HALF_LOG_2PI + log_std, axis=-1)
    return jnp.broadcast_to(ent, batch_shape)
