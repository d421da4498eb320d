"""The MLP Gaussian actor (MA-AC-MLP) and the centralized critic.

Every actor maps ``(params, obs, mpc_x0, warm)`` to an :class:`ActorOutput`; the MLP actor
ignores ``mpc_x0`` and ``warm``, so MAPPO treats both actor types alike.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
from flax import struct

from marlmpc.policies.networks import mlp_apply, mlp_init


@struct.dataclass
class ActorOutput:
    """One actor evaluation on a batch of B observations.

    Attributes:
        mean: (B, act_dim) Gaussian mean in normalized action units.
        log_std: (act_dim,) state-independent log standard deviation.
        warm: pytree of (B, ...) arrays to warm-start the next call (``()`` for the MLP).
        converged: (B,) bool, whether the MPC converged (always true for the MLP).
    """

    mean: jax.Array
    log_std: jax.Array
    warm: object
    converged: jax.Array


@dataclass(frozen=True)
class MLPActor:
    """Gaussian policy whose mean is an MLP of the observation (the paper's MA-AC-MLP).

    Attributes:
        obs_dim: observation length.
        act_dim: action length (normalized to [-1, 1] by the env).
        hidden: hidden layer widths, e.g. (256, 256), (512, 512) or (512, 512, 512).
        log_std_init: initial value of the learned, state-independent log-std (one for all
            actions, or one per action).
    """

    obs_dim: int
    act_dim: int
    hidden: tuple[int, ...] = (256, 256)
    log_std_init: float | tuple[float, ...] = -0.5

    def init(self, key: jax.Array) -> dict:
        net = mlp_init(key, (self.obs_dim, *self.hidden, self.act_dim), out_gain=0.01)
        log_std = jnp.broadcast_to(jnp.asarray(self.log_std_init, jnp.float32), (self.act_dim,))
        return {"net": net, "log_std": log_std}

    def cold_start(self, batch: int) -> tuple:
        """Warm-start data for ``batch`` fresh episodes: the MLP has none."""
        del batch
        return ()

    def __call__(self, params: dict, obs: jax.Array, mpc_x0: jax.Array, warm) -> ActorOutput:
        """obs (B, obs_dim) -> ActorOutput; ``mpc_x0`` and ``warm`` are unused."""
        del mpc_x0, warm
        mean = mlp_apply(params["net"], obs)
        return ActorOutput(mean, params["log_std"], (), jnp.ones(mean.shape[:-1], bool))


@dataclass(frozen=True)
class Critic:
    """Centralized value MLP: (B, state_dim) -> (B,) value (in normalized units in MAPPO)."""

    state_dim: int
    hidden: tuple[int, ...] = (256, 256)

    def init(self, key: jax.Array) -> dict:
        return mlp_init(key, (self.state_dim, *self.hidden, 1), out_gain=1.0)

    def __call__(self, params: dict, state: jax.Array) -> jax.Array:
        return mlp_apply(params, state)[..., 0]
