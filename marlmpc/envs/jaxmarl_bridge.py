"""JaxMARL interoperability, both ways (optional extra: ``pip install 'marlmpc[jaxmarl]'``).

- :class:`FromJaxMARL`: any JaxMARL environment as a marlmpc ``MultiAgentEnv`` (W worlds
  in one object), so that ``marlmpc train PRESET --env jaxmarl:MPE_simple_spread_v3``
  trains on it. ``make("jaxmarl:<name>", n_worlds=W, **kwargs)`` builds one.
- :func:`to_jaxmarl`: a marlmpc environment as a ``jaxmarl.environments.MultiAgentEnv``
  (one world, per JaxMARL's convention; ``jax.vmap`` it for many), so that JaxMARL users
  can train on pursuit-evasion and landing with their own algorithms.

Conventions of the JaxMARL side, kept exactly: world w of a :class:`FromJaxMARL` step with
key k uses ``jax.random.split(k, W)[w]`` and JaxMARL's own auto-reset (``step_env`` with
the first half of that key, ``reset`` with the second), so it reproduces ``env.step`` of
the wrapped environment bit for bit. Discrete actions travel as one-hot vectors on our
side (``AgentSpec.discrete``) and as integer indices on JaxMARL's; Box actions as [-1, 1]
on ours, mapped affinely onto the box.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from marlmpc.envs.base import AgentSpec, MultiAgentEnv, SpecDims, with_worlds

PREFIX = "jaxmarl:"
INSTALL_HINT = "JaxMARL is not installed: pip install 'marlmpc[jaxmarl]' (jaxmarl 0.2.0)"


def _jaxmarl():
    try:
        import jaxmarl
    except ImportError as err:
        raise ImportError(INSTALL_HINT) from err
    return jaxmarl


@struct.dataclass
class BridgeState:
    """State of W JaxMARL worlds seen through :class:`FromJaxMARL`.

    Attributes:
        inner: the wrapped environment's state, every leaf with leading axis W.
        obs: {agent: (W, obs_dim)} the current observations (the global state's parts).
        episode_return: {agent: (W,)} reward summed since the episode began.
        episode_length: (W,) int32 steps since the episode began.
    """

    inner: Any
    obs: dict
    episode_return: dict
    episode_length: jax.Array


def _space_spec(agent: str, obs_space, act_space) -> AgentSpec:
    spaces = _jaxmarl().environments.spaces
    if len(obs_space.shape) != 1:
        raise ValueError(f"{agent}: observations of shape {obs_space.shape}; only 1-D are bridged")
    if isinstance(act_space, spaces.Discrete):
        n = int(act_space.n)
        return AgentSpec(int(obs_space.shape[0]), n, (0.0,) * n, (1.0,) * n, "", 0, discrete=True)
    if isinstance(act_space, spaces.Box) and len(act_space.shape) == 1:
        d = int(act_space.shape[0])
        low = np.broadcast_to(np.asarray(act_space.low, float), (d,))
        high = np.broadcast_to(np.asarray(act_space.high, float), (d,))
        if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high))):
            raise ValueError(f"{agent}: unbounded Box actions cannot map onto [-1, 1]")
        return AgentSpec(int(obs_space.shape[0]), d, tuple(low), tuple(high), "", 0)
    raise ValueError(f"{agent}: action space {type(act_space).__name__} is not bridged")


@dataclass(frozen=True)
class FromJaxMARL(SpecDims):
    """The JaxMARL environment ``name`` (built by ``jaxmarl.make(name, **kwargs)``) with
    ``n_worlds`` worlds under the marlmpc contract (``marlmpc.envs.base``).

    Agents with equal specs share a policy (JaxMARL's baselines share one among all); the
    critic's global state is every agent's observation concatenated in agent order (as
    JaxMARL's MAPPO builds its world state for MPE). An episode that ends when the state's
    ``step`` reaches the env's ``max_steps`` counts as truncated (the critic bootstraps);
    any other end as terminated. One curriculum level; ``success`` is always false.
    """

    name: str
    n_worlds: int = 128
    kwargs: tuple[tuple[str, Any], ...] = ()
    """Keyword arguments of ``jaxmarl.make`` as sorted (name, value) pairs (hashable)."""

    n_levels = 1
    success_threshold = 1.0

    def __post_init__(self):
        if self.n_worlds < 1:
            raise ValueError(f"n_worlds must be >= 1, got {self.n_worlds}")
        jaxmarl = _jaxmarl()
        try:
            env = jaxmarl.make(self.name, **dict(self.kwargs))
        except ValueError as err:
            raise KeyError(f"unknown JaxMARL environment {self.name!r}: {err}") from err
        object.__setattr__(self, "inner", env)
        agents = tuple(env.agents)
        specs = {a: _space_spec(a, env.observation_space(a), env.action_space(a)) for a in agents}
        groups: dict[AgentSpec, list[str]] = {}
        for a in agents:
            groups.setdefault(specs[a], []).append(a)
        object.__setattr__(self, "agents", agents)
        object.__setattr__(self, "specs", specs)
        object.__setattr__(self, "policy_groups", tuple(tuple(g) for g in groups.values()))
        object.__setattr__(self, "state_dim", sum(s.obs_dim for s in specs.values()))

    def _to_inner(self, actions: dict) -> dict:
        out = {}
        for a, u in actions.items():
            spec = self.specs[a]
            if spec.discrete:
                out[a] = jnp.argmax(u, axis=-1)
            else:
                low, high = jnp.asarray(spec.action_low), jnp.asarray(spec.action_high)
                out[a] = low + (jnp.clip(u, -1.0, 1.0) + 1.0) * 0.5 * (high - low)
        return out

    def _obs(self, obs: dict) -> dict:
        return {a: obs[a].astype(jnp.float32) for a in self.agents}

    def reset(
        self, key: jax.Array, level: int | jax.Array | None = None
    ) -> tuple[dict, BridgeState]:
        """New episodes in every world; ``level`` is accepted for the contract (a JaxMARL
        env has one level) and ignored."""
        del level
        obs, inner = jax.vmap(self.inner.reset)(jax.random.split(key, self.n_worlds))
        obs = self._obs(obs)
        zeros = jnp.zeros((self.n_worlds,), jnp.float32)
        ret = {a: zeros for a in self.agents}
        return obs, BridgeState(inner, obs, ret, jnp.zeros((self.n_worlds,), jnp.int32))

    def step(self, key: jax.Array, state: BridgeState, actions: dict):
        def one(k, s, a):
            k_step, k_reset = jax.random.split(k)
            obs_st, s_st, rew, dones, _ = self.inner.step_env(k_step, s, a)
            obs_re, s_re = self.inner.reset(k_reset)
            done = dones["__all__"]
            s_next = jax.tree.map(lambda x, y: jax.lax.select(done, x, y), s_re, s_st)
            obs_next = jax.tree.map(lambda x, y: jax.lax.select(done, x, y), obs_re, obs_st)
            return obs_st, obs_next, s_st, s_next, rew, dones

        keys = jax.random.split(key, self.n_worlds)
        obs_st, obs_next, s_st, s_next, rew, dones = jax.vmap(one)(
            keys, state.inner, self._to_inner(actions)
        )
        done = dones["__all__"]
        rewards = {a: rew[a].astype(jnp.float32) for a in self.agents}
        ep_return = {a: state.episode_return[a] + rewards[a] for a in self.agents}
        ep_length = state.episode_length + 1
        step_count, max_steps = getattr(s_st, "step", None), getattr(self.inner, "max_steps", None)
        if step_count is None or max_steps is None:
            truncated = jnp.zeros_like(done)
        else:
            truncated = done & (step_count >= max_steps)
        obs_next, obs_st = self._obs(obs_next), self._obs(obs_st)
        infos = {
            "episode_done": done,
            "terminated": done & ~truncated,
            "truncated": truncated,
            "success": jnp.zeros_like(done),
            "alive": {a: ~dones[a] | done for a in self.agents},
            "mpc_state": {a: jnp.zeros((self.n_worlds, 0)) for a in self.agents},
            "final_global_state": self._concat(obs_st),
            "episode_return": ep_return,
            "episode_length": ep_length,
            "level": jnp.ones((self.n_worlds,), jnp.int32),
            "reward_terms": {},
        }

        def keep(x):
            return jnp.where(done, jnp.zeros_like(x), x)

        next_state = BridgeState(
            s_next, obs_next, {a: keep(r) for a, r in ep_return.items()}, keep(ep_length)
        )
        out_dones = {a: dones[a] | done for a in self.agents}
        out_dones["__all__"] = done
        return obs_next, next_state, rewards, out_dones, infos

    def _concat(self, obs: dict) -> jax.Array:
        return jnp.concatenate([obs[a] for a in self.agents], axis=-1)

    def global_state(self, state: BridgeState) -> jax.Array:
        """(W, state_dim): every agent's observation, concatenated in agent order."""
        return self._concat(state.obs)

    def mpc_state(self, state: BridgeState) -> dict:
        """No MPC model: {agent: (W, 0)}."""
        return {a: jnp.zeros((self.n_worlds, 0)) for a in self.agents}

    def set_level(self, state: BridgeState, level) -> BridgeState:
        """One level only: the state unchanged."""
        del level
        return state


def from_jaxmarl(name: str, n_worlds: int = 128, **kwargs) -> FromJaxMARL:
    """``make("jaxmarl:<name>", ...)``: the JaxMARL env ``name`` with ``n_worlds`` worlds."""
    return FromJaxMARL(name, n_worlds, tuple(sorted(kwargs.items())))


@functools.cache
def _to_jaxmarl_class():
    jaxmarl = _jaxmarl()
    spaces = jaxmarl.environments.spaces

    class ToJaxMARL(jaxmarl.environments.MultiAgentEnv):
        """One world of a marlmpc environment under JaxMARL's ``MultiAgentEnv`` API.

        Observations (obs_dim,) float32 and rewards () per agent; Box(-1, 1) actions, or
        Discrete(n) indices for a ``discrete`` agent. The wrapped env resets itself when an
        episode ends (as JaxMARL's ``step`` does); ``infos`` are the env's, for this world.
        """

        def __init__(self, env: MultiAgentEnv):
            super().__init__(num_agents=len(env.agents))
            self.env = with_worlds(env, 1)
            self.agents = list(env.agents)
            self.observation_spaces = {
                a: spaces.Box(-jnp.inf, jnp.inf, (s.obs_dim,)) for a, s in env.specs.items()
            }
            self.action_spaces = {
                a: spaces.Discrete(s.act_dim) if s.discrete else spaces.Box(-1.0, 1.0, (s.act_dim,))
                for a, s in env.specs.items()
            }

        @property
        def name(self) -> str:
            return type(self.env).__name__

        def reset(self, key):
            obs, state = self.env.reset(key)
            return {a: o[0] for a, o in obs.items()}, state

        def step(self, key, state, actions, reset_state=None):
            if reset_state is not None:
                raise ValueError("marlmpc environments reset themselves; reset_state unsupported")
            batched = {}
            for a in self.agents:
                spec = self.env.specs[a]
                u = jnp.asarray(actions[a])
                if spec.discrete:
                    u = jax.nn.one_hot(u, spec.act_dim)
                batched[a] = u.reshape(1, spec.act_dim)
            obs, state, rewards, dones, infos = self.env.step(key, state, batched)
            return (
                {a: o[0] for a, o in obs.items()},
                state,
                {a: r[0] for a, r in rewards.items()},
                {a: d[0] for a, d in dones.items()},
                jax.tree.map(lambda x: x[0], infos),
            )

        def step_env(self, key, state, actions):
            return self.step(key, state, actions)

    return ToJaxMARL


def to_jaxmarl(env: MultiAgentEnv):
    """``env`` as a ``jaxmarl.environments.MultiAgentEnv`` of one world (vmap for more)."""
    return _to_jaxmarl_class()(env)
