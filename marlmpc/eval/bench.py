"""The paper's Table 4 for trained runs: network sizes, training time and per-agent
inference time (batch 1, mean +- std over repeated calls) of every actor."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import jax
import numpy as np

from marlmpc.eval.runs import LoadedRun, eval_env, load_run
from marlmpc.mappo.run import METRICS, read_metrics


def net_size(hidden: tuple[int, ...]) -> str:
    """Table 4 notation: (256, 256) -> '256x2'; unequal widths are joined, '64-32'."""
    hidden = tuple(hidden)
    if len(set(hidden)) == 1:
        return f"{hidden[0]}x{len(hidden)}"
    return "-".join(str(h) for h in hidden)


def training_hours(run_dir: Path) -> float | None:
    """Wall time of the run's logged iterations in hours (sum of iteration_s), if logged."""
    if not (Path(run_dir) / METRICS).exists():
        return None
    rows = read_metrics(run_dir)
    return sum(r.get("iteration_s", 0.0) for r in rows) / 3600.0 if rows else None


def time_actor(actor: Any, params: Any, obs: jax.Array, x0: jax.Array, repeats: int) -> np.ndarray:
    """Seconds of ``repeats`` jitted batch-1 actor calls (after a compile and warm-up)."""
    call = jax.jit(lambda p, o, x, w: actor(p, o, x, w).mean)
    warm = actor.cold_start(1)
    for _ in range(3):
        call(params, obs, x0, warm).block_until_ready()
    times = np.empty(repeats)
    for i in range(repeats):
        tic = time.perf_counter()
        call(params, obs, x0, warm).block_until_ready()
        times[i] = time.perf_counter() - tic
    return times


def inference_table(run: LoadedRun | Path, repeats: int = 200, seed: int = 0) -> list[dict]:
    """One row per actor of the run: {run, group, kind, actor, critic, train_h, world_steps,
    inference_ms_mean, inference_ms_std, inference_ms_median, repeats}; inputs are a real
    first observation, the MPC starts cold (no warm start)."""
    if not isinstance(run, LoadedRun):
        run = load_run(Path(run))
    env = eval_env(run.config, 1, 1)
    obs, state = env.reset(jax.random.key(seed))
    x0 = env.mpc_state(state)
    hours = training_hours(run.run_dir)
    rows = []
    for name, group in zip(run.learners.names, run.learners.groups, strict=True):
        agent = group[0]
        actor = run.learners.actors[name]
        secs = time_actor(actor, run.params[name]["actor"], obs[agent], x0[agent], repeats)
        rows.append(
            {
                "run": run.name,
                "group": name,
                "kind": run.config.actor.kind,
                "actor": net_size(run.config.actor.hidden),
                "critic": net_size(run.config.critic.hidden),
                "train_h": hours,
                "world_steps": run.meta.get("world_steps"),
                "inference_ms_mean": float(secs.mean() * 1e3),
                "inference_ms_std": float(secs.std() * 1e3),
                "inference_ms_median": float(np.median(secs) * 1e3),
                "repeats": repeats,
            }
        )
    return rows


def format_inference_table(rows: list[dict]) -> str:
    """Table 4 as Markdown."""
    lines = [
        "| Run | Actor group | Method | Net Size (A / C) | Train Time | Inference Time |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        hours = "n/a" if r["train_h"] is None else f"{r['train_h']:.2f} h"
        lines.append(
            f"| {r['run']} | {r['group']} | {r['kind'].upper()} | [{r['actor']} / {r['critic']}]"
            f" | {hours} | {r['inference_ms_mean']:.3f} ± {r['inference_ms_std']:.3f} ms |"
        )
    return "\n".join(lines)
