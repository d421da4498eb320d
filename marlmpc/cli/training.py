"""What ``marlmpc train`` and ``marlmpc quickstart`` do, behind the thin CLI functions.

The training console (a rich progress bar and its warnings) and the console messages live
here, at the edge; the training itself is ``marlmpc.mappo.run.run_training``, the
quickstart's figure ``marlmpc.viz.curves.training_curve_figure``.
"""

from __future__ import annotations

import json
import signal
import sys
import time
from pathlib import Path

from marlmpc.hostcpu import Placement
from marlmpc.mappo.config import TrainConfig

# The quickstart: preset ``landing_mpc_prior`` (MPC actors whose untrained drone actor
# already lands; see the preset) on the landing task's first level, sized for a 2-core CPU.
QUICKSTART_PRESET = "landing_mpc_prior"
QUICKSTART = {
    "name": "quickstart",
    "curriculum": False,
    "max_minutes": 6.0,
    "ppo": {"n_worlds": 64, "rollout_length": 64, "minibatches": 2, "lr": 5e-4},
    "actor": {"mpc_iterations": 12},
}


# Linearized MPC update (ppo.mpc_update: linearized): the run warns once when the RMS error
# of its first-order mean after the update, in policy standard deviations, stays above
# LIN_ERR_WARN for LIN_ERR_STREAK iterations in a row. Measured over 3 seeds of each update:
# pursuit-evasion stays below 0.01; the landing quickstart settings exceed 1 in single
# iterations (at most 3 in a row, 2.4 in every first iteration) with learning curves inside
# the re-solving update's seed spread, so spikes alone say nothing; a lasting error of a
# whole std means the PPO ratios no longer describe the policy.
LIN_ERR_WARN = 1.0
LIN_ERR_STREAK = 5


class ProgressBar:
    """Training progress fed by ``progress_fn``: steps, world-steps/s, success rate, level.

    On a terminal a rich progress bar; sent to a file (or a pipe), one plain line when the
    first iteration is done and then one every ``every_s`` seconds and at the end, so a log
    holds whole lines. It prints a warning line when the linearized update's error stays
    above ``LIN_ERR_WARN``, with ``hint`` (what to change, in the command's own terms) if
    given.
    """

    def __init__(
        self,
        config: TrainConfig,
        start_step: int = 0,
        hint: str | None = "consider --ppo.mpc-update resolve",
        every_s: float = 60.0,
        terminal: bool | None = None,
        time_limited: bool = False,
    ):
        self.name, self.hint, self.every_s = config.name, hint, every_s
        # A run that stops by its clock has no known end: no total is shown.
        self.total = None if time_limited else config.iterations * config.world_steps_per_iteration
        self.terminal = sys.stdout.isatty() if terminal is None else terminal
        self.warned, self.streak, self.last = False, 0, None
        self.progress = None
        if self.terminal:
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeElapsedColumn,
            )

            self.progress = Progress(
                TextColumn("[bold]{task.description}"),
                BarColumn(),
                MofNCompleteColumn(),
                TimeElapsedColumn(),
                TextColumn("{task.fields[stats]}"),
            )
            self.task = self.progress.add_task(
                config.name, total=self.total, completed=start_step, stats="compiling..."
            )
        else:
            print(f"{config.name}: compiling, then training from {start_step:,} world-steps")
        self.printed_at, self.row = None, None

    def __enter__(self) -> ProgressBar:
        if self.progress is not None:
            self.progress.__enter__()
        return self

    def __exit__(self, *exc) -> None:
        if self.progress is not None:
            self.progress.__exit__(*exc)
        elif self.row is not None and self.printed_at != self.last:
            self._line(self.last, self.row)

    def _stats(self, row: dict[str, float]) -> str:
        return (
            f"{row['world_steps_per_s']:,.0f} steps/s  success {row['success_rate']:.2f}"
            f"  level {row['level']:.0f}  return {row['episode_return']:.1f}"
        )

    def _line(self, step: int, row: dict[str, float]) -> None:
        of = "" if self.total is None else f"/{self.total:,}"
        print(f"{self.name}: {step:,}{of} world-steps  {self._stats(row)}", flush=True)
        self.printed_at, self.clock = step, time.monotonic()

    def _say(self, text: str) -> None:
        if self.progress is not None:
            self.progress.console.print(text)
        else:
            print(text, flush=True)

    def __call__(self, step: int, row: dict[str, float]) -> None:
        self.last, self.row = step, row
        if self.progress is not None:
            self.progress.update(self.task, completed=step, stats=self._stats(row))
        elif self.printed_at is None or time.monotonic() - self.clock >= self.every_s:
            self._line(step, row)
        err = row.get("lin_err_rms", 0.0)
        self.streak = self.streak + 1 if err > LIN_ERR_WARN else 0
        if self.streak >= LIN_ERR_STREAK and not self.warned:
            self.warned = True
            advice = f": {self.hint}" if self.hint else ""
            self._say(
                f"warning: at {step:,} world-steps the linearized MPC update has been off by"
                f" more than {LIN_ERR_WARN:g} policy std (RMS, now {err:.2f}) for"
                f" {self.streak} iterations; its PPO ratios no longer describe the"
                f" policy{advice}"
            )


def train_command(
    config: TrainConfig,
    resume: Path | None,
    force: bool,
    runs: Path,
    placement: Placement | None = None,
    devices: int | str = 1,
) -> int:
    """Train ``config`` into ``runs/<name>`` or continue ``resume``; returns the exit code
    (0 done, 1 diverged or no usable checkpoint, 128 + signal number when stopped by one)."""
    if resume is None and not config.name:
        from marlmpc.mappo.presets import preset_names

        sys.exit("marlmpc train: name a preset (" + ", ".join(preset_names()) + ") or --resume")
    import warnings

    from marlmpc.mappo import checkpoint, run

    if resume is not None:
        run_dir = Path(resume)
        if not checkpoint.exists(run_dir):
            where = run_dir / checkpoint.CHECKPOINT
            sys.exit(f"marlmpc train: cannot resume {run_dir}: no checkpoint ({where} is missing)")
        try:
            config = run.load_run_config(run_dir)
            with warnings.catch_warnings():  # the run itself says so when it falls back
                warnings.simplefilter("ignore", checkpoint.CheckpointFallback)
                checkpoint.read(run_dir)  # a broken checkpoint fails before any compile
        except (FileNotFoundError, ValueError, TypeError, KeyError) as err:
            sys.exit(f"marlmpc train: cannot resume {run_dir}: {err.args[0] if err.args else err}")
        start = _checkpoint_step(run_dir / checkpoint.META)
        chosen = _devices(devices, config, placement)
    else:
        _exit_on_problems(config)
        chosen = _devices(devices, config, placement)  # before the run directory is made
        try:
            run_dir = run.prepare_run_dir(config, runs, force=force)
        except FileExistsError as err:
            sys.exit(f"marlmpc train: {err}")
        start = 0
    print(f"run directory: {run_dir}")
    try:
        with ProgressBar(config, start) as bar:
            result = run.run_training(
                config,
                run_dir,
                resume=resume is not None,
                progress_fn=bar,
                placement=placement,
                devices=chosen,
            )
    except (run.TrainingDiverged, checkpoint.CheckpointError) as err:
        print(f"marlmpc train: {err}", file=sys.stderr)
        return 1
    except KeyboardInterrupt as err:
        how = str(err) if isinstance(err, run.Stopped) else "interrupted"
        print(f"{how}: checkpoint saved in {run_dir}; continue with --resume {run_dir}")
        return getattr(err, "exit_code", 128 + signal.SIGINT)
    print(f"finished ({result.stopped}) after {int(result.state.iteration)} iterations: {run_dir}")
    return 0


def _exit_on_problems(config: TrainConfig) -> None:
    """Exit naming the first setting out of range as its option (``--ppo.n-worlds``)."""
    from marlmpc.mappo.config import problems

    found = problems(config)
    if found:
        path, what = found[0]
        sys.exit(f"marlmpc train: --{path.replace('_', '-')} {what}")


def _checkpoint_step(meta: Path) -> int:
    """World-steps of the checkpoint's JSON side file, 0 if unreadable (only the progress
    bar's start; resuming reads and verifies the checkpoint itself)."""
    try:
        return int(json.loads(meta.read_text())["world_steps"])
    except (OSError, ValueError, KeyError, TypeError):
        return 0


def _devices(count: int | str, config: TrainConfig, placement: Placement | None) -> list:
    """The devices the rollout's worlds split over (``sharding.choose_devices``); says so,
    and exits naming the problem on a bad ``count``."""
    from marlmpc.mappo.sharding import choose_devices

    try:
        one_core = placement is not None and placement.moves
        devices = choose_devices(count, config.ppo.n_worlds, one_core)
    except ValueError as err:
        sys.exit(f"marlmpc: --devices: {err}")
    if len(devices) > 1:
        print(f"rollout split by worlds over {len(devices)} {devices[0].platform} devices")
    return devices


def quickstart_command(
    runs: Path, minutes: float, placement: Placement | None = None, devices: int | str = 1
) -> int:
    """Train MPC actors on landing level 1 for ``minutes``, evaluate, plot, print paths."""
    import jax

    from marlmpc.mappo import run
    from marlmpc.mappo.evaluate import evaluate
    from marlmpc.mappo.presets import load_preset
    from marlmpc.mappo.run import read_metrics
    from marlmpc.mappo.trainer import MAPPO
    from marlmpc.viz.curves import training_curve_figure
    from marlmpc.viz.figures import save

    config = load_preset(QUICKSTART_PRESET, {**QUICKSTART, "max_minutes": minutes})
    chosen = _devices(devices, config, placement)
    run_dir = run.prepare_run_dir(config, runs, force=True)
    print(f"quickstart: MPC actors (drone + rover) on landing level 1 for {minutes:g} min")
    tic = time.perf_counter()
    algo = MAPPO(run.make_env(config), config, placement, chosen)
    # Every world finishes its first episode within the env's time limit (plus one chunk).
    episode_steps = algo.env.cfg.max_steps
    eval_key = jax.random.key(config.seed + 1)

    def evaluation(state) -> dict[str, float]:
        return evaluate(algo, state, eval_key, max_steps=episode_steps + 64)

    # The untrained actors on the same episodes: the figure's and the summary's baseline
    # (run_training starts from the same initial state, drawn from the same seed).
    before = evaluation(algo.init(jax.random.key(config.seed)))
    try:
        # The quickstart's settings were measured with the linearized update (its learning
        # as re-solving's), and it takes no --ppo options: a warning names no flag.
        with ProgressBar(config, hint=None, time_limited=True) as bar:
            result = run.run_training(
                config, run_dir, progress_fn=bar, placement=placement, algo=algo
            )
    except KeyboardInterrupt as err:
        how = str(err) if isinstance(err, run.Stopped) else "interrupted"
        print(f"{how}: the quickstart's checkpoint is in {run_dir}")
        return getattr(err, "exit_code", 128 + signal.SIGINT)
    print(f"trained {int(result.state.iteration)} iterations in {time.perf_counter() - tic:.0f} s")
    scores = {**evaluation(result.state), "untrained": before}
    (run_dir / "evaluation.json").write_text(json.dumps(scores, indent=2))
    curve = training_curve_figure(
        read_metrics(run_dir),
        run_dir.name,
        untrained_rate=before["success_rate"],
        final_rate=scores["success_rate"],
    )
    figure = save(curve, run_dir / "training_curve.png")
    first, last = training_success_rates(run_dir / run.METRICS)
    print(
        f"landing rate {scores['success_rate']:.1%} over {scores['episodes']:.0f} evaluation"
        f" episodes (deterministic actions; untrained {before['success_rate']:.1%}); while"
        f" training (sampled actions) {first:.1%} in the first and {last:.1%} in the last"
        f" {WINDOW} iterations"
    )
    print(f"metrics:        {run_dir / run.METRICS}  (TensorBoard: {run_dir / 'tb'})")
    print(f"training curve: {figure}")
    print(f"evaluation:     {run_dir / 'evaluation.json'}")
    print(f"checkpoint:     {run_dir / 'checkpoint.npz'}")
    return 0


WINDOW = 10


def training_success_rates(metrics_csv: Path, window: int = WINDOW) -> tuple[float, float]:
    """Success rate over the episodes completed in the first and in the last ``window``
    iterations of a run's metrics CSV (episodes pooled, not per-iteration rates averaged)."""
    import csv

    with open(metrics_csv, newline="") as f:
        rows = list(csv.DictReader(f))

    def pooled(part: list[dict]) -> float:
        episodes = sum(float(r["episodes"]) for r in part)
        landed = sum(float(r["success_rate"]) * float(r["episodes"]) for r in part)
        return landed / episodes if episodes else 0.0

    return pooled(rows[:window]), pooled(rows[-window:])
