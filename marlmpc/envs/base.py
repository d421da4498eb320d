"""The multi-agent environment contract that MAPPO, evaluation and the CLI rely on.

Every environment is a small object holding only settings fixed when it is built (number
of worlds, config); all that changes over time lives in a pytree ``state`` that the pure,
jittable ``reset`` / ``step`` functions take and return. Agent-keyed dicts follow JaxMARL:

``obs, state = env.reset(key, level=None)``
    New episodes in every world at curriculum ``level`` (1-based; None: the config's
    ``level`` field, 1 by default). Training and evaluation always pass the level here:
    it is the one door by which a level enters (``set_level`` then changes it).
    ``obs[agent]``: (n_worlds, obs_dim[agent]) float32.
``obs, state, rewards, dones, infos = env.step(key, state, actions)``
    ``actions[agent]``: (n_worlds, act_dim[agent]) in [-1, 1] (one-hot for an agent whose
    spec is ``discrete``).
    ``rewards[agent]``: (n_worlds,); ``dones[agent]``: (n_worlds,) bool, true once the
    agent is inactive (dead) or its world's episode ended this step; ``dones["__all__"]``:
    (n_worlds,) episode ended this step. Worlds whose episode ended are reset inside
    ``step``: the returned ``obs`` and ``state`` already belong to the next episode.
    ``infos`` (all arrays with leading axis n_worlds):
      ``episode_done`` (bool), ``terminated`` (ended by an event, bool), ``truncated``
      (ended by the time limit, bool), ``success`` (the env's success flag: evader win or
      landing, bool), ``alive`` {agent: bool, before the reset}, ``mpc_state``
      {agent: (n_worlds, nx)} of the *returned* state, ``final_global_state``
      (n_worlds, state_dim) before the reset (for bootstrapping at time limits),
      ``episode_return`` {agent: float}, ``episode_length`` (int), ``level`` (int) and
      one entry per reward term ``reward_terms`` {name: (n_worlds,)}.
``env.global_state(state)``: (n_worlds, state_dim), the centralized critic's input.
``env.mpc_state(state)``: {agent: (n_worlds, nx)}, the state the agent's MPC model starts
    from (drone: 12-D [p, rpy, v, rpy rates]; rover: 6-D [x, y, theta, vx, vy, omega]).
``env.set_level(state, k)``: the same state at curriculum level ``k`` (1-based), for the
    episodes that start from then on (the curriculum's changes during training); level
    parameters are data, so this never recompiles.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Protocol

Array = Any
PyTree = Any


@dataclass(frozen=True)
class AgentSpec:
    """What a learner needs to know about one agent, fixed when the env is built.

    Attributes:
        obs_dim: length of the agent's observation vector.
        act_dim: length of its action vector (normalized to [-1, 1]).
        action_low: physical value that action -1 maps to, per component (tuple, act_dim).
        action_high: physical value that action +1 maps to (tuple, act_dim).
        mpc_model: name of the MPC model that fits this agent ("quadrotor" or "rover"; with
            ``custom_mpc``, that model's name).
        mpc_state_dim: length of ``env.mpc_state(state)[agent]``.
        log_std_init: (act_dim,) published initial log-std of the agent's Gaussian policy.
        mpc_cost: name of the agent's published MPC cost parameterization
            (``marlmpc.policies.mpc_cost.DEFAULT_COSTS``); None: ``mpc_model``'s.
        discrete: the agent chooses one of ``act_dim`` actions, received as a one-hot
            (act_dim,) vector (MLP actors only; ``action_low``/``high`` are then 0 / 1).
        custom_mpc: the agent's own MPC model and cost table, a
            ``marlmpc.policies.mpc_model.MPCModel``; MPC actors use it instead of the
            published ``mpc_model`` / ``mpc_cost`` (None: a published model).
        mpc_constraints: {name: ``marlmpc.policies.mpc_constraints.StateConstraints``},
            the soft state constraints an MPC actor of this agent may carry (chosen by
            ``actor.mpc_constraints``), with their parameters read off its observation.
    """

    obs_dim: int
    act_dim: int
    action_low: tuple[float, ...]
    action_high: tuple[float, ...]
    mpc_model: str
    mpc_state_dim: int
    log_std_init: tuple[float, ...] = (-0.5,)
    mpc_cost: str | None = None
    discrete: bool = False
    # Typed Any so that the env contract imports nothing of the MPC layer.
    custom_mpc: Any = None
    # Compared, not hashed: a dict (a group's agents must share one spec).
    mpc_constraints: Any = field(default=None, hash=False)


class MultiAgentEnv(Protocol):
    """Structural type of every registered environment (see the module docstring)."""

    n_worlds: int
    agents: tuple[str, ...]
    specs: dict[str, AgentSpec]
    # Groups of agents that share one actor (parameter sharing); each agent in one group.
    policy_groups: tuple[tuple[str, ...], ...]
    state_dim: int
    n_levels: int
    success_threshold: float  # curriculum advances at this success rate

    @property
    def obs_dim(self) -> dict[str, int]: ...

    @property
    def act_dim(self) -> dict[str, int]: ...

    def reset(
        self, key: Array, level: int | Array | None = None
    ) -> tuple[dict[str, Array], PyTree]: ...

    def step(
        self, key: Array, state: PyTree, actions: dict[str, Array]
    ) -> tuple[dict[str, Array], PyTree, dict[str, Array], dict[str, Array], dict[str, Any]]: ...

    def global_state(self, state: PyTree) -> Array: ...

    def mpc_state(self, state: PyTree) -> dict[str, Array]: ...

    def set_level(self, state: PyTree, level: int | Array) -> PyTree: ...


class SpecDims:
    """``obs_dim`` and ``act_dim`` of the contract, read off ``self.specs`` (a mixin for
    environments that hold their agents' :class:`AgentSpec` s)."""

    specs: dict[str, AgentSpec]

    @property
    def obs_dim(self) -> dict[str, int]:
        return {a: s.obs_dim for a, s in self.specs.items()}

    @property
    def act_dim(self) -> dict[str, int]:
        return {a: s.act_dim for a, s in self.specs.items()}


def with_worlds(env: MultiAgentEnv, n_worlds: int) -> MultiAgentEnv:
    """The same environment (same class and config) with ``n_worlds`` worlds.

    Training splits its worlds over devices by running this smaller copy on each shard
    (``marlmpc.mappo.sharding``). Works for environments whose constructor takes the fields
    of their ``cfg`` dataclass as keywords, as every registered one does, and for
    environments that are themselves dataclasses with an ``n_worlds`` field.
    """
    if n_worlds == env.n_worlds:
        return env
    if hasattr(env, "resized"):
        return env.resized(n_worlds)
    if dataclasses.is_dataclass(env) and "n_worlds" in {f.name for f in dataclasses.fields(env)}:
        return dataclasses.replace(env, n_worlds=n_worlds)
    cfg = getattr(env, "cfg", None)
    if cfg is None or not dataclasses.is_dataclass(cfg):
        raise TypeError(f"{type(env).__name__} has no config dataclass `cfg` to resize")
    fields = {f.name: getattr(cfg, f.name) for f in dataclasses.fields(cfg) if f.init}
    return type(env)(**{**fields, "n_worlds": n_worlds})
