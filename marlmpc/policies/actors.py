"""The MLP actor (MA-AC-MLP; Gaussian, or categorical for discrete actions) and the
centralized critic.

Every actor maps ``(params, obs, mpc_x0, warm)`` to an :class:`ActorOutput` and takes the
action actually sent back with ``record(warm, action)``; the MLP actor ignores ``mpc_x0`` and
``warm``, so MAPPO treats both actor types alike.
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
        mean: (B, act_dim) Gaussian mean in normalized action units, or the logits of the
            categorical policy when ``discrete``.
        log_std: (act_dim,) state-independent log standard deviation (zeros, unused, when
            ``discrete``).
        warm: pytree of (B, ...) arrays to warm-start the next call (``()`` for the MLP).
        converged: (B,) bool, whether the MPC converged (always true for the MLP).
        violation: (B,) largest slack of the MPC's soft state constraints (constraint
            units; ``marlmpc.policies.mpc_constraints``), or None without them.
        discrete: static; actions are one-hot choices (``marlmpc.policies.distributions``).
    """

    mean: jax.Array
    log_std: jax.Array
    warm: object
    converged: jax.Array
    violation: jax.Array | None = None
    discrete: bool = struct.field(pytree_node=False, default=False)


@dataclass(frozen=True)
class MLPActor:
    """Gaussian policy whose mean is an MLP of the observation (the paper's MA-AC-MLP), or,
    with ``discrete``, a categorical policy whose logits are that MLP's output.

    Attributes:
        obs_dim: observation length.
        act_dim: action length (normalized to [-1, 1] by the env).
        hidden: hidden layer widths, e.g. (256, 256), (512, 512) or (512, 512, 512).
        log_std_init: initial value of the learned, state-independent log-std (one for all
            actions, or one per action); not used when ``discrete``.
        discrete: choose one of ``act_dim`` actions (one-hot) instead of a Gaussian vector.
        tanh_mean: pass the Gaussian mean through tanh, bounding it to (-1, 1) as the
            authors' MLP policies do; otherwise it is the last layer's linear output and
            only the env's clip of the sampled action bounds the command.
        action_history: H, the number of commands last sent that the network sees after
            the observation (its input is obs_dim + H act_dim long): the carried ``warm``
            is their (B, H, act_dim) array, oldest first, zeros before the first command
            of an episode. 0: the network sees the observation alone (the paper's actor).
            With a command latency the state an agent observes does not yet show the
            commands in flight; the history gives the network what a model-based actor
            propagates through.
    """

    obs_dim: int
    act_dim: int
    hidden: tuple[int, ...] = (256, 256)
    log_std_init: float | tuple[float, ...] = -0.5
    discrete: bool = False
    tanh_mean: bool = False
    action_history: int = 0

    def __post_init__(self):
        if self.discrete and self.tanh_mean:
            raise ValueError("tanh_mean bounds a Gaussian mean; a discrete actor has logits")
        if self.action_history < 0:
            raise ValueError(f"action_history must be >= 0, got {self.action_history}")
        if self.discrete and self.action_history:
            raise ValueError("action_history feeds back Gaussian commands; these are discrete")

    @property
    def input_dim(self) -> int:
        """Length of the network's input: the observation and the action history."""
        return self.obs_dim + self.action_history * self.act_dim

    def init(self, key: jax.Array) -> dict:
        net = mlp_init(key, (self.input_dim, *self.hidden, self.act_dim), out_gain=0.01)
        if self.discrete:
            return {"net": net}
        log_std = jnp.broadcast_to(jnp.asarray(self.log_std_init, jnp.float32), (self.act_dim,))
        return {"net": net, "log_std": log_std}

    def cold_start(self, batch: int):
        """Carried state of ``batch`` fresh episodes: no commands sent, (batch, H, act_dim)
        zeros with an action history, else nothing (``()``)."""
        if not self.action_history:
            return ()
        return jnp.zeros((batch, self.action_history, self.act_dim), jnp.float32)

    def record(self, warm, action: jax.Array):
        """Carried state after sending ``action`` (B, act_dim): the history shifted by one,
        ``action`` last (unchanged without a history)."""
        if not self.action_history:
            return warm
        return jnp.concatenate([warm[:, 1:], action[:, None].astype(warm.dtype)], axis=1)

    def __call__(self, params: dict, obs: jax.Array, mpc_x0: jax.Array, warm) -> ActorOutput:
        """obs (B, obs_dim) and, with an action history, ``warm`` (B, H, act_dim) ->
        ActorOutput; ``mpc_x0`` is unused."""
        del mpc_x0
        x = obs
        if self.action_history:
            x = jnp.concatenate([obs, warm.reshape(obs.shape[0], -1).astype(obs.dtype)], -1)
        mean = mlp_apply(params["net"], x)
        if self.tanh_mean:
            mean = jnp.tanh(mean)
        converged = jnp.ones(mean.shape[:-1], bool)
        if self.discrete:
            return ActorOutput(mean, jnp.zeros((self.act_dim,)), (), converged, discrete=True)
        return ActorOutput(mean, params["log_std"], warm, converged)


@dataclass(frozen=True)
class Critic:
    """Centralized value MLP: (B, state_dim) -> (B,) value (in normalized units in MAPPO)."""

    state_dim: int
    hidden: tuple[int, ...] = (256, 256)

    def init(self, key: jax.Array) -> dict:
        return mlp_init(key, (self.state_dim, *self.hidden, 1), out_gain=1.0)

    def __call__(self, params: dict, state: jax.Array) -> jax.Array:
        return mlp_apply(params, state)[..., 0]
