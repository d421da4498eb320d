"""The paper's MAPPO losses (Section "Actor-Critic Multi-Agent Reinforcement Learning").

Per agent i over a minibatch of its B valid samples (``mask`` selects them; dead agents'
samples are excluded):

    L_clip    = -1/B sum_b min(r_b A_b, clip(r_b, 1 - eps_a, 1 + eps_a) A_b)
    L_entropy = -1/B sum_b H[pi(.|o_b)]
    L_actor   = L_clip + lambda_entropy L_entropy

(``entropy_coef`` here is the weight on the joint entropy H: lambda_entropy / act_dim for
a Gaussian actor under the published per-dimension mean, ``PPOConfig.entropy_reduction``)
    V_clipped = V_old + clip(V_new - V_old, -eps_c, eps_c)
    L_critic  = 1/B sum_b (V_clipped - R_b)^2

and the joint loss sums over agents, averaging within a group of agents that share one
actor and critic (the paper's reduced loss):

    L = sum_groups 1/|g| sum_{i in g} (L_actor^(i) + lambda_critic L_critic^(i)).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def masked_mean(x: jax.Array, mask: jax.Array) -> jax.Array:
    """Mean of ``x`` over entries where ``mask`` holds (0 when none do)."""
    m = mask.astype(x.dtype)
    return jnp.sum(x * m) / jnp.maximum(jnp.sum(m), 1.0)


def actor_loss(
    log_prob: jax.Array,
    old_log_prob: jax.Array,
    advantage: jax.Array,
    entropy: jax.Array,
    mask: jax.Array,
    clip_eps: float,
    entropy_coef: float,
) -> tuple[jax.Array, dict[str, jax.Array]]:
    """L_actor of one agent; all inputs (B,). Returns (loss, diagnostics)."""
    ratio = jnp.exp(log_prob - old_log_prob)
    surrogate = ratio * advantage
    clipped = jnp.clip(ratio, 1.0 - clip_eps, 1.0 + clip_eps) * advantage
    l_clip = -masked_mean(jnp.minimum(surrogate, clipped), mask)
    l_entropy = -masked_mean(entropy, mask)
    stats = {
        "policy_loss": l_clip,
        "entropy": -l_entropy,
        "approx_kl": masked_mean((ratio - 1.0) - (log_prob - old_log_prob), mask),
        "clip_fraction": masked_mean((jnp.abs(ratio - 1.0) > clip_eps).astype(ratio.dtype), mask),
    }
    return l_clip + entropy_coef * l_entropy, stats


def critic_loss(
    value: jax.Array, old_value: jax.Array, returns: jax.Array, mask: jax.Array, clip_eps: float
) -> jax.Array:
    """L_critic of one agent with the paper's clipped value; all inputs (B,)."""
    clipped = old_value + jnp.clip(value - old_value, -clip_eps, clip_eps)
    return masked_mean((clipped - returns) ** 2, mask)
