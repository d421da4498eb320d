"""Training runs on disk: ``runs/<name>/`` with the resolved config, metrics and checkpoints.

This is the edge around the pure MAPPO core: it writes ``config.yaml``, appends one row
per iteration to ``metrics.csv`` and TensorBoard (``tb/``), saves checkpoints (the newest
and the previous one, see ``marlmpc.mappo.checkpoint``), resumes, stops on NaN losses
(keeping the last good checkpoint) and stops cleanly on SIGINT (Ctrl-C) and SIGTERM (kill,
``timeout``, the end of a session): the current iteration finishes, is logged and
checkpointed, then :class:`Stopped` is raised; a second signal abandons the iteration at
once, still checkpointing the last completed one.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import math
import shutil
import signal
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import yaml

from marlmpc.envs.base import with_worlds
from marlmpc.hostcpu import Placement
from marlmpc.mappo import checkpoint
from marlmpc.mappo.config import TrainConfig, override, to_dict
from marlmpc.mappo.trainer import MAPPO, TrainState
from marlmpc.resources import resolve_run

CONFIG = "config.yaml"
METRICS = "metrics.csv"
# Metrics that must be finite; NaN in any of them stops the run.
_GUARDED = ("loss", "policy_loss", "value_loss", "entropy")


# Signals that stop a run cleanly (checkpointing it); exit status 128 + signal number.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class TrainingDiverged(RuntimeError):
    """A loss became NaN or infinite; the last good state was checkpointed."""


class Stopped(KeyboardInterrupt):
    """A stop signal ended the run; the last completed iteration was checkpointed.

    A KeyboardInterrupt, so code that stops on Ctrl-C stops on SIGTERM too.

    Attributes:
        signum: the signal's number (SIGINT or SIGTERM).
        exit_code: the conventional exit status 128 + signum (130 SIGINT, 143 SIGTERM).
    """

    def __init__(self, signum: int):
        super().__init__(f"stopped by {signal.Signals(signum).name}")
        self.signum = int(signum)
        self.exit_code = 128 + self.signum


@contextlib.contextmanager
def stop_requests() -> Iterator[list[int]]:
    """While open, SIGINT and SIGTERM ask to stop: the first appends its number to the
    yielded list (the caller stops at its next safe point), a second raises
    :class:`Stopped` wherever the program is. The previous handlers come back on exit.

    Python runs signal handlers between bytecodes of the main thread, so a signal that
    arrives during a jitted call is seen when the call returns. Outside the main thread
    signals cannot be caught: the list stays empty. A signal ignored when the block opens
    (SIGINT of a background job) stays ignored.
    """
    requested: list[int] = []
    if threading.current_thread() is not threading.main_thread():
        yield requested
        return

    def handler(signum: int, frame: object) -> None:
        if requested:
            raise Stopped(signum)
        requested.append(signum)

    previous = {
        s: signal.signal(s, handler) for s in STOP_SIGNALS if signal.getsignal(s) != signal.SIG_IGN
    }
    try:
        yield requested
    finally:
        for s, h in previous.items():
            signal.signal(s, signal.SIG_DFL if h is None else h)


@dataclass
class RunResult:
    """What a finished (or stopped) run returns.

    Attributes:
        algo: the MAPPO instance (env, learners).
        state: the last good TrainState.
        metrics: the last iteration's metrics row.
        stopped: "done", "time_limit", "reached level K" or "reached N world-steps" (a stop
            signal raises Stopped instead).
    """

    algo: MAPPO
    state: TrainState
    metrics: dict[str, float]
    stopped: str


def make_env(config: TrainConfig):
    """The run's environment, from the registry."""
    from marlmpc.envs import make

    return make(config.env, n_worlds=config.ppo.n_worlds, **config.env_kwargs)


def prepare_run_dir(config: TrainConfig, root: Path = Path("runs"), force: bool = False) -> Path:
    """Create ``root/<name>/`` and write the resolved config; never overwrites without force."""
    run_dir = Path(root) / config.name
    if run_dir.exists() and any(run_dir.iterdir()):
        if not force:
            raise FileExistsError(
                f"run directory {run_dir} already exists; pass --force to overwrite it"
                f" or --resume {run_dir} to continue it"
            )
        shutil.rmtree(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    text = yaml.safe_dump(to_dict(config), sort_keys=False)
    (run_dir / CONFIG).write_text(f"# resolved config of run {config.name!r}\n{text}")
    return run_dir


def load_run_config(run_dir: Path) -> TrainConfig:
    """The resolved config saved in ``run_dir``."""
    path = Path(run_dir) / CONFIG
    if not path.exists():
        raise FileNotFoundError(f"{run_dir} is not a run directory: no {CONFIG}")
    data = yaml.safe_load(path.read_text())
    if isinstance(data, dict) and data.get("env") in RENAMED_ENVS:
        data = {**data, "env": RENAMED_ENVS[data["env"]]}
    return override(TrainConfig(), data, where=str(path))


RENAMED_ENVS = {"rover_landing": "landing"}
"""Earlier names of registered envs, as run directories written before a rename record
them: such a run still resumes and evaluates."""


class MetricsLog:
    """metrics.csv plus TensorBoard scalars, one row per iteration."""

    def __init__(self, run_dir: Path, keep_until: int | None = None):
        self.path = Path(run_dir) / METRICS
        self.fields: list[str] | None = None
        if keep_until is not None and self.path.exists():
            # Resuming: drop rows logged after the checkpoint; they will be recomputed.
            with self.path.open() as f:
                rows = list(csv.DictReader(f))
            keep = [r for r in rows if int(r["iteration"]) <= keep_until]
            self.fields = list(rows[0]) if rows else None
            with self.path.open("w", newline="") as f:
                if self.fields:
                    writer = csv.DictWriter(f, self.fields)
                    writer.writeheader()
                    writer.writerows(keep)
        elif self.path.exists():
            self.path.unlink()
        from tensorboardX import SummaryWriter

        self.tb = SummaryWriter(str(Path(run_dir) / "tb"))

    def write(self, row: dict[str, float]) -> None:
        new = self.fields is None
        if new:
            self.fields = list(row)
        with self.path.open("a", newline="") as f:
            writer = csv.DictWriter(f, self.fields, extrasaction="ignore")
            if new:
                writer.writeheader()
            writer.writerow(row)
        step = int(row["world_steps"])
        for k, v in row.items():
            if k not in ("iteration", "world_steps"):
                self.tb.add_scalar(k, v, step)

    def close(self) -> None:
        self.tb.close()


def read_metrics(run_dir: Path) -> list[dict[str, float]]:
    """Rows of ``run_dir/metrics.csv`` as floats."""
    with (Path(run_dir) / METRICS).open() as f:
        return [{k: float(v) for k, v in r.items()} for r in csv.DictReader(f)]


def _core(config: TrainConfig) -> TrainConfig:
    """The config with the fields that do not change the compiled iteration reset."""
    return dataclasses.replace(
        config,
        name="",
        seed=0,
        checkpoint_every=1,
        max_minutes=None,
        stop_level=None,
        stop_world_steps=None,
    )


def _goal_reached(config: TrainConfig, state: TrainState) -> str | None:
    """Why the run stops before its next iteration (``stop_level``, ``stop_world_steps``)."""
    level = int(state.curriculum.level)
    if config.stop_level is not None and level >= config.stop_level:
        return f"reached level {level}"
    steps = int(state.iteration) * config.world_steps_per_iteration
    if config.stop_world_steps is not None and steps >= config.stop_world_steps:
        return f"reached {steps} world-steps"
    return None


def start_from(state: TrainState, source: Path, env: Any = None) -> TrainState:
    """``state`` with the parameters and value statistics of the run in ``source``.

    ``env``: an environment of the source run's kind when its config names none in the
    registry (the tests' toy env); None builds the source run's own.

    Raises:
        FileNotFoundError: ``source`` is not a run directory.
        checkpoint.CheckpointError: it has no usable checkpoint.
        ValueError: its actors or critics have other shapes than this run's.
    """
    source = Path(source)
    # A preset's ``pretrained/<name>`` (or a bare shipped name) also works outside the
    # checkout, with the installed package's copy.
    parts = source.parts[1:] if source.parts[:1] == ("pretrained",) else source.parts
    if not source.exists() and not source.is_absolute() and len(parts) == 1:
        source = resolve_run(parts[0])
    src_config = load_run_config(source)
    saved = checkpoint.read(source)
    src_env = make_env(src_config) if env is None else with_worlds(env, src_config.ppo.n_worlds)
    template = MAPPO(src_env, src_config).template()
    src = checkpoint.restore(saved, template)
    src = src.replace(params=_with_history_inputs(src.params, state.params, src_config))
    shapes = lambda t: jax.tree.map(lambda x: (x.shape, x.dtype), t)  # noqa: E731
    for part in ("params", "value_stats"):
        mine, theirs = getattr(state, part), getattr(src, part)
        if jax.tree.structure(mine) != jax.tree.structure(theirs) or shapes(mine) != shapes(theirs):
            raise ValueError(
                f"init_from {source}: its {part} do not fit this run's (another env, actor"
                " or network size)"
            )
    return state.replace(params=src.params, value_stats=src.value_stats)


def _with_history_inputs(theirs: dict, mine: dict, src_config: TrainConfig) -> dict:
    """``theirs`` (a source run's parameters) with zero input weights for the commands of
    an MLP action history that this run's actors see and the source's did not
    (``actor.mlp_action_history`` larger here): the widened network computes the source's
    function until training moves those weights. The source's history inputs, the most
    recent commands, keep theirs. Anything else is left for the shape check to name."""
    out = dict(theirs)
    for name, group in theirs.items():
        net = group.get("actor", {}).get("net") if isinstance(group, dict) else None
        target = mine.get(name, {}).get("actor", {}).get("net")
        if src_config.actor.kind != "mlp" or net is None or target is None:
            continue
        w, want = net["layers"][0]["w"], target["layers"][0]["w"]
        extra = want.shape[0] - w.shape[0]
        if extra <= 0 or w.shape[1:] != want.shape[1:]:
            continue
        act_dim = net["layers"][-1]["w"].shape[-1]
        obs_dim = w.shape[0] - src_config.actor.mlp_action_history * act_dim
        zeros = jnp.zeros((extra, *w.shape[1:]), w.dtype)
        wide = jnp.concatenate([w[:obs_dim], zeros, w[obs_dim:]], axis=0)
        layers = ({**net["layers"][0], "w": wide}, *net["layers"][1:])
        out[name] = {**group, "actor": {**group["actor"], "net": {**net, "layers": layers}}}
    return out


def carry_over(
    source: Path, config: TrainConfig, out: Path, force: bool = False, env: Any = None
) -> Path:
    """Write the run directory ``out`` of ``config`` with ``source``'s trained state.

    For actor settings that change only what the actors carry between steps (thrust
    adaptation, ``actor.mpc_thrust_adaptation_s``), which a checkpoint of the source's
    config does not fit: parameters, optimizer state, value statistics, curriculum, key
    and iteration are the source's, the episodes fresh. The checkpoint keeps the source's
    meta (world-steps, when it was saved) and names ``source``; ``metrics.csv`` is the
    source's; ``config.yaml`` is ``config`` resolved. ``env``: as ``start_from``'s.

    Raises:
        FileExistsError: ``out`` exists and is not empty (without ``force``).
        FileNotFoundError, checkpoint.CheckpointError: as ``start_from`` for ``source``.
        ValueError: the trained state does not fit ``config`` (another env, actor size or
            optimizer).
    """
    source, out = Path(source), Path(out)
    if out.exists() and any(out.iterdir()) and not force:
        raise FileExistsError(f"{out} already exists; pass force=True to overwrite it")
    src_config = load_run_config(source)
    saved = checkpoint.read(source)
    src_env = make_env(src_config) if env is None else with_worlds(env, src_config.ppo.n_worlds)
    src = checkpoint.restore(saved, MAPPO(src_env, src_config).template())
    new_env = make_env(config) if env is None else with_worlds(env, config.ppo.n_worlds)
    fresh = MAPPO(new_env, config).init(jax.random.key(config.seed))
    shapes = lambda t: jax.tree.map(lambda x: (x.shape, x.dtype), t)  # noqa: E731
    kept = ("params", "opt_state", "value_stats", "curriculum", "iteration")
    for part in kept:
        mine, theirs = getattr(fresh, part), getattr(src, part)
        if jax.tree.structure(mine) != jax.tree.structure(theirs) or shapes(mine) != shapes(theirs):
            raise ValueError(f"{source}: its {part} do not fit the config's")
    state = fresh.replace(**{part: getattr(src, part) for part in kept}, key=src.key)
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    text = yaml.safe_dump(to_dict(config), sort_keys=False)
    header = f"# resolved config of run {config.name!r}, carried over from {source}\n"
    (out / CONFIG).write_text(header + text)
    if (source / METRICS).exists():
        shutil.copyfile(source / METRICS, out / METRICS)
    meta = {k: v for k, v in saved.meta.items() if k not in ("n_leaves", "signature")}
    checkpoint.save(out, state, {**meta, "carried_over_from": str(source)})
    return out


def _save(run_dir: Path, algo: MAPPO, state: TrainState) -> None:
    it = int(state.iteration)
    meta = {
        "iteration": it,
        "world_steps": it * algo.config.world_steps_per_iteration,
        "level": int(state.curriculum.level),
        "name": algo.config.name,
        "saved_at": time.strftime("%Y-%m-%dT%H:%M:%S"),
    }
    checkpoint.save(run_dir, state, meta)


def run_training(
    config: TrainConfig,
    run_dir: Path,
    resume: bool = False,
    env: Any = None,
    algo: MAPPO | None = None,
    progress_fn: Callable[[int, dict[str, float]], None] | None = None,
    max_iterations: int | None = None,
    placement: Placement | None = None,
    devices: Sequence[jax.Device] | None = None,
) -> RunResult:
    """Train (or continue) the run in ``run_dir`` (made by ``prepare_run_dir``).

    Args:
        resume: continue from the run's checkpoint (the previous one if the newest is
            unusable, with a ``checkpoint.CheckpointFallback`` warning naming both).
        env: environment to use instead of ``make_env(config)`` (tests use toy envs).
        algo: an already compiled MAPPO to reuse; its config may differ from ``config``
            only in fields that do not enter the iteration (name, seed, bookkeeping).
        progress_fn: called as ``progress_fn(world_steps, row)`` after every iteration.
        max_iterations: stop after this many iterations in total (also checkpointing).
        placement: CPU cores of the rollout and update phases (``marlmpc.hostcpu``; None:
            as the process runs).
        devices: split the rollout's worlds over these devices (``marlmpc.mappo.
            sharding``; None or one: no split).

    Raises:
        TrainingDiverged: a loss became NaN; the last good state is in the checkpoint.
        Stopped: SIGINT or SIGTERM arrived (see the module docstring); the last completed
            iteration is in the checkpoint.
        KeyboardInterrupt: raised elsewhere (e.g. by ``progress_fn``); re-raised after
            checkpointing the last completed iteration.
        checkpoint.CheckpointError: resuming found no usable checkpoint, or one that does
            not fit the config (``CheckpointMismatch``).
    """
    run_dir = Path(run_dir)
    # Read (and verify) the checkpoint first: a broken one fails before the compilation.
    saved = checkpoint.read(run_dir) if resume else None
    if algo is None:
        algo = MAPPO(make_env(config) if env is None else env, config, placement, devices)
    elif _core(algo.config) != _core(config):
        raise ValueError("algo was built from a config that differs in training settings")
    saved_iteration = None  # iteration held by checkpoint.npz, so none is written twice
    if saved is None:
        state = algo.init(jax.random.key(config.seed))
        if config.init_from is not None:
            state = algo.place(start_from(state, Path(config.init_from), env))
    else:
        state = algo.place(checkpoint.restore(saved, algo.template()))
        if saved.path.name == checkpoint.CHECKPOINT:
            saved_iteration = int(state.iteration)

    def save(ts: TrainState) -> None:
        nonlocal saved_iteration
        if int(ts.iteration) != saved_iteration:
            _save(run_dir, algo, ts)
            saved_iteration = int(ts.iteration)

    log = MetricsLog(run_dir, keep_until=int(state.iteration) if resume else None)
    per_it = config.world_steps_per_iteration
    last = min(config.iterations, max_iterations or config.iterations)
    start, row, stopped = time.perf_counter(), {}, "done"
    with stop_requests() as stop:
        try:
            while int(state.iteration) < last:
                goal = _goal_reached(config, state)
                if goal:
                    stopped = goal
                    break
                tic = time.perf_counter()
                new_state, metrics = algo.iteration(state)
                metrics = {k: float(v) for k, v in jax.device_get(metrics).items()}
                seconds = time.perf_counter() - tic
                bad = [k for k in _GUARDED if k in metrics and not math.isfinite(metrics[k])]
                if bad:
                    save(state)
                    raise TrainingDiverged(
                        f"{', '.join(bad)} became NaN/inf in iteration"
                        f" {int(state.iteration) + 1}; stopped and kept the last good"
                        f" checkpoint (iteration {int(state.iteration)}) in {run_dir}"
                    )
                state = new_state
                it = int(state.iteration)
                row = {
                    "iteration": it,
                    "world_steps": it * per_it,
                    "iteration_s": seconds,
                    "world_steps_per_s": per_it / seconds,
                    **metrics,
                }
                log.write(row)
                if progress_fn is not None:
                    progress_fn(it * per_it, row)
                if it % config.checkpoint_every == 0:
                    save(state)
                if stop:
                    break
                minutes = (time.perf_counter() - start) / 60
                if config.max_minutes is not None and minutes >= config.max_minutes:
                    stopped = "time_limit"
                    break

            save(state)
        except KeyboardInterrupt:
            save(state)
            raise
        finally:
            log.close()
        if stop:
            raise Stopped(stop[0])
    return RunResult(algo, state, row, stopped)
