"""Deterministic evaluation episodes: one jitted ``lax.scan`` over many worlds at once.

Every world plays its *first* episode to the end (the env's time limit bounds it); later,
auto-reset episodes are ignored. What an episode is summarized by is the env's business
(``marlmpc.eval.outcomes``): per step it returns values to *sum* over the first episode
and values to *keep* from the step the first episode ended.

A :class:`Controller` says how the agents act: the trained actors with Gaussian-mean
actions (:func:`learned_controller`) or a scripted law (tests, baselines).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from marlmpc.mappo.learners import Learners
from marlmpc.policies import distributions

Array = jax.Array
# step_summary(env, infos) -> (sums, finals): dicts of (W,) arrays of one step.
StepSummary = Callable[[Any, dict], tuple[dict[str, Array], dict[str, Array]]]


@dataclass(frozen=True, eq=False)
class Controller:
    """How the agents act during evaluation.

    Attributes:
        act: ``act(params, obs, env_state, memory) -> (actions, memory)`` with agent-keyed
            (W, act_dim) actions in [-1, 1]; ``memory`` is the controller's own pytree (MPC
            warm starts) and ``params`` whatever the controller was given (None if scripted).
        init_memory: ``init_memory(W)`` -> memory of W fresh episodes.
        act_with_stats: ``act`` plus per-step counts {name: (W,)}, summed over each world's
            first episode into ``EpisodeResults.sums`` (a learned controller's MPC steps,
            non-converged solves, constrained steps and constraint violations), or None.
    """

    act: Callable[[Any, dict, Any, Any], tuple[dict[str, Array], Any]]
    init_memory: Callable[[int], Any]
    act_with_stats: Callable[[Any, dict, Any, Any], tuple[dict, Any, dict]] | None = None


def learned_controller(env: Any, learners: Learners) -> Controller:
    """The trained actors acting with their distributions' modes (the deterministic policy:
    Gaussian means, or the most likely choice of a discrete actor)."""

    def act_with_stats(params, obs, env_state, warm):
        x0 = env.mpc_state(env_state)
        actions, new_warm, stats = {}, {}, {}
        for name in learners.names:
            actor = learners.actors[name]
            for agent, out in learners.act(params, name, obs, x0, warm).items():
                actions[agent] = jnp.clip(distributions.sample(out, None, True), -1.0, 1.0)
                new_warm[agent] = actor.record(out.warm, actions[agent])
                if hasattr(actor, "ocp"):
                    _count(stats, "mpc_steps", jnp.ones_like(out.converged))
                    _count(stats, "mpc_nonconverged", ~out.converged)
                if out.violation is not None:
                    _count(stats, "mpc_constrained_steps", jnp.ones_like(out.converged))
                    _count(stats, "mpc_constraint_violated", out.violation > VIOLATION_TOL)
        return actions, new_warm, stats

    def act(params, obs, env_state, warm):
        return act_with_stats(params, obs, env_state, warm)[:2]

    def init_memory(n: int):
        return {a: learners.actors[name].cold_start(n) for name, _, a in learners.members()}

    return Controller(act, init_memory, act_with_stats)


VIOLATION_TOL = 1e-3
"""A solve violates its soft state constraints when its largest slack exceeds this
(constraint units; the training metric ``mpc_constraint_violated`` uses the same)."""


def _count(stats: dict, name: str, flags: Array) -> None:
    stats[name] = stats.get(name, 0) + flags.astype(jnp.int32)


def constant_controller(actions: dict[str, tuple[float, ...]]) -> Controller:
    """Every world and step acts with the fixed normalized ``actions`` {agent: (act_dim,)}."""

    def act(params, obs, env_state, memory):
        del params, env_state
        n = next(iter(obs.values())).shape[0]
        full = lambda u: jnp.broadcast_to(jnp.asarray(u, jnp.float32), (n, len(u)))  # noqa: E731
        return {a: full(u) for a, u in actions.items()}, memory

    return Controller(act, lambda n: ())


@struct.dataclass
class EpisodeResults:
    """First-episode summaries of W worlds.

    Attributes:
        sums: {name: (W,)} per-step values summed over each world's first episode.
        finals: {name: (W,)} values of the step each world's first episode ended.
        finished: (W,) bool, the first episode ended within the steps run.
        trace: (T, W, K, 3) positions before each step if traced, else None.
        in_episode: (T, W) bool, step t belongs to the world's first episode (with trace).
    """

    sums: dict[str, Array]
    finals: dict[str, Array]
    finished: Array
    trace: Array | None = None
    in_episode: Array | None = None


def episode_runner(
    env: Any,
    controller: Controller,
    summary: StepSummary,
    steps: int,
    prepare: Callable[[dict, Any, Any], tuple[dict, Any]] | None = None,
    trace: Callable[[Any], Array] | None = None,
    chunk: int = 50,
    level: int | None = None,
) -> Callable[[Any, Array, Any], EpisodeResults]:
    """Compile ``run(params, key, extra) -> EpisodeResults`` for this env and controller.

    Args:
        summary: per-step summary (see module docstring).
        steps: env steps to run; at least the episode length, so every world finishes.
        prepare: ``prepare(obs, state, extra) -> (obs, state)`` applied after the reset (the
            mass sweep sets the simulated masses from ``extra``); None ignores ``extra``.
        trace: ``trace(state) -> (W, K, 3)`` positions to record every step (trajectory
            figures, videos); None records nothing.
        chunk: without a trace, steps run in chunks of this many and stop after the chunk
            in which the last world's first episode ended (episodes that end early, e.g. by
            capture, then cost no time); with a trace all ``steps`` run, so the record has a
            fixed length.
        level: curriculum level the episodes start at (``env.reset``'s; None: the env's
            configured level).

    ``finals`` always include the env's ``success`` flag (``infos["success"]``) beside the
    summary's own.

    Step keys only drive the env's auto-resets, so first-episode results do not depend on
    ``chunk`` or on tracing: they are fixed by ``key`` (the spawns) alone.
    The function is jitted once; calling it again with new ``params``, ``key`` or ``extra``
    of the same shapes does not recompile.
    """
    if steps < 1:
        raise ValueError(f"steps must be positive, got {steps}")

    def run(params, key, extra) -> EpisodeResults:
        k_reset, k_run = jax.random.split(key)
        obs, state = env.reset(k_reset, level)
        if prepare is not None:
            obs, state = prepare(obs, state, extra)
        n = env.n_worlds

        def body(carry, k):
            obs, state, memory, seen, sums, finals = carry
            if controller.act_with_stats is None:
                actions, memory = controller.act(params, obs, state, memory)
                stats = {}
            else:
                actions, memory, stats = controller.act_with_stats(params, obs, state, memory)
            pos = trace(state) if trace is not None else None
            obs, state, _, _, infos = env.step(k, state, actions)
            step_sums, step_finals = _with_success(summary, env, infos)
            step_sums = {**step_sums, **stats}
            live = ~seen
            sums = {name: sums[name] + jnp.where(live, v, 0) for name, v in step_sums.items()}
            new = infos["episode_done"] & live
            finals = {name: jnp.where(new, v, finals[name]) for name, v in step_finals.items()}
            out = (pos, live) if trace is not None else None
            return (obs, state, memory, seen | infos["episode_done"], sums, finals), out

        def first_step(p, o, s):
            infos, stats = _step_infos(env, controller, p, o, s)
            sums, finals = _with_success(summary, env, infos)
            return {**sums, **stats}, finals

        sums0, finals0 = jax.eval_shape(first_step, params, obs, state)
        zeros = lambda tree: jax.tree.map(lambda s: jnp.zeros(s.shape, s.dtype), tree)  # noqa: E731
        memory = controller.init_memory(n)
        carry = (obs, state, memory, jnp.zeros((n,), bool), zeros(sums0), zeros(finals0))
        if trace is None:
            (_, _, _, seen, sums, finals) = _run_chunks(body, carry, k_run, steps, chunk)
            return EpisodeResults(sums, finals, seen)
        keys = jax.random.split(k_run, steps)
        (_, _, _, seen, sums, finals), out = jax.lax.scan(body, carry, keys)
        return EpisodeResults(sums, finals, seen, out[0], out[1])

    return jax.jit(run)


def _run_chunks(body, carry, key: Array, steps: int, chunk: int):
    """``lax.scan`` of ``body`` in chunks of ``chunk`` steps inside a ``while_loop`` that ends
    once every world is ``seen`` (carry[3]) or ``steps`` (rounded up to chunks) have run."""
    chunk = max(1, min(chunk, steps))
    n_chunks = -(-steps // chunk)

    def cond(c):
        i, inner = c
        return (i < n_chunks) & ~jnp.all(inner[3])

    def step_chunk(c):
        i, inner = c
        keys = jax.random.split(jax.random.fold_in(key, i), chunk)
        inner, _ = jax.lax.scan(body, inner, keys)
        return i + 1, inner

    _, carry = jax.lax.while_loop(cond, step_chunk, (jnp.zeros((), jnp.int32), carry))
    return carry


def _step_infos(env, controller, params, obs, state):
    """(``infos``, the controller's stats) of one step (traced abstractly, to size the
    accumulators)."""
    memory = controller.init_memory(env.n_worlds)
    if controller.act_with_stats is None:
        actions, stats = controller.act(params, obs, state, memory)[0], {}
    else:
        actions, _, stats = controller.act_with_stats(params, obs, state, memory)
    return env.step(jax.random.key(0), state, actions)[4], stats


def _with_success(summary: StepSummary, env: Any, infos: dict) -> tuple[dict, dict]:
    sums, finals = summary(env, infos)
    return sums, {**finals, "success": infos["success"]}
