"""Running mean / variance statistics: the critic's value scale and the input standardization
of actor observations and critic states (skrl's ``RunningStandardScaler``, as the authors'
runs used it).

Statistics are pytrees, so they pass through ``jit`` and checkpoints with the parameters.
MAPPO freezes them during an iteration (the rollout and the update see the same
standardization, so the PPO ratio starts at exactly 1) and merges the iteration's valid
samples afterwards; evaluation never changes them.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

CLIP = 5.0
"""Standardized inputs are clipped to [-CLIP, CLIP] (skrl's clip_threshold)."""
EPS = 1e-8


@struct.dataclass
class RunningStats:
    """Running mean and (population) variance of a feature vector or a scalar.

    Attributes:
        mean: (...,) per-feature mean.
        var: (...,) per-feature variance.
        count: () number of samples merged so far (float).
    """

    mean: jax.Array
    var: jax.Array
    count: jax.Array

    @classmethod
    def init(cls, shape: tuple[int, ...] = ()) -> RunningStats:
        """Empty statistics: mean 0, variance 1, count 0 (standardizing is then the identity,
        up to the clip)."""
        return cls(jnp.zeros(shape), jnp.ones(shape), jnp.zeros(()))

    def merge(self, x: jax.Array, mask: jax.Array) -> RunningStats:
        """Statistics after also seeing the rows of ``x`` where ``mask`` holds.

        Args:
            x: (..., *feature_shape) samples; the leading axes are those of ``mask``.
            mask: (...) bool, which samples count.
        """
        lead = mask.ndim
        m = mask.astype(jnp.float32).reshape(mask.shape + (1,) * (x.ndim - lead))
        axes = tuple(range(lead))
        n = jnp.sum(mask.astype(jnp.float32))
        mean_b = jnp.sum(x * m, axis=axes) / jnp.maximum(n, 1.0)
        var_b = jnp.sum(m * (x - mean_b) ** 2, axis=axes) / jnp.maximum(n, 1.0)
        total = self.count + n
        delta = mean_b - self.mean
        frac = n / jnp.maximum(total, 1.0)
        mean = self.mean + delta * frac
        m2 = self.var * self.count + var_b * n + delta**2 * self.count * frac
        var = jnp.where(total > 0, m2 / jnp.maximum(total, 1.0), self.var)
        return RunningStats(mean, var, total)

    @property
    def std(self) -> jax.Array:
        return jnp.sqrt(jnp.maximum(self.var, EPS))

    def standardize(self, x: jax.Array) -> jax.Array:
        """(x - mean) / std clipped to [-CLIP, CLIP]; gradients do not reach the statistics."""
        mean, std = jax.lax.stop_gradient(self.mean), jax.lax.stop_gradient(self.std)
        return jnp.clip((x - mean) / std, -CLIP, CLIP)
