"""Evaluating a run (or any controller) on fresh, seeded episodes: outcome tables and
recorded trajectories."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import jax
import numpy as np

from marlmpc.eval.episodes import Controller, EpisodeResults, episode_runner, learned_controller
from marlmpc.eval.outcomes import NoEvaluation, outcomes_for, summary_for
from marlmpc.eval.runs import LoadedRun, eval_env, load_run


def episode_steps(env: Any) -> int:
    """Steps of one full-length episode of ``env`` (its time limit)."""
    cfg = env.cfg
    return int(cfg.episode_steps if hasattr(cfg, "episode_steps") else cfg.max_steps)


def positions_trace(env_name: str):
    """``trace(state) -> (W, K, 3)`` world positions of the bodies the task's figures draw
    (its ``TaskOutcomes.positions``)."""
    return outcomes_for(env_name).positions


def run_episodes(
    env: Any,
    env_name: str,
    controller: Controller,
    params: Any = None,
    seed: int = 0,
    trace: bool = False,
    level: int | None = None,
) -> EpisodeResults:
    """First episodes of all ``env.n_worlds`` worlds under ``controller`` at ``level``
    (None: the env's configured level), as numpy arrays."""
    runner = episode_runner(
        env,
        controller,
        summary_for(env_name),
        episode_steps(env),
        trace=positions_trace(env_name) if trace else None,
        level=level,
    )
    out = jax.device_get(runner(params, jax.random.key(seed), None))
    if not np.all(out.finished):
        raise RuntimeError("some evaluation episodes did not end within the time limit")
    return EpisodeResults(
        {k: np.asarray(v) for k, v in out.sums.items()},
        {k: np.asarray(v) for k, v in out.finals.items()},
        np.asarray(out.finished),
        None if out.trace is None else np.asarray(out.trace),
        None if out.in_episode is None else np.asarray(out.in_episode),
    )


def outcome_table(env_name: str, results: EpisodeResults) -> dict[str, Any]:
    """The task's result table (pursuit counts, landing Table 5, ...) of evaluated episodes."""
    return outcomes_for(env_name).table(results.sums, results.finals)


def episode_outcomes(env_name: str, results: EpisodeResults) -> list[dict[str, Any]] | None:
    """One row per evaluated episode (the task's ``TaskOutcomes.episodes``: index, outcome,
    length, return, task figures such as the landing's touchdown error), or None for a task
    without per-episode rows."""
    rows = outcomes_for(env_name).episodes
    return None if rows is None else rows(results.sums, results.finals)


def evaluate_run(
    run: LoadedRun | Path,
    episodes: int = 100,
    level: int | None = None,
    seed: int = 0,
    randomize: bool = False,
    trace: bool = False,
    transfer: Any = False,
) -> tuple[dict[str, Any], EpisodeResults]:
    """Evaluate a trained run with deterministic (mean) actions on ``episodes`` seeded
    episodes at ``level`` (default: the level its checkpoint reached); ``transfer``
    (tasks with a transfer world, e.g. landing): True for its default perturbed world
    (landing: ``TransferConfig()`` of ``marlmpc.envs.landing.transfer``), or that world
    with other errors (a ``TransferConfig``).

    Returns:
        (report, results): a JSON-ready dict {run, env, level, episodes, seed, randomize,
        transfer, world_steps, table, per_episode (``episode_outcomes``; absent for a task
        without per-episode rows), mpc (with MPC actors)} and the raw per-episode results.
    """
    if episodes < 1:
        raise ValueError(f"episodes must be positive, got {episodes}")
    if not isinstance(run, LoadedRun):
        run = load_run(Path(run))
    level = run.level if level is None else level
    env = eval_env(run.config, episodes, level, randomize)
    if not 1 <= level <= env.n_levels:
        raise ValueError(
            f"level {level} is out of range: {run.config.env} has levels 1..{env.n_levels}"
        )
    perturbed = None
    if transfer is not False:
        world = outcomes_for(run.config.env).transfer
        if world is None:
            raise NoEvaluation(f"{run.config.env} defines no transfer world")
        env = world(env, transfer)
        perturbed = dataclasses.asdict(env.transfer)
    results = run_episodes(
        env, run.config.env, learned_controller(env, run.learners), run.params, seed, trace, level
    )
    report = {
        "run": str(run.run_dir),
        "env": run.config.env,
        "level": level,
        "episodes": episodes,
        "seed": seed,
        "randomize": randomize,
        "transfer": perturbed,
        "world_steps": run.meta.get("world_steps"),
        "table": outcome_table(run.config.env, results),
    }
    per_episode = episode_outcomes(run.config.env, results)
    if per_episode is not None:
        report["per_episode"] = per_episode
    report.update(solver_report(results.sums))
    return report, results


def solver_report(sums: dict) -> dict[str, Any]:
    """{"mpc": {...}} counts of the MPC actors' solves over the evaluated episodes: agent
    steps, non-converged solves and, with state constraints, constrained steps and those
    whose solve violated them (``marlmpc.eval.episodes.VIOLATION_TOL``); {} without MPC."""
    if "mpc_steps" not in sums:
        return {}
    total = lambda name: int(np.sum(np.asarray(sums[name])))  # noqa: E731
    out = {"steps": total("mpc_steps"), "nonconverged": total("mpc_nonconverged")}
    if "mpc_constrained_steps" in sums:
        out["constrained_steps"] = total("mpc_constrained_steps")
        out["constraint_violated"] = total("mpc_constraint_violated")
        out["constraint_violated_share"] = out["constraint_violated"] / max(
            out["constrained_steps"], 1
        )
    return {"mpc": out}
