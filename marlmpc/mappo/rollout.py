"""Collecting a rollout: ``lax.scan`` over env steps with every actor and critic.

Per step and agent the transition stores what the update needs to re-evaluate the policy
exactly as it acted: the observation, the MPC initial state and the warm start the MPC
actor used (the MPC is re-solved from these in every minibatch), or, for the linearized
update, the first-order model of its mean (``Linearization``), the raw Gaussian sample
(the env receives it clipped to [-1, 1]), its log-probability and the critic's value.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from marlmpc.envs.base import MultiAgentEnv
from marlmpc.mappo.learners import Learners
from marlmpc.policies import distributions


@struct.dataclass
class Carry:
    """What persists between env steps (W = n_worlds)."""

    env_state: object
    obs: dict  # agent -> (W, obs_dim)
    active: dict  # agent -> (W,) bool, the agent acts in its episode
    warm: dict  # agent -> actor warm-start pytree of (W, ...) arrays


@struct.dataclass
class Transition:
    """One env step of all worlds; agent-keyed dicts of (W, ...) arrays."""

    obs: dict
    mpc_x0: dict
    warm: dict
    action: dict  # raw Gaussian sample (or one-hot choice), (W, act_dim)
    log_prob: dict  # (W,)
    value: dict  # (W,) V(s_t), return units
    reward: dict  # (W,)
    valid: dict  # (W,) bool, agent active at t
    cont: dict  # (W,) bool, agent active at t+1 in the same episode
    boot: dict  # (W,) V(final state) at a time limit with the agent alive, else 0
    converged: dict  # (W,) bool, the actor's MPC converged
    violation: dict  # (W,) largest slack of the MPC's soft state constraints (0 without)
    lin: dict  # agent -> Linearization of the MPC actor's mean (linearized update), else ()
    global_state: jax.Array  # (W, state_dim)
    episode_done: jax.Array  # (W,) bool
    success: jax.Array  # (W,) bool
    episode_return: jax.Array  # (W,) mean over agents, valid where episode_done
    episode_length: jax.Array  # (W,)


def values_of(learners: Learners, params, value_scale, global_state) -> dict:
    """V(s) per agent in return units: the critic's normalized output de-standardized."""
    out = {}
    for name, index, agent in learners.members():
        mean, std = value_scale[name]
        out[agent] = learners.value(params, name, index, global_state) * std + mean
    return out


def rollout(
    env: MultiAgentEnv,
    learners: Learners,
    params: dict,
    value_scale: dict,
    carry: Carry,
    key: jax.Array,
    length: int,
    deterministic: bool = False,
) -> tuple[Carry, Transition]:
    """Run ``length`` steps of all worlds; returns the final carry and stacked transitions.

    ``value_scale``: {group: (mean, std)} of the critic's value normalization;
    ``deterministic``: act with the distributions' modes (evaluation) instead of samples.
    """

    def one_step(c: Carry, k):
        k_act, k_env = jax.random.split(k)
        gs = env.global_state(c.env_state)
        x0 = env.mpc_state(c.env_state)
        values = values_of(learners, params, value_scale, gs)
        outs, lins = {}, {}
        for name in learners.names:
            if learners.linearizes(name) and not deterministic:
                out, lin = learners.act_with_sensitivity(params, name, c.obs, x0, c.warm)
                outs.update(out)
                lins.update(lin)
            else:
                outs.update(learners.act(params, name, c.obs, x0, c.warm))
                lins.update({a: () for a in learners.groups[learners.names.index(name)]})
        actions, logps, warms, conv, viol = {}, {}, {}, {}, {}
        act_keys = jax.random.split(k_act, len(env.agents))
        for agent, ka in zip(env.agents, act_keys, strict=True):
            out = outs[agent]
            actions[agent] = distributions.sample(out, ka, deterministic)
            logps[agent] = distributions.log_prob(out, actions[agent])
            conv[agent] = out.converged
            viol[agent] = (
                jnp.zeros(out.converged.shape, jnp.float32)
                if out.violation is None
                else out.violation.astype(jnp.float32)
            )
        env_actions = {a: jnp.clip(u, -1.0, 1.0) for a, u in actions.items()}
        for name, _, agent in learners.members():
            warms[agent] = learners.actors[name].record(outs[agent].warm, env_actions[agent])
        obs, env_state, rewards, _, infos = env.step(k_env, c.env_state, env_actions)
        done = infos["episode_done"]
        final_values = values_of(learners, params, value_scale, infos["final_global_state"])
        cont, boot, active, next_warm = {}, {}, {}, {}
        for name, _, agent in learners.members():
            alive_after = infos["alive"][agent]
            cont[agent] = c.active[agent] & alive_after & ~done
            at_limit = c.active[agent] & alive_after & infos["truncated"]
            boot[agent] = jnp.where(at_limit, final_values[agent], 0.0)
            active[agent] = jnp.where(done, True, alive_after)
            cold = learners.actors[name].cold_start(done.shape[0])
            next_warm[agent] = jax.tree.map(
                lambda fresh, used: jnp.where(
                    done.reshape((-1,) + (1,) * (used.ndim - 1)), fresh, used
                ),
                cold,
                warms[agent],
            )
        ep_return = jnp.mean(jnp.stack([infos["episode_return"][a] for a in env.agents]), 0)
        tr = Transition(
            obs=c.obs,
            mpc_x0=x0,
            warm=c.warm,
            action=actions,
            log_prob=logps,
            value=values,
            reward={a: rewards[a] for a in env.agents},
            valid=c.active,
            cont=cont,
            boot=boot,
            converged=conv,
            violation=viol,
            lin=lins,
            global_state=gs,
            episode_done=done,
            success=infos["success"],
            episode_return=ep_return,
            episode_length=infos["episode_length"],
        )
        return Carry(env_state, obs, active, next_warm), tr

    return jax.lax.scan(one_step, carry, jax.random.split(key, length))
