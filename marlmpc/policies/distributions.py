"""The action distribution of an actor's output: diagonal Gaussian or categorical.

An :class:`~marlmpc.policies.actors.ActorOutput` with ``discrete`` false is a diagonal
Gaussian (``mean`` the mean, ``log_std`` its state-independent log-std); with ``discrete``
true ``mean`` holds the logits of a categorical over ``act_dim`` choices and an action is
the one-hot vector of the choice, so actions keep the (B, act_dim) float shape either way.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from marlmpc.policies.actors import ActorOutput
from marlmpc.policies.networks import gaussian_entropy, gaussian_log_prob


def sample(out: ActorOutput, key: jax.Array, deterministic: bool = False) -> jax.Array:
    """(B, act_dim) action: a draw, or the mode (Gaussian mean, most likely choice)."""
    if out.discrete:
        choice = (
            jnp.argmax(out.mean, axis=-1)
            if deterministic
            else jax.random.categorical(key, out.mean, axis=-1)
        )
        return jax.nn.one_hot(choice, out.mean.shape[-1], dtype=out.mean.dtype)
    if deterministic:
        return out.mean
    noise = jax.random.normal(key, out.mean.shape, out.mean.dtype)
    return out.mean + jnp.exp(out.log_std) * noise


def log_prob(out: ActorOutput, action: jax.Array) -> jax.Array:
    """(B,) log-probability (density for the Gaussian) of ``action`` (B, act_dim)."""
    if out.discrete:
        return jnp.sum(action * jax.nn.log_softmax(out.mean, axis=-1), axis=-1)
    return gaussian_log_prob(out.mean, out.log_std, action)


def entropy(out: ActorOutput) -> jax.Array:
    """(B,) entropy of the distribution at each sample."""
    if out.discrete:
        logp = jax.nn.log_softmax(out.mean, axis=-1)
        return -jnp.sum(jnp.exp(logp) * logp, axis=-1)
    return gaussian_entropy(out.log_std, out.mean.shape[:-1])
