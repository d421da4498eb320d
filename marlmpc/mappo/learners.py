"""The learning agents of one environment: policy groups, their actors and critics.

Agents listed together in ``env.policy_groups`` share one actor and one critic (parameter
sharing); every other agent has its own. The critic of a group sees the env's global
state followed by a one-hot of the agent's index inside its group.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp

from marlmpc.envs.base import AgentSpec, MultiAgentEnv
from marlmpc.mappo.config import ActorConfig, CriticConfig
from marlmpc.policies import Critic, MLPActor


def group_name(agents: tuple[str, ...]) -> str:
    """Key of a policy group in parameter dicts, e.g. 'evader_0+evader_1'."""
    return "+".join(agents)


def make_actor(config: ActorConfig, spec: AgentSpec):
    """The actor of one agent (MLPActor or MPCActor) built from its AgentSpec."""
    if config.kind == "mlp":
        return MLPActor(spec.obs_dim, spec.act_dim, tuple(config.hidden), config.log_std_init)
    if config.kind == "mpc":
        from marlmpc.policies.mpc_actor import make_mpc_actor

        return make_mpc_actor(
            spec.obs_dim,
            spec.mpc_model,
            spec.action_low,
            spec.action_high,
            hidden=tuple(config.hidden),
            log_std_init=config.log_std_init,
            horizon=config.mpc_horizon,
            dt=config.mpc_dt,
            weight_log10_range=tuple(config.weight_log10_range),
            position_offset=config.position_offset,
            drone_mass=config.drone_mass,
            iterations=config.mpc_iterations,
            velocity_prior=config.mpc_velocity_prior,
            position_reference=config.mpc_position_reference,
            position_prior=config.mpc_position_prior,
            weight_prior=_model_groups(config.mpc_weight_prior, spec.mpc_model),
            reference_prior=_model_groups(
                config.mpc_reference_prior, spec.mpc_model, "mpc_reference_prior"
            ),
        )
    raise ValueError(f"actor.kind must be 'mlp' or 'mpc', got {config.kind!r}")


def _model_groups(
    prior: dict[str, float] | None, model: str, field: str = "mpc_weight_prior"
) -> dict[str, float] | None:
    """The entries of ``prior`` that name weight groups of ``model``; unknown names raise."""
    if not prior:
        return None
    from marlmpc.policies.mpc_actor import COST_GROUPS

    known = {g for groups in COST_GROUPS.values() for g in groups}
    unknown = sorted(set(prior) - known)
    if unknown:
        raise ValueError(f"actor.{field}: unknown groups {unknown}; known: {sorted(known)}")
    return {k: v for k, v in prior.items() if k in COST_GROUPS[model]} or None


@dataclass(frozen=True)
class Learners:
    """Policy groups with their actor and critic objects (settings only, no parameters)."""

    groups: tuple[tuple[str, ...], ...]
    actors: dict
    critics: dict
    state_dim: int

    @classmethod
    def build(cls, env: MultiAgentEnv, actor: ActorConfig, critic: CriticConfig) -> Learners:
        groups = tuple(tuple(g) for g in env.policy_groups)
        flat = [a for g in groups for a in g]
        if sorted(flat) != sorted(env.agents) or len(set(flat)) != len(flat):
            raise ValueError(
                f"env.policy_groups {groups} must list each of {env.agents} exactly once"
            )
        actors, critics = {}, {}
        for g in groups:
            specs = {env.specs[a] for a in g}
            if len(specs) != 1:
                raise ValueError(f"agents {g} share a policy but have different AgentSpecs")
            actors[group_name(g)] = make_actor(actor, env.specs[g[0]])
            critics[group_name(g)] = Critic(env.state_dim + len(g), tuple(critic.hidden))
        return cls(groups, actors, critics, env.state_dim)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(group_name(g) for g in self.groups)

    def members(self):
        """(group name, index in group, agent) for every agent, in group order."""
        return [(group_name(g), i, a) for g in self.groups for i, a in enumerate(g)]

    def init(self, key: jax.Array) -> dict:
        """Fresh parameters {group: {"actor": ..., "critic": ...}}."""
        params = {}
        for name, k in zip(self.names, jax.random.split(key, len(self.groups)), strict=True):
            ka, kc = jax.random.split(k)
            params[name] = {
                "actor": self.actors[name].init(ka),
                "critic": self.critics[name].init(kc),
            }
        return params

    def act(self, params: dict, name: str, obs: dict, mpc_x0: dict, warm: dict) -> dict:
        """Evaluate group ``name``'s actor on all its agents in one batched call.

        The agents' (B, ...) inputs are stacked along the batch axis (one MPC solve per
        group, not per agent) and the ActorOutput is split back: {agent: ActorOutput}.
        """
        agents = self.groups[self.names.index(name)]
        stack = lambda d: jax.tree.map(lambda *xs: jnp.concatenate(xs), *[d[a] for a in agents])  # noqa: E731
        out = self.actors[name](params[name]["actor"], stack(obs), stack(mpc_x0), stack(warm))
        b = obs[agents[0]].shape[0]
        result = {}
        for i, a in enumerate(agents):
            part = lambda x, i=i: x[i * b : (i + 1) * b]  # noqa: E731
            result[a] = out.replace(
                mean=part(out.mean),
                warm=jax.tree.map(part, out.warm),
                converged=part(out.converged),
            )
        return result

    def value(self, params: dict, name: str, index: int, global_state: jax.Array) -> jax.Array:
        """Critic output (W,) of agent ``index`` of group ``name`` on (W, state_dim) states."""
        size = len(self.groups[self.names.index(name)])
        one_hot = jnp.broadcast_to(jax.nn.one_hot(index, size), global_state.shape[:-1] + (size,))
        x = jnp.concatenate([global_state, one_hot.astype(global_state.dtype)], axis=-1)
        return self.critics[name](params[name]["critic"], x)
