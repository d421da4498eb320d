"""Rebuilding a trained run from its directory: config, environment, actors and parameters.

Uses the run layout of ``marlmpc.mappo.run`` (``config.yaml``, ``metrics.csv``,
``checkpoint.npz`` + ``checkpoint.json``, ``checkpoint.prev.npz`` + ``.json``) and its
loading functions: an unusable newest checkpoint falls back to the previous one (with a
``CheckpointFallback`` warning naming both files).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from marlmpc.mappo import checkpoint
from marlmpc.mappo.config import TrainConfig
from marlmpc.mappo.learners import Learners
from marlmpc.mappo.run import CONFIG, load_run_config, make_env
from marlmpc.resources import is_shipped


@dataclass(frozen=True)
class LoadedRun:
    """A trained run, ready to act.

    Attributes:
        run_dir: the run directory.
        config: its resolved TrainConfig.
        learners: actors and critics (settings) built from the config.
        params: {group: {"actor": ..., "critic": ...}} from the checkpoint.
        level: curriculum level (1-based) reached when the checkpoint was written.
        meta: the checkpoint's JSON side file (iteration, world_steps, ...).
    """

    run_dir: Path
    config: TrainConfig
    learners: Learners
    params: dict
    level: int
    meta: dict[str, Any]

    @property
    def name(self) -> str:
        """What tables call the run: a shipped policy by its shipped name (its folder, the
        name users pass; its config keeps the name it trained under), another run by its
        config's name, else its folder's."""
        if is_shipped(self.run_dir):
            return self.run_dir.name
        return self.config.name or self.run_dir.name


def require_checkpoint(run_dir: Path) -> Path:
    """The checkpoint file of ``run_dir`` (the newest, or the previous one if only it is
    there); raises FileNotFoundError naming what is missing. Does not read the file."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise FileNotFoundError(f"run directory {run_dir} does not exist")
    if not (run_dir / CONFIG).exists():
        raise FileNotFoundError(f"{run_dir} is not a run directory: it has no {CONFIG}")
    path = run_dir / checkpoint.CHECKPOINT
    if not checkpoint.exists(run_dir):
        raise FileNotFoundError(
            f"run directory {run_dir} has no checkpoint ({path} is missing): train it"
            " (marlmpc train) or let it reach its first checkpoint"
        )
    return path if path.exists() else run_dir / checkpoint.PREVIOUS


def load_run(run_dir: Path) -> LoadedRun:
    """Config, learners and trained parameters of ``run_dir``.

    The checkpoint is read and verified before the environment is built, so a broken one
    fails in a second, not after the build.

    Raises:
        FileNotFoundError: no such directory, no config.yaml, or no checkpoint (the message
            names the path).
        checkpoint.CheckpointError: neither checkpoint file is intact, or the checkpoint
            does not fit the run's config (``CheckpointMismatch``); the message names it.
    """
    from marlmpc.mappo.trainer import MAPPO

    run_dir = Path(run_dir)
    require_checkpoint(run_dir)
    config = load_run_config(run_dir)
    saved = checkpoint.read(run_dir)
    # The template state must have the training shapes (worlds, warm starts) to restore.
    algo = MAPPO(make_env(config), config)
    state = checkpoint.restore(saved, algo.template())
    return LoadedRun(
        run_dir=run_dir,
        config=config,
        learners=algo.learners,
        params=state.params,
        level=int(state.curriculum.level),
        meta=saved.meta,
    )


def eval_env(config: TrainConfig, n_worlds: int, level: int, randomize: bool = False, **extra):
    """The run's environment rebuilt for evaluation: ``n_worlds`` worlds at ``level``,
    randomization on or off, further config overrides in ``extra``."""
    from marlmpc.envs import make

    # Evaluation picks its own world (nominal, or the transfer trials' wrapper), not the
    # perturbed one a robust run trained in.
    env_kwargs = {k: v for k, v in config.env_kwargs.items() if k != "transfer"}
    kwargs = {**env_kwargs, "n_worlds": n_worlds, "level": level, "randomize": randomize}
    return make(config.env, **{**kwargs, **extra})
