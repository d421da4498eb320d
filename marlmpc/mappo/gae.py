"""Generalized advantage estimation with death masking and time-limit bootstrapping.

For one agent over a rollout of T steps in W worlds (all arrays (T, W)):

    delta_t = r_t + gamma * cont_t * V_{t+1} + gamma * boot_t - V_t
    A_t     = valid_t * (delta_t + gamma * lambda * cont_t * A_{t+1})

``valid_t``: the agent was active when it acted at step t (its sample counts).
``cont_t``: it is still active at t+1 in the same episode (not dead, episode not ended),
so V_{t+1} and A_{t+1} belong to its own future; at a death or episode end the chain is
cut (the bootstrap cut-off for inactive agents).
``boot_t``: V(final state) where the episode hit its time limit with the agent alive, zero
elsewhere; a timeout is not a terminal state, so its value is bootstrapped.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def gae(
    reward: jax.Array,
    value: jax.Array,
    last_value: jax.Array,
    valid: jax.Array,
    cont: jax.Array,
    boot: jax.Array,
    gamma: float,
    lam: float,
) -> tuple[jax.Array, jax.Array]:
    """Advantages and returns (both (T, W)) as a reverse ``lax.scan``; see module docstring.

    Args:
        reward, value, boot: (T, W) float; ``last_value``: (W,) V(s_T) after the rollout.
        valid, cont: (T, W) bool.
    Returns:
        (advantage, returns) with returns = advantage + value (zero advantage where invalid).
    """
    next_value = jnp.concatenate([value[1:], last_value[None]], axis=0)
    cont_f = cont.astype(value.dtype)
    delta = reward + gamma * (cont_f * next_value + boot) - value

    def back(carry, x):
        d, c, v = x
        adv = v * (d + gamma * lam * c * carry)
        return adv, adv

    _, adv = jax.lax.scan(
        back, jnp.zeros_like(last_value), (delta, cont_f, valid.astype(value.dtype)), reverse=True
    )
    return adv, adv + value
