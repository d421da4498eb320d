"""The PPO update: joint loss over all agents, epochs and minibatches as ``lax.scan``.

One gradient of the joint loss (``marlmpc.mappo.losses``) covers every actor and critic; it
is clipped by its global norm over all of them, then each policy group's own Adam applies
its part. A group of agents sharing an actor is thus updated once, on the pooled batch of
its agents, with the loss averaged over them.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import optax
from flax import struct

from marlmpc.mappo.config import PPOConfig
from marlmpc.mappo.learners import Learners, trainable
from marlmpc.mappo.losses import actor_loss, critic_loss, masked_mean
from marlmpc.policies import distributions
from marlmpc.policies.actors import ActorOutput


@struct.dataclass
class Batch:
    """Update samples; agent-keyed dicts of (B, ...) arrays, B = samples per agent."""

    obs: dict
    mpc_x0: dict
    warm: dict
    action: dict
    log_prob: dict
    advantage: dict
    returns: dict  # targets, in the critic's (normalized) units
    value: dict  # V_old, in the critic's units
    valid: dict
    global_state: jax.Array
    lin: dict = ()  # agent -> Linearization (linearized update) or ()

    @classmethod
    def of(cls, traj, advantage: dict, returns: dict, value: dict) -> Batch:
        """The update samples of a rollout's transitions (``marlmpc.mappo.rollout``) with
        their advantages, return targets and old values in the critic's units."""
        return cls(
            obs=traj.obs,
            mpc_x0=traj.mpc_x0,
            warm=traj.warm,
            action=traj.action,
            log_prob=traj.log_prob,
            advantage=advantage,
            returns=returns,
            value=value,
            valid=traj.valid,
            global_state=traj.global_state,
            lin=traj.lin,
        )


def entropy_weight(cfg: PPOConfig, out: ActorOutput) -> float:
    """The entropy loss's weight on an actor's joint entropy: lambda_entropy, divided by the
    action dimension for a Gaussian actor under ``entropy_reduction='mean'``."""
    if cfg.entropy_reduction == "mean" and not out.discrete:
        return cfg.entropy_coef / out.mean.shape[-1]
    return cfg.entropy_coef


def joint_loss(
    params: dict, batch: Batch, learners: Learners, cfg: PPOConfig
) -> tuple[jax.Array, dict]:
    """L(Theta, Phi) of the paper on one minibatch, with per-term diagnostics."""
    total = 0.0
    terms: dict[str, list] = {}
    for group in learners.groups:
        name = "+".join(group)
        group_total = 0.0
        lin = batch.lin if learners.linearizes(name) else None
        outs = learners.act(params, name, batch.obs, batch.mpc_x0, batch.warm, lin=lin)
        for index, agent in enumerate(group):
            out = outs[agent]
            logp = distributions.log_prob(out, batch.action[agent])
            entropy = distributions.entropy(out)
            mask = batch.valid[agent]
            l_actor, stats = actor_loss(
                logp,
                batch.log_prob[agent],
                batch.advantage[agent],
                entropy,
                mask,
                cfg.clip_eps,
                entropy_weight(cfg, out),
            )
            v = learners.value(params, name, index, batch.global_state)
            l_critic = critic_loss(
                v, batch.value[agent], batch.returns[agent], mask, cfg.value_clip_eps
            )
            group_total = group_total + l_actor + cfg.value_coef * l_critic
            stats["value_loss"] = l_critic
            # Over valid samples only, like the rollout's mpc_nonconverged.
            stats["mpc_nonconverged"] = masked_mean(1.0 - out.converged.astype(jnp.float32), mask)
            for k, val in stats.items():
                terms.setdefault(k, []).append(val)
        total = total + group_total / len(group)
    diag = {k: jnp.mean(jnp.stack(v)) for k, v in terms.items()}
    return total, diag


def make_optimizers(learners: Learners, cfg: PPOConfig, total_steps: int) -> dict:
    """One Adam per policy group (over its ``trainable`` parameters), with the (optionally
    linearly decaying) learning rate."""
    if cfg.lr_end is None:
        lr = cfg.lr
    else:
        lr = optax.linear_schedule(cfg.lr, cfg.lr_end, max(1, total_steps))
    return {name: optax.adam(lr) for name in learners.names}


def update(
    params: dict,
    opt_state: dict,
    batch: Batch,
    key: jax.Array,
    learners: Learners,
    optimizers: dict,
    cfg: PPOConfig,
) -> tuple[dict, dict, dict]:
    """``cfg.epochs`` passes of ``cfg.minibatches`` gradient steps; returns mean diagnostics."""
    n = batch.global_state.shape[0]
    if n % cfg.minibatches:
        raise ValueError(f"{n} samples do not split into {cfg.minibatches} equal minibatches")
    size = n // cfg.minibatches
    grad_fn = jax.value_and_grad(joint_loss, has_aux=True)

    def step(carry, mb: Batch):
        p, o = carry
        (loss, diag), grads = grad_fn(p, mb, learners, cfg)
        grads = {name: trainable(g) for name, g in grads.items()}
        norm = optax.tree.norm(grads)
        scale = jnp.minimum(1.0, cfg.max_grad_norm / (norm + 1e-12))
        grads = jax.tree.map(lambda g: g * scale, grads)
        new_p, new_o = {}, {}
        for name, opt in optimizers.items():
            train_p = trainable(p[name])
            upd, new_o[name] = opt.update(grads[name], o[name], train_p)
            new_p[name] = {**p[name], **optax.apply_updates(train_p, upd)}
        return (new_p, new_o), {**diag, "loss": loss, "grad_norm": norm}

    def epoch(carry, k):
        perm = jax.random.permutation(k, n)
        shuffled = jax.tree.map(
            lambda x: x[perm].reshape((cfg.minibatches, size) + x.shape[1:]), batch
        )
        return jax.lax.scan(step, carry, shuffled)

    (params, opt_state), diag = jax.lax.scan(
        epoch, (params, opt_state), jax.random.split(key, cfg.epochs)
    )
    return params, opt_state, jax.tree.map(jnp.mean, diag)
