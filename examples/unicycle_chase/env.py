"""Two unicycle robots chase a fleeing point in a square arena: a small task under the
env contract of ``marlmpc.envs.base``, registered as ``"unicycle_chase"``.

The pursuers (``pursuer_0``, ``pursuer_1``) share one policy and learn; the evader follows
a fixed law: it runs at the level's speed away from the pursuers (each weighted by
1 / distance^2) and towards the arena's centre, inside ``|x|, |y| <= arena``. An episode
ends when a pursuer comes within ``capture_radius`` of the evader (terminated, a success)
or after ``max_steps`` steps (truncated). Each pursuer's reward is ``progress_gain`` x
the decrease of its own distance to the evader (m) this step, plus ``capture_reward`` for
both at a capture. The curriculum raises the evader's speed (``EVADER_SPEED``).

Actions are normalized [a, omega] in [-1, 1] mapped onto ``model.ACTION_LOW/HIGH``; each
pursuer's MPC state is its unicycle state [px, py, theta, v].
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
from flax import struct

from marlmpc.envs import AgentSpec, register

from . import model

AGENTS = ("pursuer_0", "pursuer_1")
P = len(AGENTS)
EVADER_SPEED = (0.5, 0.9, 1.3)  # m/s, per curriculum level
OBS_DIM = 14
STATE_DIM = 5 * P + 5


def _body_frame(v: jax.Array, features: jax.Array) -> jax.Array:
    """(W, 2) world-frame vectors ``v`` in the body frame (x ahead, y left) of the robots
    whose features (W, 5) [px, py, cos theta, sin theta, v] are given."""
    c, s = features[:, 2:3], features[:, 3:4]
    return jnp.concatenate([c * v[:, :1] + s * v[:, 1:], c * v[:, 1:] - s * v[:, :1]], -1)


@struct.dataclass
class ChaseState:
    """All that changes during the chase (a pytree); W = n_worlds, P = 2 pursuers."""

    pursuer: jax.Array  # (W, P, 4) unicycle states [px, py, theta, v]
    evader: jax.Array  # (W, 2) position, m
    evader_vel: jax.Array  # (W, 2) velocity of the last step, m/s
    t: jax.Array  # (W,) int32 steps taken in the episode
    ep_return: jax.Array  # (W, P) each pursuer's return so far
    level: jax.Array  # () int32, 1-based curriculum level


@register("unicycle_chase")
@dataclass(frozen=True)
class ChaseEnv:
    """The chase with ``n_worlds`` independent worlds (fields: the task's settings)."""

    n_worlds: int = 64
    level: int = 1
    max_steps: int = 80
    dt: float = 0.1  # s per step
    arena: float = 2.0  # m, half-width of the square
    capture_radius: float = 0.25  # m
    progress_gain: float = 2.0
    capture_reward: float = 5.0
    success_threshold: float = 0.8

    agents: tuple[str, ...] = AGENTS
    policy_groups: tuple[tuple[str, ...], ...] = (AGENTS,)
    n_levels: int = len(EVADER_SPEED)
    state_dim: int = STATE_DIM

    @property
    def specs(self) -> dict[str, AgentSpec]:
        spec = AgentSpec(
            obs_dim=OBS_DIM,
            act_dim=model.NU,
            action_low=model.ACTION_LOW,
            action_high=model.ACTION_HIGH,
            mpc_model="unicycle",
            mpc_state_dim=model.NX,
            custom_mpc=model.UNICYCLE,
        )
        return {a: spec for a in self.agents}

    @property
    def obs_dim(self) -> dict[str, int]:
        return {a: OBS_DIM for a in self.agents}

    @property
    def act_dim(self) -> dict[str, int]:
        return {a: model.NU for a in self.agents}

    def _spawn(self, key: jax.Array, level: jax.Array) -> ChaseState:
        w, lim = self.n_worlds, 0.9 * self.arena
        k_p, k_th, k_e = jax.random.split(key, 3)
        xy = jax.random.uniform(k_p, (w, P, 2), minval=-lim, maxval=lim)
        theta = jax.random.uniform(k_th, (w, P, 1), minval=-jnp.pi, maxval=jnp.pi)
        pursuer = jnp.concatenate([xy, theta, jnp.zeros((w, P, 1))], -1)
        return ChaseState(
            pursuer=pursuer,
            evader=jax.random.uniform(k_e, (w, 2), minval=-lim, maxval=lim),
            evader_vel=jnp.zeros((w, 2)),
            t=jnp.zeros((w,), jnp.int32),
            ep_return=jnp.zeros((w, P)),
            level=level,
        )

    def reset(self, key: jax.Array, level=None) -> tuple[dict[str, jax.Array], ChaseState]:
        """New episodes in every world at curriculum ``level`` (None: ``self.level``)."""
        level = jnp.asarray(self.level if level is None else level, jnp.int32)
        state = self._spawn(key, level)
        return self._obs(state), state

    def _features(self, state: ChaseState) -> jax.Array:
        """(W, P, 5): [px, py, cos theta, sin theta, v] of each pursuer."""
        xy, theta, v = state.pursuer[..., :2], state.pursuer[..., 2:3], state.pursuer[..., 3:]
        return jnp.concatenate([xy, jnp.cos(theta), jnp.sin(theta), v], -1)

    def _obs(self, state: ChaseState) -> dict[str, jax.Array]:
        """Each pursuer's (W, 14): own features (5); in its body frame (x ahead, y left)
        the evader's position relative to it (2) and velocity (2); the teammate's
        features with its position relative (5)."""
        f = self._features(state)
        out = {}
        for i, a in enumerate(self.agents):
            own, mate = f[:, i], f[:, 1 - i]
            rel_e = _body_frame(state.evader - own[:, :2], own)
            vel_e = _body_frame(state.evader_vel, own)
            rel_mate = mate.at[:, :2].add(-own[:, :2])
            out[a] = jnp.concatenate([own, rel_e, vel_e, rel_mate], -1)
        return out

    def global_state(self, state: ChaseState) -> jax.Array:
        """(W, 15): both pursuers' features, evader position and velocity, time fraction."""
        time = (state.t / self.max_steps)[:, None].astype(jnp.float32)
        parts = [self._features(state).reshape(self.n_worlds, -1), state.evader, state.evader_vel]
        return jnp.concatenate([*parts, time], -1)

    def mpc_state(self, state: ChaseState) -> dict[str, jax.Array]:
        return {a: state.pursuer[:, i] for i, a in enumerate(self.agents)}

    def set_level(self, state: ChaseState, level) -> ChaseState:
        return state.replace(level=jnp.asarray(level, jnp.int32))

    def _evader_step(self, state: ChaseState) -> jax.Array:
        """(W, 2) evader velocity: away from the pursuers, towards the centre."""
        away = state.evader[:, None] - state.pursuer[..., :2]  # (W, P, 2)
        flee = (away / (jnp.sum(away**2, -1, keepdims=True) + 1e-3)).sum(1)
        heading = flee - 0.5 * state.evader / self.arena
        norm = jnp.linalg.norm(heading, axis=-1, keepdims=True)
        speed = jnp.asarray(EVADER_SPEED)[state.level - 1]
        return speed * heading / jnp.maximum(norm, 1e-6)

    def step(self, key: jax.Array, state: ChaseState, actions: dict[str, jax.Array]):
        """One step of every world (the contract's ``step``): actions {agent: (W, 2)} in
        [-1, 1]; ended worlds start their next episode from ``key``."""
        act = jnp.stack([jnp.clip(actions[a], -1.0, 1.0) for a in self.agents], 1)
        u = act * jnp.asarray(model.ACTION_HIGH)  # symmetric box
        pursuer = model.rk4(state.pursuer, u, self.dt)
        pursuer = pursuer.at[..., :2].set(jnp.clip(pursuer[..., :2], -self.arena, self.arena))
        vel = self._evader_step(state)
        evader = jnp.clip(state.evader + self.dt * vel, -self.arena, self.arena)

        def distance(p, e):  # (W, P) m
            return jnp.linalg.norm(p[..., :2] - e[:, None], axis=-1)

        d_old, d_new = distance(state.pursuer, state.evader), distance(pursuer, evader)
        terminated = d_new.min(-1) < self.capture_radius
        t = state.t + 1
        truncated = (t >= self.max_steps) & ~terminated
        done = terminated | truncated
        progress = self.progress_gain * (d_old - d_new)  # (W, P)
        capture = self.capture_reward * terminated.astype(jnp.float32)
        reward = progress + capture[:, None]
        after = state.replace(
            pursuer=pursuer,
            evader=evader,
            evader_vel=(evader - state.evader) / self.dt,
            t=t,
            ep_return=state.ep_return + reward,
        )
        # Worlds whose episode ended start the next one here (the contract's auto-reset).
        fresh = self._spawn(key, state.level)

        def pick(new, old):
            if old.ndim == 0:  # the level, shared by all worlds
                return old
            return jnp.where(done.reshape((-1,) + (1,) * (old.ndim - 1)), new, old)

        nxt = jax.tree.map(pick, fresh, after)
        infos = {
            "episode_done": done,
            "terminated": terminated,
            "truncated": truncated,
            "success": terminated,
            "alive": {a: jnp.ones_like(done) for a in self.agents},
            "mpc_state": self.mpc_state(nxt),
            "final_global_state": self.global_state(after),
            "episode_return": {a: after.ep_return[:, i] for i, a in enumerate(self.agents)},
            "episode_length": t,
            "level": jnp.broadcast_to(state.level, (self.n_worlds,)),
            "reward_terms": {"progress": progress.mean(-1), "capture": capture},
        }
        rewards = {a: reward[:, i] for i, a in enumerate(self.agents)}
        dones = {a: done for a in self.agents}
        dones["__all__"] = done
        return self._obs(nxt), nxt, rewards, dones, infos
