"""A small, fast environment that implements the env contract of ``marlmpc.envs.base``.

Three planar robots with rover-like kinematics (state [x, y, theta], body velocities
[vx, vy, omega] tracking the command through a first-order lag) must reach the origin.
Agents ``a_0`` and ``a_1`` share one policy, ``b`` has its own (one heterogeneous and one
shared group, like the two real environments together). An agent that reaches the goal
(within ``goal_radius``) or leaves the square ``|x|, |y| <= arena`` becomes inactive
(masked, frozen). The episode ends when no agent is active (terminated) or at
``max_steps`` (truncated); it is a success when every agent reached the goal. The team
reward, shared by all agents, is 10 x the distance progress of active agents, +1 for each
agent reaching the goal and -1 for each leaving the arena.

Compiles in about a second, so MAPPO's tests do not depend on crazyflow.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
from flax import struct

from marlmpc.envs.base import AgentSpec

AGENTS = ("a_0", "a_1", "b")
N = len(AGENTS)
CMD_HIGH = (1.0, 1.0, 5.0)  # vx, vy [m/s], omega [rad/s]
SPAWN_RADIUS = (0.4, 0.8, 1.2)  # per curriculum level, m


@struct.dataclass
class ToyState:
    pos: jax.Array  # (W, N, 2) m
    theta: jax.Array  # (W, N) rad
    vel: jax.Array  # (W, N, 3) body [vx, vy, omega]
    alive: jax.Array  # (W, N) bool, active
    reached: jax.Array  # (W, N) bool
    t: jax.Array  # (W,) int32 steps taken
    ep_return: jax.Array  # (W, N)
    level: jax.Array  # () int32, 1-based


@dataclass(frozen=True)
class ToyEnv:
    n_worlds: int = 8
    level: int = 1
    max_steps: int = 40
    dt: float = 0.05
    tau: float = 0.1
    goal_radius: float = 0.12
    arena: float = 2.0
    success_threshold: float = 0.7

    agents: tuple[str, ...] = AGENTS
    policy_groups: tuple[tuple[str, ...], ...] = (("a_0", "a_1"), ("b",))
    n_levels: int = len(SPAWN_RADIUS)

    @property
    def specs(self) -> dict[str, AgentSpec]:
        low = tuple(-h for h in CMD_HIGH)
        return {a: AgentSpec(11, 3, low, CMD_HIGH, "rover", 6) for a in self.agents}

    @property
    def obs_dim(self) -> dict[str, int]:
        return {a: 11 for a in self.agents}

    @property
    def act_dim(self) -> dict[str, int]:
        return {a: 3 for a in self.agents}

    @property
    def state_dim(self) -> int:
        return 8 * N

    def _spawn(self, key: jax.Array, level: jax.Array) -> ToyState:
        w = self.n_worlds
        k_ang, k_th = jax.random.split(key)
        radius = jnp.asarray(SPAWN_RADIUS)[level - 1]
        ang = jax.random.uniform(k_ang, (w, N), maxval=2 * jnp.pi)
        pos = radius * jnp.stack([jnp.cos(ang), jnp.sin(ang)], -1)
        return ToyState(
            pos=pos,
            theta=jax.random.uniform(k_th, (w, N), minval=-1.0, maxval=1.0),
            vel=jnp.zeros((w, N, 3)),
            alive=jnp.ones((w, N), bool),
            reached=jnp.zeros((w, N), bool),
            t=jnp.zeros((w,), jnp.int32),
            ep_return=jnp.zeros((w, N)),
            level=level,
        )

    def reset(self, key: jax.Array, level=None) -> tuple[dict[str, jax.Array], ToyState]:
        state = self._spawn(key, jnp.asarray(self.level if level is None else level, jnp.int32))
        return self._obs(state), state

    def _features(self, state: ToyState) -> jax.Array:
        """(W, N, 8): [x, y, cos, sin, vx, vy, omega] masked by alive, then alive."""
        th = state.theta[..., None]
        f = jnp.concatenate([state.pos, jnp.cos(th), jnp.sin(th), state.vel], -1)
        alive = state.alive[..., None].astype(jnp.float32)
        return jnp.concatenate([f * alive, alive], -1)

    def _obs(self, state: ToyState) -> dict[str, jax.Array]:
        f = self._features(state)
        eye = jnp.broadcast_to(jnp.eye(N), (self.n_worlds, N, N))
        obs = jnp.concatenate([f, eye], -1)
        return {a: obs[:, i] for i, a in enumerate(self.agents)}

    def global_state(self, state: ToyState) -> jax.Array:
        return self._features(state).reshape(self.n_worlds, -1)

    def mpc_state(self, state: ToyState) -> dict[str, jax.Array]:
        x = jnp.concatenate([state.pos, state.theta[..., None], state.vel], -1)
        return {a: x[:, i] for i, a in enumerate(self.agents)}

    def set_level(self, state: ToyState, level) -> ToyState:
        return state.replace(level=jnp.asarray(level, jnp.int32))

    def step(self, key, state: ToyState, actions):
        act = jnp.stack([jnp.clip(actions[a], -1, 1) for a in self.agents], 1)
        cmd = act * jnp.asarray(CMD_HIGH)
        live = state.alive[..., None]
        vel = jnp.where(live, state.vel + self.dt / self.tau * (cmd - state.vel), state.vel)
        theta = jnp.where(state.alive, state.theta + self.dt * vel[..., 2], state.theta)
        c, s = jnp.cos(theta), jnp.sin(theta)
        world_v = jnp.stack(
            [c * vel[..., 0] - s * vel[..., 1], s * vel[..., 0] + c * vel[..., 1]], -1
        )
        pos = jnp.where(live, state.pos + self.dt * world_v, state.pos)

        d_old = jnp.linalg.norm(state.pos, axis=-1)
        d_new = jnp.linalg.norm(pos, axis=-1)
        reached_now = state.alive & (d_new < self.goal_radius)
        left_now = state.alive & ~reached_now & (jnp.abs(pos).max(-1) > self.arena)
        progress = jnp.where(state.alive, d_old - d_new, 0.0).sum(-1)
        team = 10.0 * progress + reached_now.sum(-1) - left_now.sum(-1)

        alive = state.alive & ~reached_now & ~left_now
        reached = state.reached | reached_now
        t = state.t + 1
        terminated = ~alive.any(-1)
        truncated = (t >= self.max_steps) & ~terminated
        done = terminated | truncated
        success = terminated & reached.all(-1)
        ep_return = state.ep_return + team[:, None]
        after = state.replace(
            pos=pos, theta=theta, vel=vel, alive=alive, reached=reached, t=t, ep_return=ep_return
        )
        fresh = self._spawn(key, state.level)
        nxt = jax.tree.map(
            lambda new, old: (
                jnp.where(done.reshape((-1,) + (1,) * (old.ndim - 1)), new, old)
                if old.ndim > 0
                else old
            ),
            fresh,
            after,
        )
        infos = {
            "episode_done": done,
            "terminated": terminated,
            "truncated": truncated,
            "success": success,
            "alive": {a: alive[:, i] for i, a in enumerate(self.agents)},
            "mpc_state": self.mpc_state(nxt),
            "final_global_state": self.global_state(after),
            "episode_return": {a: ep_return[:, i] for i, a in enumerate(self.agents)},
            "episode_length": t,
            "level": jnp.broadcast_to(state.level, (self.n_worlds,)),
            "reward_terms": {"progress": 10.0 * progress},
        }
        rewards = {a: team for a in self.agents}
        dones = {a: ~alive[:, i] | done for i, a in enumerate(self.agents)}
        dones["__all__"] = done
        return self._obs(nxt), nxt, rewards, dones, infos


def toy_config(kind: str = "mlp", **changes):
    """A TrainConfig small enough for unit tests on ToyEnv (8 worlds, rollout 16)."""
    from marlmpc.mappo.config import TrainConfig, override

    base = {
        "name": "toy",
        "env": "toy",
        "total_world_steps": 8 * 16 * 4,
        "curriculum_block_world_steps": 64,
        "ppo": {"n_worlds": 8, "rollout_length": 16, "epochs": 2, "minibatches": 2},
        "actor": {"kind": kind, "hidden": [32, 32]},
        "critic": {"hidden": [32, 32]},
    }
    for key, value in changes.items():
        if isinstance(value, dict):
            base[key] = {**base.get(key, {}), **value}
        else:
            base[key] = value
    return override(TrainConfig(), base)
