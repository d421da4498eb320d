"""Two learning evaders against two guided pursuers on crazyflow (the paper's first benchmark).

Implements the contract of ``marlmpc.envs.base`` as ``make("pursuit_evasion", **config)``.
Drone order inside the state: 0, 1 = evaders (the agents), 2, 3 = pursuers (flown by
``pursuer_law``). Rules and rewards live in ``rules``, settings and Table 2 in ``config``.
Where the paper is silent the authors' published run decides (``docs/fidelity.md``).

Observation of evader i (52 floats, the published layout); see ``OBS_LAYOUT``:
    own position (3), velocity (3), rotation matrix row-major (9), body rates (3); agent
    one-hot (2, the own bit times own alive); evader 0 and evader 1 (position, velocity,
    alive; 2 x 7); pursuer 0 and 1 (2 x 7); each pursuer's target one-hot over [e0, e1]
    (2 x 2). Blocks of dead drones are zero, as are a dead pursuer's targets.
Critic state (80 floats, drones in fixed order e0, e1, p0, p1); see ``STATE_LAYOUT``:
    per drone position, velocity, rotation matrix, body rates, alive (4 x 19; dead drones keep
    their values), each pursuer's target one-hot over [e0, e1] (2 x 2).
Actions per evader, in [-1, 1]: [roll, pitch, yaw, thrust] mapped linearly onto the
evader action box (``PursuitEvasionConfig.evader_action_box``: +-0.2, +-0.2, +-0.1 rad,
0.5-1.5 m g).

Dead drones keep being simulated: a dead pursuer is commanded zero attitude and zero thrust
(it falls), a dead evader keeps flying the actions it is given; neither takes part in any
rule. Disturbances (levels 6-10) are white noise drawn at every 500 Hz physics step.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from marlmpc.envs import drone_world as dw
from marlmpc.envs.base import AgentSpec, SpecDims
from marlmpc.envs.curriculum import level_params
from marlmpc.envs.pursuit_evasion import pursuer_law as law
from marlmpc.envs.pursuit_evasion.config import (
    PursuitEvasionConfig,
    PursuitEvasionLevels,
    drawn_levels,
    paper_levels,
)
from marlmpc.envs.pursuit_evasion.constraints import evader_constraints
from marlmpc.envs.pursuit_evasion.rules import apply_death_rules, outcome, reward_terms
from marlmpc.envs.randomization import draw_physics

Array = jax.Array
AGENTS = ("evader_0", "evader_1")

OBS_LAYOUT: dict[str, slice] = {
    "own_pos": slice(0, 3),
    "own_vel": slice(3, 6),
    "own_rot": slice(6, 15),
    "own_body_rates": slice(15, 18),
    "agent_id": slice(18, 20),
    "evader_0": slice(20, 27),
    "evader_1": slice(27, 34),
    "pursuer_0": slice(34, 41),
    "pursuer_1": slice(41, 48),
    "targets": slice(48, 52),
}
OBS_DIM = 52
STATE_LAYOUT: dict[str, slice] = {
    **{name: slice(19 * k, 19 * (k + 1)) for k, name in enumerate(("e0", "e1", "p0", "p1"))},
    "targets": slice(76, 80),
}
STATE_DIM = 80
INITIAL_LOG_STD = (-0.5, -0.5, -1.0, -1.3)
"""Published initial log-std of the evaders' [roll, pitch, yaw, thrust] actions."""
SPAWN_ROUNDS = 64
"""Most rounds of ``spawn_tries`` candidates the spawn check draws before it falls back to the
nominal spawn."""
SPAWN_PROBES = 4096
MIN_SPAWN_PASS_RATE = 0.01
"""With ``spawn_check``, the env refuses spawn boxes whose candidates pass less often than
this (of ``SPAWN_PROBES`` draws) at some level."""


@struct.dataclass
class PursuitEvasionState:
    """Everything that changes; N worlds.

    Attributes:
        sim: crazyflow SimData of the N x 4 drones.
        alive: (N, 4) bool, drones alive (e0, e1, p0, p1).
        target: (N, 2) int32, evader index each pursuer chases.
        prev_cmd: (N, 2, 4) the evaders' previous physical commands [rad, rad, rad, N]
            (hover at the start of an episode).
        time: (N,) int32 steps taken in the current episode.
        episode_return: (N,) float32 team reward summed over the current episode.
        level: () int32 curriculum level, 1-based.
    """

    sim: Any
    alive: Array
    target: Array
    prev_cmd: Array
    time: Array
    episode_return: Array
    level: Array


class PursuitEvasionEnv(SpecDims):
    """See the module docstring; keyword arguments are ``PursuitEvasionConfig`` fields."""

    agents = AGENTS
    policy_groups = (AGENTS,)
    state_dim = STATE_DIM

    def __init__(self, **overrides: Any):
        cfg = PursuitEvasionConfig(**overrides)
        self.cfg = cfg
        self.n_worlds = cfg.n_worlds
        self.levels: PursuitEvasionLevels = drawn_levels(paper_levels(), cfg.draws)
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
        low, high = cfg.evader_action_box()
        self._act_low = jnp.asarray(low, jnp.float32)
        self._act_high = jnp.asarray(high, jnp.float32)
        self.hover_cmd = jnp.asarray([0.0, 0.0, 0.0, cfg.nominal_mass * dw.GRAVITY], jnp.float32)
        spec = AgentSpec(
            obs_dim=OBS_DIM,
            act_dim=4,
            action_low=tuple(float(x) for x in low),
            action_high=tuple(float(x) for x in high),
            mpc_model="quadrotor",
            mpc_state_dim=12,
            log_std_init=INITIAL_LOG_STD,
            mpc_cost="quadrotor",
            mpc_constraints={"safe": evader_constraints(cfg, self.levels, OBS_LAYOUT)},
        )
        self.specs = {agent: spec for agent in AGENTS}
        self.gains = law.PursuerGains(
            nav_constant=cfg.pursuer_nav_constant,
            los_gain=cfg.pursuer_los_gain,
            los_speed=cfg.pursuer_los_speed,
            max_tilt=cfg.pursuer_max_tilt,
            max_yaw=cfg.pursuer_max_yaw,
            thrust_min=cfg.pursuer_thrust_range[0],
            thrust_max=cfg.pursuer_thrust_range[1],
        )
        self._nominal = jnp.asarray(cfg.evader_spawn + cfg.pursuer_spawn, jnp.float32)
        if cfg.spawn_check:
            self._check_spawn_boxes()

    # ------------------------------------------------------------------ API
    def reset(
        self, key: Array, level: int | Array | None = None
    ) -> tuple[dict[str, Array], PursuitEvasionState]:
        """Start every world at ``level`` (clipped to 1..10; default: the config's)."""
        level = self.cfg.level if level is None else level
        empty = self._initial_state(jnp.clip(jnp.asarray(level, jnp.int32), 1, self.n_levels))
        state = self._reset_worlds(key, empty, jnp.ones(self.n_worlds, bool))
        return self.observations(state), state

    def step(
        self, key: Array, state: PursuitEvasionState, actions: dict[str, Array]
    ) -> tuple[dict[str, Array], PursuitEvasionState, dict, dict, dict]:
        """Advance every world one 50 Hz step; worlds whose episode ended are reset."""
        cfg, n = self.cfg, self.n_worlds
        for agent in AGENTS:
            dw.check_shape(f"actions[{agent!r}]", actions[agent], (n, 4))
        k_reset, k_noise = jax.random.split(key)
        action = jnp.clip(jnp.stack([actions[a] for a in AGENTS], axis=1), -1.0, 1.0)
        evader_cmd = self.evader_command(action)
        pos, vel = dw.position(state.sim), dw.velocity(state.sim)
        t_pos = jnp.take_along_axis(pos[:, :2], state.target[..., None], axis=1)
        t_vel = jnp.take_along_axis(vel[:, :2], state.target[..., None], axis=1)
        body_z = dw.rotation_matrix(state.sim)[:, 2:, :, 2]
        pursuer_cmd = law.pursuer_commands(
            self.gains, pos[:, 2:], vel[:, 2:], t_pos, t_vel, cfg.nominal_mass, body_z
        )
        pursuer_cmd = pursuer_cmd * state.alive[:, 2:, None]
        cmd = jnp.concatenate([evader_cmd, pursuer_cmd], axis=1)
        row = level_params(self.levels, state.level)
        on = 1.0 if cfg.randomize else 0.0
        sim = self.world.step(state.sim, cmd, k_noise, on * row.sigma_force, on * row.sigma_torque)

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
            evader_cmd,
            state.prev_cmd,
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
            prev_cmd=evader_cmd,
            time=time,
            episode_return=episode_return,
        )
        final_global_state = self.global_state(stepped)
        # Most steps end no episode: skip the reset draws then (a select under vmap).
        next_state = jax.lax.cond(
            done.any(), lambda st: self._reset_worlds(k_reset, st, done), lambda st: st, stepped
        )
        obs = self.observations(next_state)
        rewards = {agent: reward for agent in AGENTS}
        dones = {agent: ~alive[:, i] | done for i, agent in enumerate(AGENTS)}
        dones["__all__"] = done
        # Pursuers already inside their collision distance at spawn: a "free" evader win.
        free_win = evader_win & (time == 1) & deaths.pursuer_collision.any(axis=1)
        infos = {
            "episode_done": done,
            "terminated": terminated,
            "truncated": truncated,
            "success": evader_win,
            "evader_win": evader_win,
            "pursuer_win": pursuer_win,
            "free_win": free_win,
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

    def evader_command(self, action: Array) -> Array:
        """Physical evader commands (..., 4) [rad, rad, rad, N] of actions in [-1, 1]."""
        a = jnp.clip(action, -1.0, 1.0)
        return self._act_low + (a + 1.0) / 2.0 * (self._act_high - self._act_low)

    def set_level(self, state: PursuitEvasionState, level: int | Array) -> PursuitEvasionState:
        """Same state at ``level`` (clipped to 1..10): the death rules use its distances from
        the next step on, new episodes its spawn boxes and randomization."""
        return state.replace(level=jnp.clip(jnp.asarray(level, jnp.int32), 1, self.n_levels))

    def mpc_state(self, state: PursuitEvasionState) -> dict[str, Array]:
        """{agent: (N, 12)} [p, rpy, v, rpy rates] of each evader."""
        x = dw.mpc_state(state.sim)
        return {agent: x[:, i] for i, agent in enumerate(AGENTS)}

    def observations(self, state: PursuitEvasionState) -> dict[str, Array]:
        """{agent: (N, 52)} observations laid out as ``OBS_LAYOUT``."""
        sim, alive = state.sim, state.alive
        n = self.n_worlds
        alive_f = alive.astype(jnp.float32)
        pos, vel = dw.position(sim), dw.velocity(sim)
        rot = dw.rotation_matrix(sim).reshape(n, 4, 9)
        rates = dw.body_rates(sim)
        blocks = jnp.concatenate([pos, vel, alive_f[..., None]], axis=-1) * alive_f[..., None]
        targets = (jax.nn.one_hot(state.target, 2) * alive_f[:, 2:, None]).reshape(n, 4)
        others = jnp.concatenate([blocks.reshape(n, 28), targets], axis=-1)
        obs = {}
        for i, agent in enumerate(AGENTS):
            own = jnp.concatenate([pos[:, i], vel[:, i], rot[:, i], rates[:, i]], -1)
            agent_id = jax.nn.one_hot(i, 2)[None, :] * alive_f[:, i, None]
            obs[agent] = jnp.concatenate([own, agent_id, others], -1)
        return obs

    def observation_layout(self, agent: str) -> dict[str, list[int]]:
        """{block name: [start, stop)} of an evader's observation (``OBS_LAYOUT``; SI units:
        m, m/s, rad/s; each drone block is position, velocity, alive)."""
        if agent not in AGENTS:
            raise KeyError(f"no agent {agent!r}; agents: {AGENTS}")
        return {name: [sl.start, sl.stop] for name, sl in OBS_LAYOUT.items()}

    def global_state(self, state: PursuitEvasionState) -> Array:
        """(N, 80) critic input laid out as ``STATE_LAYOUT``."""
        sim, n = state.sim, self.n_worlds
        alive_f = state.alive.astype(jnp.float32)
        rot = dw.rotation_matrix(sim).reshape(n, 4, 9)
        drones = jnp.concatenate(
            [dw.position(sim), dw.velocity(sim), rot, dw.body_rates(sim), alive_f[..., None]],
            axis=-1,
        ).reshape(n, 76)
        targets = jax.nn.one_hot(state.target, 2).reshape(n, 4)
        return jnp.concatenate([drones, targets], axis=-1)

    # ------------------------------------------------------------------ resets
    def spawn_positions(self, key: Array, level: Array) -> Array:
        """(N, 4, 3) start positions at ``level``: uniform boxes around the nominal positions
        (evaders: +-evader_spawn on every axis, pursuers: +-pursuer_spawn_xy/z). Without
        ``spawn_check`` (the published runs) one draw. With it, rounds of ``spawn_tries``
        candidates per world until each world has one that passes :meth:`spawn_ok` (the
        first passing one; after ``SPAWN_ROUNDS`` rounds the nominal spawn)."""
        cfg, n = self.cfg, self.n_worlds
        half = self.spawn_half_widths(level)

        def draw(k: Array, tries: int) -> Array:
            noise = jax.random.uniform(k, (tries, n, 4, 3), minval=-1.0, maxval=1.0)
            return self._nominal + noise * half

        if not cfg.spawn_check:
            return draw(key, 1)[0]

        # At level 1 the nominal pursuers (0.5 m apart) sit right at d_pp = 0.5 m: only
        # about one candidate in six clears d_pp + margin, so one round of tries is not
        # enough, and the nominal spawn is no safe fallback.
        def one_round(carry):
            i, k, pos, found = carry
            k, sub = jax.random.split(k)
            candidates = draw(sub, cfg.spawn_tries)
            ok = jax.vmap(lambda p: self.spawn_ok(p, level))(candidates)  # (tries, N)
            first = jnp.argmax(ok, axis=0)
            chosen = jnp.take_along_axis(candidates, first[None, :, None, None], axis=0)[0]
            take = ok.any(axis=0) & ~found
            return i + 1, k, jnp.where(take[:, None, None], chosen, pos), found | take

        start = (
            jnp.asarray(0),
            key,
            jnp.broadcast_to(self._nominal, (n, 4, 3)),
            jnp.zeros((n,), bool),
        )
        _, _, pos, _ = jax.lax.while_loop(
            lambda c: (c[0] < SPAWN_ROUNDS) & ~c[3].all(), one_round, start
        )
        return pos

    def spawn_half_widths(self, level: Array) -> Array:
        """(4, 3) half-widths (m) of the spawn boxes of e0, e1, p0, p1 at ``level``."""
        row = level_params(self.levels, level)
        pursuer = jnp.stack([row.pursuer_spawn_xy, row.pursuer_spawn_xy, row.pursuer_spawn_z])
        return jnp.stack([jnp.full((3,), row.evader_spawn)] * 2 + [pursuer] * 2)

    def spawn_ok(self, pos: Array, level: Array) -> Array:
        """(N,) bool: teammates at least collision distance + margin apart, evaders and pursuers
        farther apart than capture distance + margin, everyone inside the geofence and at least
        margin above its floor."""
        cfg = self.cfg
        row = level_params(self.levels, level)
        margin = cfg.spawn_margin
        d_ee = jnp.linalg.norm(pos[:, 0] - pos[:, 1], axis=-1)
        d_pp = jnp.linalg.norm(pos[:, 2] - pos[:, 3], axis=-1)
        d_pe = jnp.linalg.norm(pos[:, :2, None] - pos[:, None, 2:], axis=-1).min(axis=(1, 2))
        low = jnp.asarray(cfg.geofence_low) + jnp.asarray([0.0, 0.0, margin])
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
        k_spawn, k_phys, k_target = jax.random.split(key, 3)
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
        )
        mass = phys.mass
        if cfg.evader_mass is not None:
            mass = mass.at[:, :2].set(jnp.asarray(cfg.evader_mass, jnp.float32))
        pos = self.spawn_positions(k_spawn, state.level)
        sim = self.world.reset(state.sim, mask, pos, mass, phys.inertia)
        fresh = self._initial_state(state.level, sim)
        if cfg.random_targets:
            swap = jax.random.bernoulli(k_target, 0.5, (self.n_worlds, 1))
            fresh = fresh.replace(target=jnp.where(swap, 1 - fresh.target, fresh.target))
        return dw.select_worlds(mask, fresh, state)

    def _initial_state(self, level: Array, sim: Any = None) -> PursuitEvasionState:
        n = self.n_worlds
        return PursuitEvasionState(
            sim=self.world.init_data() if sim is None else sim,
            alive=jnp.ones((n, 4), bool),
            target=jnp.broadcast_to(jnp.arange(2, dtype=jnp.int32), (n, 2)),
            prev_cmd=jnp.broadcast_to(self.hover_cmd, (n, 2, 4)),
            time=jnp.zeros((n,), jnp.int32),
            episode_return=jnp.zeros((n,), jnp.float32),
            level=level,
        )

    def _check_spawn_boxes(self) -> None:
        """Raise unless, at every level, some candidates of the spawn boxes pass the check
        (e.g. evaders placed closer than d_ee + margin in a box of zero size never do)."""
        key = jax.random.key(0)
        for level in range(1, self.n_levels + 1):
            half = self.spawn_half_widths(jnp.asarray(level))
            noise = jax.random.uniform(key, (SPAWN_PROBES, 4, 3), minval=-1.0, maxval=1.0)
            rate = float(self.spawn_ok(self._nominal + noise * half, jnp.asarray(level)).mean())
            if rate < MIN_SPAWN_PASS_RATE:
                raise ValueError(
                    f"spawns around {self._nominal.tolist()} pass the spawn check at level"
                    f" {level} in {rate:.1%} of {SPAWN_PROBES} draws (collision distances plus"
                    " spawn_margin, geofence); move the nominal spawns apart"
                )
