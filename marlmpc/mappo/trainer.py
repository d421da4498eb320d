"""MAPPO for any environment of the env contract: an iteration = rollout + update, each
phase one jitted function.

``MAPPO(env, config)`` fixes every setting; ``init(key)`` returns a :class:`TrainState`
pytree and ``iteration(state)`` returns the next state and a dict of scalar metrics.
``train`` loops over iterations and reports through ``progress_fn(step, metrics)``; no
logging or file I/O happens here (see ``marlmpc.mappo.run``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import jax
import jax.numpy as jnp
from flax import struct
from jax.sharding import PartitionSpec

from marlmpc.envs import curriculum as cur
from marlmpc.envs.base import MultiAgentEnv, with_worlds
from marlmpc.hostcpu import Placement
from marlmpc.mappo.config import TrainConfig
from marlmpc.mappo.gae import gae
from marlmpc.mappo.learners import Learners, trainable
from marlmpc.mappo.losses import masked_mean
from marlmpc.mappo.normalization import RunningStats
from marlmpc.mappo.rollout import Carry, Transition, rollout, values_of
from marlmpc.mappo.sharding import AXIS, WorldLayout, WorldSplit
from marlmpc.mappo.update import Batch, make_optimizers, update


@struct.dataclass
class TrainState:
    """Everything a run needs to continue exactly: a checkpoint saves all of it."""

    params: dict  # {group: {"actor": ..., "critic": ...}}
    opt_state: dict  # {group: optax state}
    carry: Carry  # env state, observations, active flags, MPC warm starts
    value_stats: dict  # {group: RunningStats}
    curriculum: cur.CurriculumState
    key: jax.Array
    iteration: jax.Array  # () int32, iterations completed


class MAPPO:
    """Multi-agent PPO with a centralized critic per policy group (the paper's MAPPO).

    ``devices``: run the rollout split by worlds over these devices (``marlmpc.mappo.
    sharding``; at least two, and they must divide ``ppo.n_worlds``); None or one device:
    everything on the default device. ``placement``: which CPU cores each phase's threads
    may use (``marlmpc.hostcpu``).
    """

    def __init__(
        self,
        env: MultiAgentEnv,
        config: TrainConfig,
        placement: Placement | None = None,
        devices: Sequence[jax.Device] | None = None,
    ):
        ppo = config.ppo
        if (ppo.n_worlds * ppo.rollout_length) % ppo.minibatches:
            raise ValueError(
                f"n_worlds * rollout_length = {ppo.n_worlds * ppo.rollout_length} must split"
                f" into ppo.minibatches = {ppo.minibatches} equal parts"
            )
        if env.n_worlds != ppo.n_worlds:
            raise ValueError(f"env has {env.n_worlds} worlds but ppo.n_worlds = {ppo.n_worlds}")
        if not 1 <= config.level <= env.n_levels:
            raise ValueError(f"level {config.level} outside the env's levels 1..{env.n_levels}")
        self.env = env
        self.config = config
        self.learners = Learners.build(
            env,
            config.actor,
            config.critic,
            normalize_inputs=ppo.normalize_inputs,
            linearized=ppo.mpc_update == "linearized",
        )
        total_steps = config.iterations * ppo.epochs * ppo.minibatches
        self.optimizers = make_optimizers(self.learners, ppo, total_steps)
        self.placement = Placement() if placement is None else placement
        self.split = None
        if devices is not None and len(devices) > 1:
            if ppo.n_worlds % len(devices):
                raise ValueError(
                    f"ppo.n_worlds = {ppo.n_worlds} does not split over {len(devices)} devices;"
                    " use a multiple of the device count or one device"
                )
            self.split = WorldSplit(devices)
            self._shard_env = with_worlds(env, ppo.n_worlds // len(devices))
            self._carry_layout = WorldLayout.of(
                jax.eval_shape(lambda k: self._fresh_carry(env, k), jax.random.key(0)),
                jax.eval_shape(lambda k: self._fresh_carry(self._shard_env, k), jax.random.key(0)),
                env.n_worlds,
                self._shard_env.n_worlds,
            )
        self._collect_jit = jax.jit(self._collect)
        self._learn_jit = jax.jit(self._learn)

    def iteration(self, ts: TrainState) -> tuple[TrainState, dict]:
        """One iteration: the rollout (and its values) then the update, two jitted phases,
        each on the cores of ``self.placement`` (``marlmpc.hostcpu``); with a world split the
        rollout runs on every device and the update on the first."""
        if self.split is not None:
            ts = jax.device_put(ts, self.split.replicated())
            collected = self._collect_jit(ts)
            ts, collected = jax.device_put((ts, collected), self.split.devices[0])
            return self._learn_jit(ts, collected)
        if not self.placement.moves:
            return self._learn_jit(ts, self._collect_jit(ts))
        with self.placement.rollout():
            collected = jax.block_until_ready(self._collect_jit(ts))
        with self.placement.update():
            return jax.block_until_ready(self._learn_jit(ts, collected))

    def init(self, key: jax.Array | None = None) -> TrainState:
        """Fresh parameters, optimizers, worlds and curriculum (seed from the config)."""
        if key is None:
            key = jax.random.key(self.config.seed)
        k_params, k_env, key = jax.random.split(key, 3)
        params = self.learners.init(k_params)
        opt_state = {n: self.optimizers[n].init(trainable(params[n])) for n in self.learners.names}
        carry = self._fresh_carry(self.env, k_env)
        stats = {n: RunningStats.init() for n in self.learners.names}
        state = TrainState(
            params=params,
            opt_state=opt_state,
            carry=carry,
            value_stats=stats,
            curriculum=cur.init_curriculum(self.config.level),
            key=key,
            iteration=jnp.zeros((), jnp.int32),
        )
        return self.place(state)

    def template(self) -> TrainState:
        """The structure, shapes and dtypes of ``init()``'s state as ``jax.ShapeDtypeStruct``
        leaves, computed without running it: what restoring a checkpoint needs (a crazyflow
        env's reset, run op by op, compiled some 200 small programs, 10-15 s on one core)."""
        return jax.eval_shape(self.init, jax.random.key(self.config.seed))

    def _fresh_carry(self, env: MultiAgentEnv, key: jax.Array) -> Carry:
        """Freshly reset worlds of ``env`` at the configured level, MPC warm starts cold."""
        obs, env_state = env.reset(key, self.config.level)
        w = env.n_worlds
        return Carry(
            env_state=env_state,
            obs=obs,
            active={a: jnp.ones((w,), bool) for a in env.agents},
            warm={a: self.learners.actors[n].cold_start(w) for n, _, a in self.learners.members()},
        )

    @staticmethod
    def place(state: TrainState) -> TrainState:
        """Commit every leaf to the default device.

        Some env arrays come committed and others not; a mix makes the second call of
        ``iteration`` (whose inputs are all committed outputs) compile a second time.
        """
        return jax.device_put(state, jax.devices()[0])

    def _scales(self, stats: dict) -> dict:
        return {n: (s.mean, s.std) for n, s in stats.items()}

    def _collect(self, ts: TrainState) -> tuple:
        """The rollout phase: (carry, transitions, last values, next key, update key)."""
        key, k_roll, k_upd = jax.random.split(ts.key, 3)
        shared = (ts.params, self._scales(ts.value_stats))
        if self.split is None:
            carry, traj, last = self._rollout(self.env, shared, ts.carry, k_roll)
        else:

            def local(shared, carry, key):
                carry, traj, last = self._rollout(self._shard_env, shared, carry, key)
                return carry, (traj, last)

            # (T, W, ...) transitions and {agent: (W,)} last values are split by worlds.
            rest = (PartitionSpec(None, AXIS), PartitionSpec(AXIS))
            carry, (traj, last) = self.split.run(
                local, shared, ts.carry, k_roll, self._carry_layout, rest
            )
        return carry, traj, last, key, k_upd

    def _rollout(self, env: MultiAgentEnv, shared: tuple, carry: Carry, key: jax.Array):
        """(final carry, transitions, values of the final states) of ``env``'s worlds."""
        params, scales = shared
        carry, traj = rollout(
            env, self.learners, params, scales, carry, key, self.config.ppo.rollout_length
        )
        last = values_of(self.learners, params, scales, env.global_state(carry.env_state))
        return carry, traj, last

    def _learn(self, ts: TrainState, collected: tuple) -> tuple[TrainState, dict]:
        """The update phase on the rollout of ``_collect``: GAE, PPO, statistics,
        curriculum."""
        cfg, ppo, env, learners = self.config, self.config.ppo, self.env, self.learners
        carry, traj, last, key, k_upd = collected
        adv, ret = {}, {}
        for _, _, a in learners.members():
            adv[a], ret[a] = gae(
                traj.reward[a],
                traj.value[a],
                last[a],
                traj.valid[a],
                traj.cont[a],
                traj.boot[a],
                ppo.gamma,
                ppo.gae_lambda,
            )
        stats = dict(ts.value_stats)
        if ppo.normalize_values:
            for g in learners.groups:
                name = "+".join(g)
                rets = jnp.stack([ret[a] for a in g])
                valid = jnp.stack([traj.valid[a] for a in g])
                stats[name] = stats[name].merge(rets, valid)
        batch = self._batch(traj, adv, ret, stats)
        params, opt_state, diag = update(
            ts.params, ts.opt_state, batch, k_upd, learners, self.optimizers, ppo
        )
        if learners.linearized:
            diag = {**diag, **self._linearization_error(params, batch)}
        # Input statistics change between iterations only (rollout and update share them).
        params = learners.merge_inputs(params, traj.obs, traj.global_state, traj.valid)
        curriculum, done, success = ts.curriculum, traj.episode_done, traj.success
        curriculum = jax.lax.fori_loop(
            0, done.shape[0], lambda t, c: cur.record_episodes(c, done[t], success[t]), curriculum
        )
        if cfg.curriculum:
            curriculum, _ = cur.update_level(
                curriculum,
                env.n_levels,
                env.success_threshold,
                cfg.curriculum_block_world_steps,
                cfg.curriculum_regress,
            )
        else:  # still report block success rates
            curriculum, _ = cur.update_level(
                curriculum, env.n_levels, 2.0, cfg.curriculum_block_world_steps
            )
        env_state = env.set_level(carry.env_state, curriculum.level)
        carry = carry.replace(env_state=env_state)
        new = TrainState(params, opt_state, carry, stats, curriculum, key, ts.iteration + 1)
        return new, self._metrics(traj, diag, ts.curriculum.level, curriculum)

    def _batch(self, traj: Transition, adv: dict, ret: dict, stats: dict) -> Batch:
        ppo, learners = self.config.ppo, self.learners
        advantage, returns, value = {}, {}, {}
        for name, _, a in learners.members():
            s = stats[name]
            advantage[a] = adv[a]
            if ppo.normalize_advantages:
                mu = masked_mean(adv[a], traj.valid[a])
                sd = jnp.sqrt(masked_mean((adv[a] - mu) ** 2, traj.valid[a]))
                advantage[a] = (adv[a] - mu) / (sd + 1e-8)
            returns[a] = (ret[a] - s.mean) / s.std
            value[a] = (traj.value[a] - s.mean) / s.std
        batch = Batch.of(traj, advantage, returns, value)
        # (T, W, ...) -> (T * W, ...), spelled out: an agent without an MPC has (T, W, 0).
        return jax.tree.map(lambda x: x.reshape((x.shape[0] * x.shape[1],) + x.shape[2:]), batch)

    def _linearization_error(self, params: dict, batch: Batch, n: int = 256) -> dict:
        """How far the first-order MPC model is off after the update, on a fixed subsample of
        ``n`` samples per agent (evenly spaced over the rollout): |mean_exact - mean_lin| in
        units of the policy's std (RMS and max over valid samples and actions) and the mean KL
        between the two Gaussians (same std)."""
        learners = self.learners
        size = batch.global_state.shape[0]
        idx = jnp.linspace(0, size - 1, min(n, size)).astype(jnp.int32)
        sub = jax.tree.map(lambda x: x[idx], batch)
        sq, count, top, kl_sum, n_valid = 0.0, 0.0, 0.0, 0.0, 0.0
        for name in learners.names:
            if not learners.linearizes(name):
                continue
            exact = learners.act(params, name, sub.obs, sub.mpc_x0, sub.warm)
            lin = learners.act(params, name, sub.obs, sub.mpc_x0, sub.warm, lin=sub.lin)
            for agent in learners.groups[learners.names.index(name)]:
                # Agents may differ in action size (drone 4, rover 3): reduce per agent.
                z = (exact[agent].mean - lin[agent].mean) * jnp.exp(-exact[agent].log_std)
                m = sub.valid[agent].astype(z.dtype)
                sq = sq + jnp.sum(m[:, None] * z**2)
                count = count + jnp.sum(m) * z.shape[-1]
                top = jnp.maximum(top, jnp.max(jnp.abs(z) * m[:, None]))
                kl_sum = kl_sum + jnp.sum(m * 0.5 * jnp.sum(z**2, axis=-1))
                n_valid = n_valid + jnp.sum(m)
        return {
            "lin_err_rms": jnp.sqrt(sq / jnp.maximum(count, 1.0)),
            "lin_err_max": top,
            "lin_kl": kl_sum / jnp.maximum(n_valid, 1.0),
        }

    def _metrics(self, traj: Transition, diag: dict, level, curriculum) -> dict:
        done = traj.episode_done
        n_done = jnp.sum(done)
        per_done = lambda x: jnp.sum(jnp.where(done, x, 0.0)) / jnp.maximum(n_done, 1)  # noqa: E731
        valid = jnp.stack([traj.valid[a] for a in self.env.agents])
        rewards = jnp.stack([traj.reward[a] for a in self.env.agents])
        conv = jnp.stack([traj.converged[a] for a in self.env.agents])
        constrained = {}
        if any(getattr(a, "constraints", None) is not None for a in self.learners.actors.values()):
            viol = jnp.stack([traj.violation[a] for a in self.env.agents])
            constrained = {
                # Share of valid agent-steps whose MPC could not meet its soft state
                # constraints (a slack above 1 mm or 1e-3 constraint units), and the largest.
                "mpc_constraint_violated": masked_mean((viol > 1e-3).astype(jnp.float32), valid),
                "mpc_constraint_violation_max": jnp.max(jnp.where(valid, viol, 0.0)),
            }
        return {
            "episodes": n_done,
            "success_rate": per_done(traj.success.astype(jnp.float32)),
            "episode_return": per_done(traj.episode_return),
            "episode_length": per_done(traj.episode_length.astype(jnp.float32)),
            "reward_per_step": masked_mean(rewards, valid),
            "level": level,
            "next_level": curriculum.level,
            "block_success_rate": cur.success_rate(curriculum),
            "last_block_success_rate": curriculum.last_rate,
            "mpc_nonconverged": 1.0 - masked_mean(conv.astype(jnp.float32), valid),
            **constrained,
            **{
                ("mpc_nonconverged_update" if k == "mpc_nonconverged" else k): v
                for k, v in diag.items()
            },
        }

    def train(
        self,
        state: TrainState,
        iterations: int,
        progress_fn: Callable[[int, dict], None] | None = None,
    ) -> TrainState:
        """Run ``iterations`` iterations; ``progress_fn(world_steps, metrics)`` after each."""
        for _ in range(iterations):
            state, metrics = self.iteration(state)
            if progress_fn is not None:
                step = int(state.iteration) * self.config.world_steps_per_iteration
                progress_fn(step, jax.device_get(metrics))
        return state
