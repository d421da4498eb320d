"""Two learning evaders against two guided pursuers on crazyflow (the paper's first benchmark).

Implements the contract of ``marlmpc.envs.base`` as ``make("pursuit_evasion", **config)``.
Drone order inside the state: 0, 1 = evaders (the agents), 2, 3 = pursuers (flown by
``pursuer_law``). Rules and rewards live in ``pursuit_evasion_rules``, settings and Table 2 in
``pursuit_evasion_config``.

Observation of evader i (46 floats; j = 1 - i is its teammate); see ``OBS_LAYOUT``:
    own position (3), velocity (3), rotation matrix row-major (9), body rates (3), own alive
    flag (1), one-hot agent ID (2), teammate position, velocity, alive (7), pursuer 0 and 1
    position, velocity, alive (2 x 7), each pursuer's target one-hot over [self, teammate]
    (2 x 2). Entries of dead drones (and an own observation after death) are zero except
    the one-hot ID; the targets of a dead pursuer are zero.
Critic state (80 floats, drones in fixed order e0, e1, p0, p1); see ``STATE_LAYOUT``:
    per drone position, velocity, rotation matrix, body rates (4 x 18, zero when dead),
    alive flags (4), each pursuer's target one-hot over [e0, e1] (2 x 2).
Actions per evader, in [-1, 1]: [roll, pitch, yaw, thrust] mapped linearly onto
``marlmpc.dynamics.quadrotor.action_bounds(nominal_mass)`` (rad, rad, rad, N).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from marlmpc.dynamics.quadrotor import action_bounds
from marlmpc.envs import drone_world as dw
from marlmpc.envs.pursuit_evasion import pursuer_law as law
from marlmpc.envs.base import AgentSpec, register
from marlmpc.envs.curriculum import level_params
from marlmpc.envs.pursuit_evasion.config import (
    PursuitEvasionConfig,
    PursuitEvasionLevels,
    paper_levels,
)
from marlmpc.envs.pursuit_evasion.rules import apply_death_rules, outcome, reward_terms
from marlmpc.envs.randomization import draw_physics

Array = jax.Array
AGENTS = ("evader_0", "evader_1")

OBS_LAYOUT: dict[str, slice] = {
    "own_pos": slice(0, 3),
    "own_vel": slice(3, 6),
    "own_rot": slice(6, 15),
    "own_body_rates": slice(15, 18),
    "own_alive": slice(18, 19),
    "agent_id": slice(19, 21),
    "teammate": slice(21, 28),
    "pursuer_0": slice(28, 35),
    "pursuer_1": slice(35, 42),
    "targets": slice(42, 46),
}
OBS_DIM = 46
STATE_LAYOUT: dict[str, slice] = {
    **{name: slice(18 * k, 18 * (k + 1)) for k, name in enumerate(("e0", "e1", "p0", "p1"))},
    "alive": slice(72, 76),
    "targets": slice(76, 80),
}
STATE_DIM = 80


@struct.dataclass
class PursuitEvasionState:
    """Everything that changes; N worlds.

    Attributes:
        sim: crazyflow SimData of the N x 4 drones.
        alive: (N, 4) bool, drones alive (e0, e1, p0, p1).
        target: (N, 2) int32, evader index each pursuer chases.
        prev_action: (N, 2, 4) the evaders' previous normalized actions.
        time: (N,) int32 steps taken in the current episode.
        episode_return: (N,) float32 team reward summed over the current episode.
        level: () int32 curriculum level, 1-based.
    """

    sim: Any
    alive: Array
    target: Array
    prev_action: Array
    time: Array
    episode_return: Array
    level: Array


@register("pursuit_evasion")
class PursuitEvasionEnv:
    """See the module docstring; keyword arguments are ``PursuitEvasionConfig`` fields."""

    agents = AGENTS
    policy_groups = (AGENTS,)
    state_dim = STATE_DIM

    def __init__(self, **overrides: Any):
        cfg = PursuitEvasionConfig(**overrides)
        self.cfg = cfg
        self.n_worlds = cfg.n_worlds
        self.levels: PursuitEvasionLevels = paper_levels()
        self.n_levels = 10
        self.success_threshold = cfg.success_threshold
        self.world = dw.DroneWorld(
            cfg.n_worlds,
            4,
            sim_freq=cfg.sim_freq,
            control_freq=cfg.control_freq,
            attitude_freq=cfg.attitude_freq,
            nominal_mass=cfg.nominal_mass,
        )
        low, high = action_bounds(cfg.nominal_mass)
        self._act_low = jnp.asarray(low, jnp.float32)
        self._act_high = jnp.asarray(high, jnp.float32)
        hover = cfg.nominal_mass * dw.GRAVITY
        self.hover_action = float(2 * (hover - low[3]) / (high[3] - low[3]) - 1)
        spec = AgentSpec(
            obs_dim=OBS_DIM,
            act_dim=4,
            action_low=tuple(float(x) for x in low),
            action_high=tuple(float(x) for x in high),
            mpc_model="quadrotor",
            mpc_state_dim=12,
        )
        self.specs = {agent: spec for agent in AGENTS}
        self.gains = law.PursuerGains(
            nav_constant=cfg.pursuer_nav_constant,
            los_gain=cfg.pursuer_los_gain,
            los_speed=cfg.pursuer_los_speed,
            max_tilt=cfg.pursuer_max_tilt,
            thrust_min=cfg.pursuer_thrust_range[0],
            thrust_max=cfg.pursuer_thrust_range[1],
        )
        self._nominal = jnp.asarray(cfg.evader_spawn + cfg.pursuer_spawn, jnp.float32)
        self._check_nominal_spawn()

    @property
    def obs_dim(self) -> dict[str, int]:
        return {agent: OBS_DIM for agent in AGENTS}

    @property
    def act_dim(self) -> dict[str, int]:
        return {agent: 4 for agent in AGENTS}

    # ------------------------------------------------------------------ API
    def reset(self, key: Array) -> tuple[dict[str, Array], PursuitEvasionState]:
        """Start every world at the configured level."""
        empty = self._initial_state(jnp.asarray(self.cfg.level, jnp.int32))
        state = self._reset_worlds(key, empty, jnp.ones(self.n_worlds, bool))
        return self.observations(state), state

    def step(
        self, key: Array, state: PursuitEvasionState, actions: dict[str, Array]
    ) -> tuple[dict[str, Array], PursuitEvasionState, dict, dict, dict]:
        """Advance every world one 50 Hz step; worlds whose episode ended are reset."""
        cfg, n = self.cfg, self.n_worlds
        for agent in AGENTS:
            dw.check_shape(f"actions[{agent!r}]", actions[agent], (n, 4))
        action = jnp.clip(jnp.stack([actions[a] for a in AGENTS], axis=1), -1.0, 1.0)
        evader_cmd = self._act_low + (action + 1.0) / 2.0 * (self._act_high - self._act_low)
        pos, vel = dw.position(state.sim), dw.velocity(state.sim)
        t_pos = jnp.take_along_axis(pos[:, :2], state.target[..., None], axis=1)
        t_vel = jnp.take_along_axis(vel[:, :2], state.target[..., None], axis=1)
        pursuer_cmd = law.pursuer_commands(
            self.gains, pos[:, 2:], vel[:, 2:], t_pos, t_vel, cfg.nominal_mass
        )
        cmd = jnp.concatenate([evader_cmd, pursuer_cmd], axis=1)
        sim = self.world.step(state.sim, cmd)
        sim = dw.freeze(sim, ~state.alive, state.sim)

        row = level_params(self.levels, state.level)
        pos, vel = dw.position(sim), dw.velocity(sim)
        deaths = apply_death_rules(
            cfg, pos, state.alive, row.pursuer_collision, row.evader_collision
        )
        terms = reward_terms(
            cfg,
            deaths,
            state.alive,
            pos,
            vel,
            dw.euler_rpy(sim)[:, :2],
            action,
            state.prev_action,
            self.hover_action,
        )
        reward = sum(terms.values())
        alive = deaths.alive
        target = law.nearest_live_target(state.target, pos[:, 2:], pos[:, :2], alive[:, :2])
        evader_win, pursuer_win = outcome(alive)
        time = state.time + 1
        terminated = evader_win | pursuer_win
        truncated = (time >= cfg.episode_steps) & ~terminated
        done = terminated | truncated
        episode_return = state.episode_return + reward
        stepped = state.replace(
            sim=sim,
            alive=alive,
            target=target,
            prev_action=action,
            time=time,
            episode_return=episode_return,
        )
        final_global_state = self.global_state(stepped)
        # Most steps end no episode: skip the reset draws then (a select under vmap).
        next_state = jax.lax.cond(
            done.any(), lambda st: self._reset_worlds(key, st, done), lambda st: st, stepped
        )
        obs = self.observations(next_state)
        rewards = {agent: reward for agent in AGENTS}
        dones = {agent: ~alive[:, i] | done for i, agent in enumerate(AGENTS)}
        dones["__all__"] = done
        infos = {
            "episode_done": done,
            "terminated": terminated,
            "truncated": truncated,
            "success": evader_win,
            "evader_win": evader_win,
            "pursuer_win": pursuer_win,
            "alive": {agent: alive[:, i] for i, agent in enumerate(AGENTS)},
            "pursuer_alive": alive[:, 2:],
            "mpc_state": self.mpc_state(next_state),
            "final_global_state": final_global_state,
            "episode_return": {agent: episode_return for agent in AGENTS},
            "episode_length": time,
            "level": jnp.broadcast_to(state.level, (n,)),
            "reward_terms": terms,
        }
        return obs, next_state, rewards, dones, infos

    def set_level(self, state: PursuitEvasionState, level: int | Array) -> PursuitEvasionState:
        """Same state at ``level`` (clipped to 1..10): the death rules use its distances from
        the next step on, new episodes its spawn boxes and randomization."""
        return state.replace(level=jnp.clip(jnp.asarray(level, jnp.int32), 1, self.n_levels))

    def mpc_state(self, state: PursuitEvasionState) -> dict[str, Array]:
        """{agent: (N, 12)} [p, rpy, v, rpy rates] of each evader."""
        x = dw.mpc_state(state.sim)
        return {agent: x[:, i] for i, agent in enumerate(AGENTS)}

    def observations(self, state: PursuitEvasionState) -> dict[str, Array]:
        """{agent: (N, 46)} observations laid out as ``OBS_LAYOUT``."""
        sim, alive = state.sim, state.alive
        n = self.n_worlds
        alive_f = alive.astype(jnp.float32)
        pos, vel = dw.position(sim), dw.velocity(sim)
        rot = dw.rotation_matrix(sim).reshape(n, 4, 9)
        rates = dw.body_rates(sim)
        kinematic = jnp.concatenate([pos, vel], axis=-1) * alive_f[..., None]  # (N, 4, 6)
        others = jnp.concatenate([kinematic, alive_f[..., None]], axis=-1)  # (N, 4, 7)
        target_hot = jax.nn.one_hot(state.target, 2) * alive_f[:, 2:, None]  # (N, 2, 2)
        obs = {}
        for i, agent in enumerate(AGENTS):
            j = 1 - i
            own = jnp.concatenate([pos[:, i], vel[:, i], rot[:, i], rates[:, i]], -1)
            own = jnp.concatenate([own, jnp.ones((n, 1))], -1)
            agent_id = jnp.broadcast_to(jax.nn.one_hot(i, 2), (n, 2))
            relative_targets = target_hot[..., jnp.array([i, j])].reshape(n, 4)
            seen = jnp.concatenate([others[:, j], others[:, 2], others[:, 3], relative_targets], -1)
            me = alive_f[:, i, None]  # a dead evader sees nothing but its ID
            obs[agent] = jnp.concatenate([own * me, agent_id, seen * me], -1)
        return obs

    def global_state(self, state: PursuitEvasionState) -> Array:
        """(N, 80) critic input laid out as ``STATE_LAYOUT``."""
        sim, n = state.sim, self.n_worlds
        alive_f = state.alive.astype(jnp.float32)
        rot = dw.rotation_matrix(sim).reshape(n, 4, 9)
        drones = jnp.concatenate(
            [dw.position(sim), dw.velocity(sim), rot, dw.body_rates(sim)], axis=-1
        )
        drones = (drones * alive_f[..., None]).reshape(n, 72)
        targets = (jax.nn.one_hot(state.target, 2) * alive_f[:, 2:, None]).reshape(n, 4)
        return jnp.concatenate([drones, alive_f, targets], axis=-1)

    # ------------------------------------------------------------------ resets
    def spawn_positions(self, key: Array, level: Array) -> Array:
        """(N, 4, 3) start positions at ``level``: boxes around the nominal positions, the first
        of ``spawn_tries`` candidates that passes :meth:`spawn_ok`, else the nominal spawn."""
        cfg, n = self.cfg, self.n_worlds
        row = level_params(self.levels, level)
        half = jnp.stack(
            [jnp.full((3,), row.evader_spawn)] * 2
            + [jnp.stack([row.pursuer_spawn_xy, row.pursuer_spawn_xy, row.pursuer_spawn_z])] * 2
        )  # (4, 3)
        noise = jax.random.uniform(key, (cfg.spawn_tries, n, 4, 3), minval=-1.0, maxval=1.0)
        candidates = self._nominal + noise * half
        ok = jax.vmap(lambda p: self.spawn_ok(p, level))(candidates)  # (tries, N)
        first = jnp.argmax(ok, axis=0)
        chosen = jnp.take_along_axis(candidates, first[None, :, None, None], axis=0)[0]
        return jnp.where(ok.any(axis=0)[:, None, None], chosen, self._nominal)

    def spawn_ok(self, pos: Array, level: Array) -> Array:
        """(N,) bool: teammates at least collision distance + margin apart, evaders and pursuers
        farther apart than capture distance + margin, everyone inside the geofence and above
        the ground radius + margin."""
        cfg = self.cfg
        row = level_params(self.levels, level)
        margin = cfg.spawn_margin
        d_ee = jnp.linalg.norm(pos[:, 0] - pos[:, 1], axis=-1)
        d_pp = jnp.linalg.norm(pos[:, 2] - pos[:, 3], axis=-1)
        d_pe = jnp.linalg.norm(pos[:, :2, None] - pos[:, None, 2:], axis=-1).min(axis=(1, 2))
        low = jnp.asarray(cfg.geofence_low) + jnp.asarray([0.0, 0.0, cfg.ground_radius + margin])
        inside = ((pos >= low) & (pos <= jnp.asarray(cfg.geofence_high))).all(axis=(1, 2))
        return (
            (d_ee >= row.evader_collision + margin)
            & (d_pp >= row.pursuer_collision + margin)
            & (d_pe >= row.pursuer_collision + margin)
            & inside
        )

    def _reset_worlds(
        self, key: Array, state: PursuitEvasionState, mask: Array
    ) -> PursuitEvasionState:
        cfg = self.cfg
        k_spawn, k_phys = jax.random.split(key)
        row = level_params(self.levels, state.level)
        on = 1.0 if cfg.randomize else 0.0
        phys = draw_physics(
            k_phys,
            self.n_worlds,
            4,
            cfg.nominal_mass,
            self.world.nominal_inertia,
            on * row.sigma_mass,
            on * row.sigma_inertia,
            on * row.sigma_force,
            on * row.sigma_torque,
        )
        mass = phys.mass
        if cfg.evader_mass is not None:
            mass = mass.at[:, :2].set(jnp.asarray(cfg.evader_mass, jnp.float32))
        pos = self.spawn_positions(k_spawn, state.level)
        sim = self.world.reset(state.sim, mask, pos, mass, phys.inertia)
        disturbed = dw.set_disturbance(sim, phys.force, phys.torque)
        sim = dw.select_worlds(mask, disturbed, sim)
        fresh = self._initial_state(state.level, sim)
        return dw.select_worlds(mask, fresh, state)

    def _initial_state(self, level: Array, sim: Any = None) -> PursuitEvasionState:
        n = self.n_worlds
        hover = jnp.zeros((n, 2, 4), jnp.float32).at[..., 3].set(self.hover_action)
        return PursuitEvasionState(
            sim=self.world.init_data() if sim is None else sim,
            alive=jnp.ones((n, 4), bool),
            target=jnp.broadcast_to(jnp.arange(2, dtype=jnp.int32), (n, 2)),
            prev_action=hover,
            time=jnp.zeros((n,), jnp.int32),
            episode_return=jnp.zeros((n,), jnp.float32),
            level=level,
        )

    def _check_nominal_spawn(self) -> None:
        for level in range(1, self.n_levels + 1):
            ok = self.spawn_ok(jnp.broadcast_to(self._nominal, (1, 4, 3)), jnp.asarray(level))
            if not bool(ok[0]):
                raise ValueError(
                    f"nominal spawn {self._nominal.tolist()} fails the spawn check at level"
                    f" {level} (collision distances plus spawn_margin, geofence)"
                )
