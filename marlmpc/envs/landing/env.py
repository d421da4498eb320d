"""Drone landing on a moving mecanum rover (paper, "Drone Landing on Ground Robot").

Two heterogeneous agents with separate policies: ``drone`` (a Crazyflie in crazyflow,
``first_principles`` at 500 Hz, attitude control at 50 Hz) and ``rover`` (the X3 model of
:mod:`marlmpc.envs.rover`, integrated at the same 500 Hz inside each 50 Hz step). The drone
must touch down on the pad the rover carries; the episode ends on a landing, a crash, the
drone leaving the arena, or the time limit. Implements :mod:`marlmpc.envs.base`.

Actions in [-1, 1]: drone [roll, pitch, yaw, thrust] mapped linearly onto the drone action
box (``LandingConfig.drone_action_box``: +-0.1, +-0.1, +-0.001 rad, 0.077-0.72 N); rover
[vx, vy, omega] times (1 m/s, 1 m/s, 5 rad/s) at every level (the level only sets the
rover's spawn box and initial velocity). From level 4 an Ornstein-Uhlenbeck disturbance
force and torque act on the drone. Observations, events and rewards: ``observations``,
``events``, ``rewards``; settings: ``config``.

``infos`` adds to the contract ``events`` {landed, crashed, out_of_bounds, rover_at_edge,
pad_contact}: (n,) bool of the step, before the reset, and crash_causes, (n,) int32 bit mask
over ``events.CRASH_CAUSES``. Both agents stay active (``alive``)
until an event ends the episode.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from crazyflow.sim.data import SimData
from flax import struct

from marlmpc.dynamics import rover as rover_model
from marlmpc.dynamics.mecanum import inverse_kinematics
from marlmpc.envs import drone_world as dw
from marlmpc.envs.base import AgentSpec, SpecDims
from marlmpc.envs.curriculum import level_params, table_size
from marlmpc.envs.landing.config import LEVELS, LandingConfig, LandingLevels
from marlmpc.envs.landing.constraints import drone_constraints
from marlmpc.envs.landing.events import landing_events
from marlmpc.envs.landing.observations import (
    DRONE_OBS_DIM,
    DRONE_OBS_LAYOUT,
    ROVER_OBS_DIM,
    ROVER_OBS_LAYOUT,
    STATE_DIM,
    LandingFrame,
    drone_observation,
    global_state,
    landing_frame,
    rover_observation,
)
from marlmpc.envs.landing.rewards import agent_rewards, reward_terms
from marlmpc.envs.randomization import draw_physics
from marlmpc.envs.rover import RoverState, rover_init, rover_mpc_state, rover_step

Array = jax.Array
AGENTS = ("drone", "rover")


@struct.dataclass
class LandingState:
    """Everything that changes, per world (n = n_worlds).

    Attributes:
        sim: crazyflow SimData of the n worlds x 1 drone.
        rover: rover state.
        drone_cmd: (n, 4) last drone command [roll, pitch, yaw (rad), thrust (N)].
        rover_cmd: (n, 3) last rover command [vx, vy (m/s), omega (rad/s)].
        d_xy: (n,) horizontal drone-pad distance after the last step, m.
        d_z: (n,) |z_d - h_r| after the last step, m.
        t: (n,) int32 steps taken in the current episode.
        episode_return: (n, 2) return so far of (drone, rover).
        level: () int32 curriculum level, 1-based.
    """

    sim: SimData
    rover: RoverState
    drone_cmd: Array
    rover_cmd: Array
    d_xy: Array
    d_z: Array
    t: Array
    episode_return: Array
    level: Array


DRONE_LOG_STD = (-0.5, -0.5, -1.0, -1.3)
"""Published initial log-std of the drone's [roll, pitch, yaw, thrust] actions."""
ROVER_LOG_STD = (-0.6, -0.6, -0.6)
"""Published initial log-std of the rover's [vx, vy, omega] actions."""


class LandingEnv(SpecDims):
    """The landing environment; keyword arguments are :class:`LandingConfig` fields
    (registered as ``landing`` by :mod:`marlmpc.envs.landing.task`)."""

    agents: tuple[str, ...] = AGENTS
    policy_groups: tuple[tuple[str, ...], ...] = (("drone",), ("rover",))
    state_dim: int = STATE_DIM

    def __init__(self, **overrides: Any):
        self.cfg = cfg = LandingConfig(**overrides)
        self.n_worlds = cfg.n_worlds
        self.levels = LEVELS
        self.n_levels = table_size(LEVELS)
        self.success_threshold = cfg.success_threshold
        self.world = dw.DroneWorld(
            n_worlds=cfg.n_worlds,
            n_drones=1,
            drone=cfg.drone,
            sim_freq=cfg.sim_freq,
            control_freq=cfg.control_freq,
            attitude_freq=cfg.attitude_freq,
            nominal_mass=cfg.drone_mass,
        )
        low, high = cfg.drone_action_box()
        r_low, r_high = rover_model.action_bounds()
        self.drone_low = jnp.asarray(low, jnp.float32)
        self.drone_high = jnp.asarray(high, jnp.float32)
        self.rover_high = jnp.asarray(r_high, jnp.float32)
        self.hover_cmd = jnp.asarray([0.0, 0.0, 0.0, cfg.drone_mass * dw.GRAVITY], jnp.float32)
        self.specs = {
            "drone": AgentSpec(
                DRONE_OBS_DIM,
                4,
                tuple(map(float, low)),
                tuple(map(float, high)),
                "quadrotor",
                12,
                log_std_init=DRONE_LOG_STD,
                mpc_cost="quadrotor_shared",
                mpc_constraints={"safe": drone_constraints(cfg, LEVELS)},
            ),
            "rover": AgentSpec(
                ROVER_OBS_DIM,
                3,
                tuple(map(float, r_low)),
                tuple(map(float, r_high)),
                "rover",
                6,
                log_std_init=ROVER_LOG_STD,
                mpc_cost="rover",
                mpc_constraints={"safe": None},
            ),
        }

    # ------------------------------------------------------------------ contract
    def reset(
        self, key: Array, level: int | Array | None = None
    ) -> tuple[dict[str, Array], LandingState]:
        """New episodes in all worlds at ``level`` (default: the config's level)."""
        level = jnp.asarray(self.cfg.level if level is None else level, jnp.int32)
        everywhere = jnp.ones((self.n_worlds,), bool)
        state = self._spawn(key, level, self.world.init_data(), everywhere)
        return self._obs(self.frame(state)), state

    def step(
        self, key: Array, state: LandingState, actions: dict[str, Array]
    ) -> tuple[dict[str, Array], LandingState, dict[str, Array], dict[str, Array], dict]:
        self._check_actions(actions)
        drone_cmd = self.drone_command(actions["drone"])
        rover_cmd = jnp.clip(actions["rover"], -1.0, 1.0) * self.rover_high
        return self.step_commands(key, state, drone_cmd, rover_cmd)

    def step_commands(
        self,
        key: Array,
        state: LandingState,
        drone_cmd: Array,
        rover_cmd: Array,
        wheel_gain: Array | None = None,
    ) -> tuple[dict[str, Array], LandingState, dict[str, Array], dict[str, Array], dict]:
        """:meth:`step` from physical commands: drone (n, 4) [roll, pitch, yaw (rad), thrust
        (N)], rover (n, 3) [vx, vy (m/s), omega (rad/s)]; ``wheel_gain`` (n, 4) as in
        ``rover_step`` (the transfer trials' wheel-speed error)."""
        cfg = self.cfg
        k_spawn, k_dist = jax.random.split(key)
        row = level_params(self.levels, state.level)
        sim = self._disturb(k_dist, state.sim, row)
        sim = self.world.step(sim, drone_cmd[:, None, :])
        rover = rover_step(
            state.rover, rover_cmd, cfg.dt, self.world.n_substeps, wheel_gain=wheel_gain
        )
        edge = cfg.rover_arena_half_size
        held = jnp.clip(rover.pos, -edge, edge)
        at_edge = jnp.any(jnp.abs(held) >= edge, axis=-1)
        rover = rover.replace(pos=held)

        frame = landing_frame(sim, rover, cfg.pad_height)
        events = landing_events(
            frame, at_edge, cfg, row.landing_zone_radius, row.landing_max_descent_speed
        )
        terms = reward_terms(
            frame,
            state.d_xy,
            state.d_z,
            events,
            drone_cmd,
            state.drone_cmd,
            rover_cmd,
            state.rover_cmd,
            cfg,
            row.landing_zone_radius,
        )
        r_drone, r_rover = agent_rewards(terms)
        t = state.t + 1
        terminated = events.terminated
        truncated = (t >= cfg.max_steps) & ~terminated
        done = terminated | truncated
        after = state.replace(
            sim=sim,
            rover=rover,
            drone_cmd=drone_cmd,
            rover_cmd=rover_cmd,
            d_xy=frame.d_xy,
            d_z=frame.d_z,
            t=t,
            episode_return=state.episode_return + jnp.stack([r_drone, r_rover], axis=-1),
        )
        nxt = self._spawn(k_spawn, state.level, after.sim, done, keep=after)
        alive = ~terminated
        infos = {
            "episode_done": done,
            "terminated": terminated,
            "truncated": truncated,
            "success": events.landed,
            "alive": {a: alive for a in AGENTS},
            "mpc_state": self.mpc_state(nxt),
            "final_global_state": global_state(frame),
            "episode_return": {a: after.episode_return[:, i] for i, a in enumerate(AGENTS)},
            "episode_length": t,
            "level": jnp.broadcast_to(state.level, (self.n_worlds,)),
            "reward_terms": terms,
            "events": {
                "landed": events.landed,
                "crashed": events.crashed,
                "out_of_bounds": events.out_of_bounds,
                "rover_at_edge": events.rover_at_edge,
                "pad_contact": events.pad_contact,
                "crash_causes": events.crash_causes,
            },
        }
        rewards = {"drone": r_drone, "rover": r_rover}
        dones = {"drone": done, "rover": done, "__all__": done}
        return self._obs(self.frame(nxt)), nxt, rewards, dones, infos

    def observation_layout(self, agent: str) -> dict[str, list[int]]:
        """{block name with units: [start, stop)} of ``agent``'s observation vector."""
        table = {"drone": DRONE_OBS_LAYOUT, "rover": ROVER_OBS_LAYOUT}[agent]
        return {name: [sl.start, sl.stop] for name, sl in table.items()}

    def global_state(self, state: LandingState) -> Array:
        """(n_worlds, 24) critic input (slices in :mod:`landing_obs`)."""
        return global_state(self.frame(state))

    def mpc_state(self, state: LandingState) -> dict[str, Array]:
        """drone (n, 12) [p, rpy, v, rpy rates]; rover (n, 6) [x, y, theta, vx, vy, omega].

        Positions are relative to the partner: the drone's to the pad centre (the rover's
        (x, y) at height h_r), the rover's to the drone's (x, y). The models are translation
        invariant, so this changes nothing for relative references; absolute ones (see
        ``marlmpc.policies.mpc_actor``) then lie around the meeting point.
        """
        drone = dw.mpc_state(state.sim)[:, 0]
        pad = jnp.concatenate(
            [state.rover.pos, jnp.full_like(state.rover.pos[:, :1], self.cfg.pad_height)], -1
        )
        rover = rover_mpc_state(state.rover)
        return {
            "drone": drone.at[:, :3].add(-pad),
            "rover": rover.at[:, :2].add(-drone[:, :2]),
        }

    def set_level(self, state: LandingState, level: int | Array) -> LandingState:
        if isinstance(level, int | np.integer) and not 1 <= level <= self.n_levels:
            raise ValueError(f"level must be in 1..{self.n_levels}, got {level}")
        return state.replace(level=jnp.asarray(level, jnp.int32))

    # ------------------------------------------------------------------ helpers
    def frame(self, state: LandingState) -> LandingFrame:
        """Kinematic snapshot of ``state`` (drone, rover, pad)."""
        return landing_frame(state.sim, state.rover, self.cfg.pad_height)

    def drone_command(self, action: Array) -> Array:
        """Physical drone command (n, 4) from normalized actions (n, 4) in [-1, 1]."""
        a = jnp.clip(action, -1.0, 1.0)
        return self.drone_low + 0.5 * (a + 1.0) * (self.drone_high - self.drone_low)

    def drone_action(self, cmd: Array) -> Array:
        """Inverse of :meth:`drone_command`: normalized actions (n, 4), clipped to [-1, 1]."""
        a = 2.0 * (cmd - self.drone_low) / (self.drone_high - self.drone_low) - 1.0
        return jnp.clip(a, -1.0, 1.0)

    def _obs(self, f: LandingFrame) -> dict[str, Array]:
        return {"drone": drone_observation(f), "rover": rover_observation(f)}

    def _check_actions(self, actions: dict[str, Array]) -> None:
        for agent in AGENTS:
            if agent not in actions:
                raise KeyError(f"actions lack agent {agent!r}; expected keys {AGENTS}")
            want = (self.n_worlds, self.specs[agent].act_dim)
            if tuple(jnp.shape(actions[agent])) != want:
                got = tuple(jnp.shape(actions[agent]))
                raise ValueError(f"actions[{agent!r}] has shape {got}, expected {want}")

    def _disturb(self, key: Array, sim: SimData, row: LandingLevels) -> SimData:
        """One control step of the Ornstein-Uhlenbeck disturbance on the drone:
        F <- F - theta F dt + sigma sqrt(2 theta dt) N(0, 1) (sigma the stationary std of
        the level), likewise the torque; zero at levels without disturbance."""
        cfg = self.cfg
        on = 1.0 if cfg.randomize else 0.0
        theta, dt = cfg.disturbance_theta, cfg.dt
        kf, kt = jax.random.split(key)
        scale = np.sqrt(2.0 * theta * dt)
        force, torque = sim.states.force, sim.states.torque
        force = (
            force
            - theta * force * dt
            + on * row.sigma_force * scale * jax.random.normal(kf, force.shape)
        )
        torque = (
            torque
            - theta * torque * dt
            + on * row.sigma_torque * scale * (jax.random.normal(kt, torque.shape))
        )
        return dw.set_disturbance(sim, force, torque)

    def _spawn(
        self,
        key: Array,
        level: Array,
        sim: SimData,
        mask: Array,
        keep: LandingState | None = None,
    ) -> LandingState:
        """New episodes at ``level`` in the worlds where ``mask`` (n,); others from ``keep``.

        Rover uniform in |x|, |y| <= rover_spawn_xy with a uniform heading and body velocity
        vx, vy uniform in +-v_max, omega in +-5 v_max (wheels at the matching speeds);
        drone uniform in |x|, |y| <= spawn_dxy at a uniform height in [spawn_z_low,
        spawn_z_high], level and at rest with rotors at hover rpm, no disturbance; mass and
        inertia drawn with the level's sigmas when ``randomize``.
        """
        cfg, n = self.cfg, self.n_worlds
        row = level_params(self.levels, level)
        k_pos, k_head, k_off, k_z, k_phys, k_vel = jax.random.split(key, 6)
        half = row.rover_spawn_xy
        rover_pos = jax.random.uniform(k_pos, (n, 2), minval=-1.0, maxval=1.0) * half
        heading = jax.random.uniform(k_head, (n,), minval=-jnp.pi, maxval=jnp.pi)
        unit = jax.random.uniform(k_vel, (n, 3), minval=-1.0, maxval=1.0)
        rover_vel = unit * row.rover_v_max * jnp.asarray([1.0, 1.0, 5.0])
        xy = jax.random.uniform(k_off, (n, 2), minval=-1.0, maxval=1.0) * row.spawn_dxy
        z = jax.random.uniform(k_z, (n, 1), minval=row.spawn_z_low, maxval=row.spawn_z_high)
        drone_pos = jnp.concatenate([xy, z], axis=-1)
        on = 1.0 if cfg.randomize else 0.0
        phys = draw_physics(
            k_phys,
            n,
            1,
            cfg.drone_mass,
            self.world.nominal_inertia,
            sigma_mass=on * row.sigma_mass,
            sigma_inertia=on * row.sigma_inertia,
        )
        sim = self.world.reset(sim, mask, drone_pos[:, None, :], phys.mass, phys.inertia)
        rover = rover_init(rover_pos, heading)
        rover = rover.replace(wheel_speeds=inverse_kinematics(rover_vel).astype(jnp.float32))
        fresh = LandingState(
            sim=sim,
            rover=rover,
            drone_cmd=jnp.broadcast_to(self.hover_cmd, (n, 4)),
            rover_cmd=rover_vel.astype(jnp.float32),
            d_xy=jnp.zeros((n,), jnp.float32),
            d_z=jnp.zeros((n,), jnp.float32),
            t=jnp.zeros((n,), jnp.int32),
            episode_return=jnp.zeros((n, 2), jnp.float32),
            level=jnp.asarray(level, jnp.int32),
        )
        f = self.frame(fresh)
        fresh = fresh.replace(d_xy=f.d_xy, d_z=f.d_z)
        if keep is None:
            return fresh

        def pick(new: Array, old: Array) -> Array:
            if old.ndim == 0:  # the level is shared by all worlds
                return old
            return jnp.where(mask.reshape((n,) + (1,) * (old.ndim - 1)), new, old)

        mixed = jax.tree.map(pick, fresh.replace(sim=None), keep.replace(sim=None))
        return mixed.replace(sim=sim)
