"""Evaluating a run (or any controller) on fresh, seeded episodes: outcome tables and
recorded trajectories."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from marlmpc.envs import drone_world as dw
from marlmpc.envs.landing.transfer import TransferConfig, TransferLanding
from marlmpc.eval.episodes import Controller, EpisodeResults, episode_runner, learned_controller
from marlmpc.eval.outcomes import NoEvaluation, landing_table, pursuit_table, summary_for
from marlmpc.eval.runs import LoadedRun, eval_env, load_run


def episode_steps(env: Any) -> int:
    """Steps of one full-length episode of ``env`` (its time limit)."""
    cfg = env.cfg
    return int(cfg.episode_steps if hasattr(cfg, "episode_steps") else cfg.max_steps)


def positions_trace(env_name: str):
    """``trace(state) -> (W, K, 3)`` world positions to record: pursuit-evasion the four
    drones (e0, e1, p0, p1); landing the drone and the rover (x, y, 0)."""
    if env_name == "pursuit_evasion":
        return lambda state: dw.position(state.sim)
    if env_name == "rover_landing":

        def landing(state):
            pos = dw.position(state.sim)[:, 0]
            pad_z = jnp.full(pos.shape[:1] + (1,), 0.0, pos.dtype)
            return jnp.stack([pos, jnp.concatenate([state.rover.pos, pad_z], -1)], axis=1)

        return landing
    raise KeyError(f"no trajectory trace for env {env_name!r}")


def run_episodes(
    env: Any,
    env_name: str,
    controller: Controller,
    params: Any = None,
    seed: int = 0,
    trace: bool = False,
) -> EpisodeResults:
    """First episodes of all ``env.n_worlds`` worlds under ``controller``, as numpy arrays."""
    runner = episode_runner(
        env,
        controller,
        summary_for(env_name),
        episode_steps(env),
        trace=positions_trace(env_name) if trace else None,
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
    """The env's result table (pursuit counts or landing Table 5) of evaluated episodes."""
    if env_name == "pursuit_evasion":
        return pursuit_table(results.sums, results.finals)
    return landing_table(results.finals)


def evaluate_run(
    run: LoadedRun | Path,
    episodes: int = 100,
    level: int | None = None,
    seed: int = 0,
    randomize: bool = False,
    trace: bool = False,
    transfer: bool | TransferConfig = False,
) -> tuple[dict[str, Any], EpisodeResults]:
    """Evaluate a trained run with deterministic (mean) actions on ``episodes`` seeded
    episodes at ``level`` (default: the level its checkpoint reached); ``transfer``
    (landing only): True for the perturbed world of ``marlmpc.envs.landing.transfer``
    (``TransferConfig()``), or that world with other errors (a ``TransferConfig``).

    Returns:
        (report, results): a JSON-ready dict {run, env, level, episodes, seed, randomize,
        table} and the raw per-episode results.
    """
    if episodes < 1:
        raise ValueError(f"episodes must be positive, got {episodes}")
    if not isinstance(run, LoadedRun):
        run = load_run(Path(run))
    level = run.level if level is None else level
    env = eval_env(run.config, episodes, level, randomize)
    perturbed = None
    if transfer is not False:
        if run.config.env != "rover_landing":
            raise NoEvaluation(
                f"transfer trials are defined for rover_landing, not {run.config.env}"
            )
        world = TransferConfig() if transfer is True else transfer
        if not isinstance(world, TransferConfig):
            raise TypeError(f"transfer must be a bool or a TransferConfig, got {world!r}")
        env = TransferLanding(env, world)
        perturbed = dataclasses.asdict(env.transfer)
    results = run_episodes(
        env, run.config.env, learned_controller(env, run.learners), run.params, seed, trace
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
    return report, results
