"""The learning agents of one environment: policy groups, their actors and critics.

Agents listed together in ``env.policy_groups`` share one actor and one critic (parameter
sharing); every other agent has its own. The critic of a group sees the env's global
state followed by a one-hot of the agent's index inside its group.

With ``normalize_inputs`` each group's parameters also hold running statistics of its
actors' observations (``obs_norm``) and of the global state (``state_norm``); the actor
network and the critic see standardized inputs (the MPC's initial state stays physical).
The statistics are not trained by the optimizer: MAPPO merges each rollout into them.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from marlmpc.envs.base import AgentSpec, MultiAgentEnv
from marlmpc.mappo.config import ActorConfig, CriticConfig
from marlmpc.mappo.normalization import RunningStats
from marlmpc.policies import Critic, MLPActor

TRAINABLE = ("actor", "critic")
"""Keys of a group's parameters that the optimizer trains (the rest are input statistics)."""


def trainable(group_params: dict) -> dict:
    """The optimizer's part of one group's parameters."""
    return {k: group_params[k] for k in TRAINABLE}


def group_name(agents: tuple[str, ...]) -> str:
    """Key of a policy group in parameter dicts, e.g. 'evader_0+evader_1'."""
    return "+".join(agents)


def make_actor(config: ActorConfig, spec: AgentSpec, env_specs: Iterable[AgentSpec] | None = None):
    """The actor of one agent (MLPActor or MPCActor) built from its AgentSpec.

    An MPC actor drives the agent's own model (``spec.custom_mpc``) if it has one, else
    the published model ``spec.mpc_cost or spec.mpc_model``. ``env_specs`` are the specs of
    every agent of the env: each group named in ``config.mpc_cost`` must belong to one of
    their cost tables (None: ``spec``'s alone).
    """
    for field in ("mpc_delay_steps", "mpc_thrust_adaptation_s"):
        if config.kind == "mlp" and getattr(config, field):
            raise ValueError(f"actor.{field} is a setting of MPC actors; an MLP has no model")
    for field in ("mpc_constraints", "mpc_constraint_penalty"):
        if config.kind == "mlp" and getattr(config, field) is not None:
            raise ValueError(f"actor.{field} is a setting of MPC actors; an MLP has no model")
    if config.kind == "mpc" and config.mlp_mean != "linear":
        raise ValueError("actor.mlp_mean is a setting of MLP actors; the MPC bounds its own")
    if config.kind == "mpc" and config.mlp_action_history:
        raise ValueError(
            "actor.mlp_action_history is a setting of MLP actors; an MPC actor compensates a"
            " latency with actor.mpc_delay_steps"
        )
    log_std = spec.log_std_init if config.log_std_init is None else config.log_std_init
    log_std = tuple(float(v) for v in np.broadcast_to(np.asarray(log_std, float), (spec.act_dim,)))
    if config.kind == "mlp":
        if spec.discrete and config.mlp_mean != "linear":
            raise ValueError(
                f"actor.mlp_mean {config.mlp_mean!r} bounds a Gaussian mean; this env's actions"
                " are discrete (use 'linear')"
            )
        return MLPActor(
            spec.obs_dim,
            spec.act_dim,
            tuple(config.hidden),
            log_std,
            spec.discrete,
            tanh_mean=config.mlp_mean == "tanh",
            action_history=config.mlp_action_history,
        )
    if config.kind == "mpc" and spec.discrete:
        raise ValueError("actor.kind 'mpc' needs continuous actions; this env's are discrete")
    if config.kind == "mpc":
        from marlmpc.policies.mpc_actor import make_mpc_actor
        from marlmpc.policies.mpc_model import published_model

        _check_cost_groups(config.mpc_cost, (spec,) if env_specs is None else tuple(env_specs))
        if spec.custom_mpc is not None and spec.mpc_cost is not None:
            raise ValueError(
                f"AgentSpec sets both custom_mpc ({spec.custom_mpc.name}) and mpc_cost"
                f" ({spec.mpc_cost!r}); a custom model carries its own cost table"
            )
        model = spec.custom_mpc or published_model(
            spec.mpc_cost or spec.mpc_model, config.drone_mass
        )
        actor = make_mpc_actor(
            spec.obs_dim,
            model,
            spec.action_low,
            spec.action_high,
            hidden=tuple(config.hidden),
            log_std_init=log_std,
            horizon=config.mpc_horizon,
            dt=config.mpc_dt,
            drone_mass=config.drone_mass,
            iterations=config.mpc_iterations,
            cost_overrides=config.mpc_cost,
            delay_steps=config.mpc_delay_steps,
            constraints=_constraints(config.mpc_constraints, spec, config.mpc_constraint_penalty),
            thrust_adaptation_s=config.mpc_thrust_adaptation_s if model.gain_ocp else 0.0,
            hessian=None if config.mpc_hessian == "model" else config.mpc_hessian,
        )
        if actor.state_dim != spec.mpc_state_dim:
            raise ValueError(
                f"the agent's MPC state has {spec.mpc_state_dim} components"
                f" (AgentSpec.mpc_state_dim), its MPC model {actor.state_dim} states"
            )
        return actor
    raise ValueError(f"actor.kind must be 'mlp' or 'mpc', got {config.kind!r}")


def _context(actor, obs: dict, stack) -> dict:
    """``{"context": raw observations}`` for an actor with state constraints (they read the
    unstandardized observation), else ``{}``."""
    if getattr(actor, "constraints", None) is None:
        return {}
    return {"context": stack(obs)}


def _constraints(name: str | None, spec: AgentSpec, penalty: float | None = None):
    """The agent's constraint set ``name`` (``AgentSpec.mpc_constraints``) with its penalty
    replaced by ``penalty`` unless None, or None (also where the env offers the name with
    None: that agent carries none under it)."""
    if penalty is not None and not (math.isfinite(penalty) and penalty > 0):
        raise ValueError(f"actor.mpc_constraint_penalty must be positive and finite, got {penalty}")
    if name is None:
        if penalty is not None:
            raise ValueError(
                "actor.mpc_constraint_penalty weighs soft constraints; set actor.mpc_constraints"
            )
        return None
    offered = spec.mpc_constraints or {}
    if name not in offered:
        known = ", ".join(sorted(offered)) or "none"
        raise ValueError(
            f"actor.mpc_constraints: this env offers no constraint set {name!r}; offered: {known}"
        )
    chosen = offered[name]
    if chosen is None or penalty is None:
        return chosen
    return dataclasses.replace(chosen, penalty=float(penalty))


def _check_cost_groups(overrides: dict | None, specs: tuple[AgentSpec, ...]) -> None:
    """Raise naming any group of ``actor.mpc_cost`` that no cost table of ``specs`` has.

    An agent with its own model (``custom_mpc``) knows its table's groups; one with a
    published model knows every published group (one preset serves agents of both
    published models).
    """
    from marlmpc.policies.mpc_actor import COST_GROUPS

    published = {g for groups in COST_GROUPS.values() for g in groups}
    known: set[str] = set()
    for s in specs:
        known |= published if s.custom_mpc is None else set(s.custom_mpc.costs)
    unknown = sorted(set(overrides or {}) - known)
    if unknown:
        raise ValueError(f"actor.mpc_cost: unknown groups {unknown}; known: {sorted(known)}")


@dataclass(frozen=True)
class Learners:
    """Policy groups with their actor and critic objects (settings only, no parameters)."""

    groups: tuple[tuple[str, ...], ...]
    actors: dict
    critics: dict
    state_dim: int
    normalize_inputs: bool = False
    linearized: bool = False

    @classmethod
    def build(
        cls,
        env: MultiAgentEnv,
        actor: ActorConfig,
        critic: CriticConfig,
        normalize_inputs: bool = False,
        linearized: bool = False,
    ) -> Learners:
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
            actors[group_name(g)] = make_actor(actor, env.specs[g[0]], env.specs.values())
            critics[group_name(g)] = Critic(env.state_dim + len(g), tuple(critic.hidden))
        if actor.mpc_thrust_adaptation_s and not any(
            getattr(a, "adaptation", None) is not None for a in actors.values()
        ):
            raise ValueError(
                "actor.mpc_thrust_adaptation_s is set but no agent's MPC model has a thrust"
                " gain to adapt (only the quadrotor's has)"
            )
        return cls(groups, actors, critics, env.state_dim, normalize_inputs, linearized)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(group_name(g) for g in self.groups)

    def members(self):
        """(group name, index in group, agent) for every agent, in group order."""
        return [(group_name(g), i, a) for g in self.groups for i, a in enumerate(g)]

    def init(self, key: jax.Array) -> dict:
        """Fresh parameters {group: {"actor": ..., "critic": ...}} (plus empty ``obs_norm`` and
        ``state_norm`` statistics with ``normalize_inputs``)."""
        params = {}
        for name, k in zip(self.names, jax.random.split(key, len(self.groups)), strict=True):
            ka, kc = jax.random.split(k)
            params[name] = {
                "actor": self.actors[name].init(ka),
                "critic": self.critics[name].init(kc),
            }
            if self.normalize_inputs:
                params[name]["obs_norm"] = RunningStats.init((self.actors[name].obs_dim,))
                params[name]["state_norm"] = RunningStats.init((self.state_dim,))
        return params

    def merge_inputs(self, params: dict, obs: dict, global_state: jax.Array, valid: dict) -> dict:
        """``params`` with each group's input statistics updated from a rollout.

        Args:
            obs: {agent: (..., obs_dim)}; global_state: (..., state_dim); valid: {agent:
                (...)} bool (samples of inactive agents do not count). The global state
                counts where any agent of the group is valid.
        """
        if not self.normalize_inputs:
            return params
        out = dict(params)
        for g, name in zip(self.groups, self.names, strict=True):
            x = jnp.stack([obs[a] for a in g])
            mask = jnp.stack([valid[a] for a in g])
            state_mask = mask.any(axis=0)
            p = dict(params[name])
            p["obs_norm"] = p["obs_norm"].merge(x, mask)
            p["state_norm"] = p["state_norm"].merge(global_state, state_mask)
            out[name] = p
        return out

    def linearizes(self, name: str) -> bool:
        """Whether group ``name``'s update uses the first-order MPC model (``linearized``
        and an MPC actor)."""
        return self.linearized and hasattr(self.actors[name], "linearized")

    def act(
        self,
        params: dict,
        name: str,
        obs: dict,
        mpc_x0: dict,
        warm: dict,
        lin: dict | None = None,
    ) -> dict:
        """Evaluate group ``name``'s actor on all its agents in one batched call.

        The agents' (B, ...) inputs are stacked along the batch axis (one MPC solve per
        group, not per agent) and the ActorOutput is split back: {agent: ActorOutput}.
        With ``lin`` ({agent: Linearization} from :meth:`act_with_sensitivity`) an MPC actor
        is evaluated by its first-order model instead of solving the MPC.
        """
        agents, x, stack = self._inputs(params, name, obs)
        actor = self.actors[name]
        if lin is not None and self.linearizes(name):
            out = actor.linearized(params[name]["actor"], x, stack(lin))
        else:
            out = actor(
                params[name]["actor"], x, stack(mpc_x0), stack(warm), **_context(actor, obs, stack)
            )
        return self._split(agents, obs, out)

    def act_with_sensitivity(
        self, params: dict, name: str, obs: dict, mpc_x0: dict, warm: dict
    ) -> tuple[dict, dict]:
        """As :meth:`act`, plus {agent: Linearization} of each MPC actor's mean (``()`` for
        groups that do not linearize)."""
        agents, x, stack = self._inputs(params, name, obs)
        actor = self.actors[name]
        context = _context(actor, obs, stack)
        if not self.linearizes(name):
            out = actor(params[name]["actor"], x, stack(mpc_x0), stack(warm), **context)
            return self._split(agents, obs, out), {a: () for a in agents}
        out, lin = actor.act_with_sensitivity(
            params[name]["actor"], x, stack(mpc_x0), stack(warm), **context
        )
        b = obs[agents[0]].shape[0]
        lins = {
            a: jax.tree.map(lambda v, i=i: v[i * b : (i + 1) * b], lin)
            for i, a in enumerate(agents)
        }
        return self._split(agents, obs, out), lins

    def _inputs(self, params: dict, name: str, obs: dict):
        agents = self.groups[self.names.index(name)]
        stack = lambda d: jax.tree.map(lambda *xs: jnp.concatenate(xs), *[d[a] for a in agents])  # noqa: E731
        x = stack(obs)
        if "obs_norm" in params[name]:
            x = params[name]["obs_norm"].standardize(x)
        return agents, x, stack

    @staticmethod
    def _split(agents, obs: dict, out) -> dict:
        b = obs[agents[0]].shape[0]
        result = {}
        for i, a in enumerate(agents):
            part = lambda x, i=i: x[i * b : (i + 1) * b]  # noqa: E731
            result[a] = out.replace(
                mean=part(out.mean),
                warm=jax.tree.map(part, out.warm),
                converged=part(out.converged),
                violation=None if out.violation is None else part(out.violation),
            )
        return result

    def value(self, params: dict, name: str, index: int, global_state: jax.Array) -> jax.Array:
        """Critic output (W,) of agent ``index`` of group ``name`` on (W, state_dim) states."""
        size = len(self.groups[self.names.index(name)])
        if "state_norm" in params[name]:
            global_state = params[name]["state_norm"].standardize(global_state)
        one_hot = jnp.broadcast_to(jax.nn.one_hot(index, size), global_state.shape[:-1] + (size,))
        x = jnp.concatenate([global_state, one_hot.astype(global_state.dtype)], axis=-1)
        return self.critics[name](params[name]["critic"], x)
