"""The subcommands of ``marlmpc``: one small typed function each (tyro turns each signature
into its options), whose body imports the heavy modules it needs, so ``marlmpc --help``
stays fast. What a command does sits in ``marlmpc.cli.tasks`` (evaluations, figures,
reports) and ``marlmpc.cli.training`` (training, the quickstart); a function is listed in
``commands()`` only once it works end to end.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path
from typing import Literal

import tyro.conf

from marlmpc.cli.checks import at_least as _at_least
from marlmpc.cli.fly import fly


def commands() -> dict[str, Callable[..., object]]:
    """Subcommand name -> function, without ``train`` and ``bench``, which have subcommands
    of their own (``train_command``, ``bench_commands``)."""
    return {
        "quickstart": quickstart,
        "policies": policies,
        "eval": evaluate,
        "sweep-mass": sweep_mass,
        "plot": plot,
        "trajectories": trajectories,
        "render": render,
        "report": report,
        "export": export,
        "fly": fly,
    }


def bench_commands() -> dict[str, Callable[..., object]]:
    """``marlmpc bench <name>``: name -> function."""
    return {"inference": bench_inference}


def _task(fn: Callable[..., object], *args: object):
    """Run ``fn(*args)``; a missing run, checkpoint or result, an unusable checkpoint, an
    env without evaluation or a bad value (an out-of-range level, zero episodes, ...) exits
    with its one-line message."""
    from marlmpc.eval.outcomes import NoEvaluation

    try:
        return fn(*args)
    except (FileNotFoundError, FileExistsError, NoEvaluation) as e:
        sys.exit(f"marlmpc: {e.args[0] if isinstance(e, NoEvaluation) else e}")
    except ValueError as e:
        sys.exit(f"marlmpc: {e}")


def _pin(cpu: str) -> None:
    """Pin the process to one core for rollout-only work (``marlmpc.hostcpu``); a bad value
    exits naming it."""
    from marlmpc import hostcpu

    try:
        core = hostcpu.pin(cpu)
    except ValueError as e:
        sys.exit(f"marlmpc: --cpu: {e}")
    if core is not None:
        print(f"running on CPU core {core}")


def _placement(cpu: str):
    """The training phases' cores (``marlmpc.hostcpu.Placement``); a bad value exits."""
    from marlmpc import hostcpu

    try:
        placement = hostcpu.Placement.of(cpu)
    except ValueError as e:
        sys.exit(f"marlmpc: --cpu: {e}")
    if placement.moves:
        print(placement.describe())
    return placement


def evaluate(
    run: tyro.conf.Positional[Path],
    episodes: int = 100,
    level: int | None = None,
    seed: int = 0,
    randomize: bool = False,
    rows: int = 5,
    out: Path | None = None,
    cpu: str = "all",
    transfer: bool = False,
) -> None:
    """Evaluate a run with deterministic actions: win / landing rates, JSON and a table.

    Args:
        run: run directory (runs/<name>) or a shipped policy's name (e.g. landing_mpc).
        episodes: evaluation episodes (one per world, all in one batch).
        level: curriculum level (default: the level the checkpoint reached).
        seed: seed of the episodes' spawns.
        randomize: keep the level's mass/inertia/disturbance randomization on.
        rows: landing trials printed in the Table 5 block (all are in the JSON).
        out: JSON path (default RUN/eval/eval_level<K>_seed<S>[_transfer].json).
        cpu: CPU cores: 'all', 'auto' (one free core, so that two jobs use two cores) or a
            core index.
        transfer: landing only: the transfer trials' perturbed world (drone mass +-10 %,
            thrust +-5 %, 20 ms latency, motion-capture noise seen through the drone's
            state estimator, wheel-speed error +-5 %; marlmpc.envs.landing.transfer).
    """
    from marlmpc.cli.tasks import run_eval

    _at_least("eval", episodes=(episodes, 1), level=(level, 1), seed=(seed, 0), rows=(rows, 0))
    _pin(cpu)
    _, path, table = _task(run_eval, run, episodes, level, seed, randomize, out, rows, transfer)
    print(table)
    print(f"\nwrote {path}")


def sweep_mass(
    runs: tyro.conf.Positional[tuple[Path, ...]],
    compare: bool = False,
    episodes: int = 1000,
    seed: int = 0,
    out: Path | None = None,
    cpu: str = "all",
) -> None:
    """Mass-robustness sweep (11 x 11 evader masses, 30.6-50.6 g): CSV, JSON, heatmap.

    Args:
        runs: one run directory (or shipped policy); with --compare, two (A and B).
        compare: draw Figure 4 (A, B, A - B) from the two runs' sweeps (computed if missing).
        episodes: episodes per grid cell.
        seed: seed of the spawns (the same in every cell).
        out: output folder (one run) or PNG path (--compare); default RUN/eval.
        cpu: CPU cores: 'all', 'auto' (one free core, so that two jobs use two cores) or a
            core index.
    """
    from marlmpc.cli.tasks import run_sweep, sweep_compare

    _at_least("sweep-mass", episodes=(episodes, 1), seed=(seed, 0))
    _pin(cpu)
    if compare:
        if len(runs) != 2:
            sys.exit(f"sweep-mass --compare needs two run directories, got {len(runs)}")
        print(f"wrote {_task(sweep_compare, runs[0], runs[1], out, episodes, seed)}")
        return
    if len(runs) != 1:
        sys.exit(f"sweep-mass takes one run directory (or --compare A B), got {len(runs)}")

    def progress(cell: int, cells: int, seconds: float) -> None:
        # A terminal sees one line rewritten; a file gets only the summary line below.
        if sys.stdout.isatty():
            end = "\n" if cell == cells else ""
            print(f"\rcell {cell}/{cells}  {seconds:.0f} s", end=end, flush=True)

    result, paths = _task(run_sweep, runs[0], episodes, seed, out, progress)
    print(f"{result['seconds']:.0f} s; wrote " + ", ".join(map(str, paths)))


def plot(
    runs: tyro.conf.Positional[tuple[Path, ...]],
    out: Path | None = None,
    level: int | None = None,
    evals: tuple[Path, ...] = (),
) -> None:
    """Training curves of runs on shared axes (paper Figures 3 and 7).

    Args:
        runs: run directories or shipped policies' names.
        out: output folder (default: the first run's eval/).
        level: also draw level{L}.png: each run's curriculum-block win rates at this level
            against the world-steps it trained there.
        evals: ``marlmpc eval`` records (JSON) at that level, drawn on it as each run's
            deterministic win rates (matched to runs by name).
    """
    from marlmpc.cli.tasks import run_plots

    if not runs:
        sys.exit("marlmpc plot: name at least one run directory or shipped policy")
    _at_least("plot", level=(level, 1))
    for path in _task(run_plots, list(runs), out, level, tuple(evals)):
        print(f"wrote {path}")


def trajectories(
    run: tyro.conf.Positional[Path],
    trials: int = 5,
    level: int | None = None,
    seed: int = 0,
    out: Path | None = None,
    transfer: bool = False,
) -> None:
    """3D trajectory figure of evaluation episodes (paper Figures 5 and 9).

    Args:
        run: run directory or a shipped policy's name.
        trials: episodes drawn (landing); pursuit-evasion draws the first.
        level: curriculum level (default: the checkpoint's).
        seed: seed of the spawns.
        out: PNG path (default RUN/eval/trajectories_<env>[_transfer].png).
        transfer: landing only: fly the trials in the transfer world (as ``eval --transfer``).
    """
    from marlmpc.cli.tasks import run_trajectories

    _at_least("trajectories", trials=(trials, 1), level=(level, 1), seed=(seed, 0))
    print(f"wrote {_task(run_trajectories, run, trials, level, seed, out, transfer)}")


def export(
    run: tyro.conf.Positional[Path],
    out: Path,
    force: bool = False,
    platforms: tuple[Literal["cpu", "cuda"], ...] = ("cpu",),
) -> None:
    """Export a run's deterministic policies for deployment (jax.export + model card).

    One serialized jax.export program per policy (batch 1, normalization and MPC inside)
    and model_card.json, loadable with marlmpc.deploy.runtime (JAX only).

    Args:
        run: run directory, or the name of a shipped policy (pretrained/<name>).
        out: artifact directory to write (must not exist, or be empty, without --force).
        force: overwrite ``out``.
        platforms: platforms the programs are compiled for.
    """
    from marlmpc.deploy.export import export_run
    from marlmpc.resources import resolve_run

    written = _task(lambda: export_run(resolve_run(run), out, force, tuple(platforms)))
    print(f"wrote {written}")


def bench_inference(
    runs: tyro.conf.Positional[tuple[Path, ...]],
    repeats: int = 200,
    out: Path | None = None,
) -> None:
    """The paper's Table 4: network sizes, training time, per-agent batch-1 inference time.

    Args:
        runs: run directories or shipped policies' names.
        repeats: timed batch-1 actor calls per actor.
        out: JSON path (default: the first run's eval/inference.json).
    """
    from marlmpc.cli.tasks import run_bench_inference

    if not runs:
        sys.exit("marlmpc bench inference: name at least one run directory")
    if repeats < 1:
        sys.exit(f"marlmpc bench inference: --repeats must be positive, got {repeats}")
    _, table, path = _task(run_bench_inference, list(runs), repeats, out)
    print(table)
    print(f"\nwrote {path}")


def render(
    run: tyro.conf.Positional[Path],
    out: Path = Path("episode.mp4"),
    level: int | None = None,
    seed: int = 0,
    every: int = 2,
    width: int = 640,
    height: int = 360,
    max_seconds: float | None = None,
) -> None:
    """MuJoCo offscreen video of one evaluation episode (mp4) plus a still PNG.

    Uses MUJOCO_GL (default egl; osmesa needs libOSMesa).

    Args:
        run: run directory or a shipped policy's name.
        out: mp4 path; the still is written next to it as .png.
        level: curriculum level (default: the checkpoint's).
        seed: seed of the spawn.
        every: render every n-th 50 Hz step (2: 25 fps, real time).
        width: frame width in pixels.
        height: frame height in pixels.
        max_seconds: render only the first seconds of the episode.
    """
    import warnings

    from marlmpc.cli.tasks import run_render

    _at_least(
        "render", level=(level, 1), seed=(seed, 0), every=(every, 1), width=(width, 16),
        height=(height, 16),
    )  # fmt: skip
    if max_seconds is not None and max_seconds <= 0:
        sys.exit(f"marlmpc render: --max-seconds must be positive, got {max_seconds:g}")
    # The video encoder is a subprocess (imageio-ffmpeg) that execs at once: JAX's warning
    # that a fork of a multithreaded process may deadlock does not apply to it.
    warnings.filterwarnings("ignore", message=r"os\.fork\(\) was called", category=RuntimeWarning)
    video, still, frames = _task(
        run_render, run, out, level, seed, every, width, height, max_seconds
    )
    print(f"wrote {video} ({frames} frames) and {still}")


def report(
    runs: tyro.conf.Positional[tuple[Path, ...]],
    out: Path = Path("report"),
    episodes: int = 100,
    seed: int = 0,
    repeats: int = 100,
) -> None:
    """Markdown + HTML report of runs: curves, evaluation, trajectories, sweeps, Table 4.

    Args:
        runs: run directories or shipped policies' names.
        out: output folder (report.md, report.html and the figures).
        episodes: evaluation episodes per run.
        seed: seed of the evaluation.
        repeats: timed calls per actor for the inference table.
    """
    from marlmpc.cli.tasks import run_report

    if not runs:
        sys.exit("marlmpc report: name at least one run directory or shipped policy")
    _at_least("report", episodes=(episodes, 1), seed=(seed, 0), repeats=(repeats, 1))
    md, page = _task(run_report, list(runs), out, episodes, seed, repeats)
    print(f"wrote {md} and {page}")


def policies() -> None:
    """List the shipped policies: task, actors, level and quoted rates (load one by name)."""
    from marlmpc.api import list_policies

    rows = list_policies()
    words = {"landing_rate": "landed", "landing_rate_transfer": "transfer",
             "evader_win_rate": "evaders win"}  # fmt: skip
    quoted = [
        ", ".join(f"{words.get(k, k)} {v:.1%}" for k, v in r.get("quoted", {}).items())
        for r in rows
    ]
    width, wide = max(len(r["name"]) for r in rows), max(map(len, quoted))
    print(f"{'policy':<{width}}  {'task':<15}  level  {'quoted (deterministic)':<{wide}}  actors")
    for r, q in zip(rows, quoted, strict=True):
        print(
            f"{r['name']:<{width}}  {r.get('task', '?'):<15}  {r.get('level', '?'):>5}"
            f"  {q:<{wide}}  {r.get('actors', '')}"
        )
    print("\nmarlmpc eval NAME, marlmpc.load_policy(NAME); cards: docs/policies/NAME.md")


def quickstart(
    runs: Path = Path("runs"), minutes: float = 6.0, cpu: str = "all", devices: str = "auto"
) -> None:
    """Train MPC actors on the landing task's first level, evaluate, plot (<= 10 min on CPU).

    Writes runs/quickstart/ (replacing an earlier quickstart): metrics, TensorBoard,
    checkpoint, evaluation.json and training_curve.png, and prints where they are.

    Args:
        runs: parent folder of the run directory.
        minutes: training wall time (compilation included), before evaluation.
        cpu: CPU cores: 'all', 'auto' (one free core), 'phased' (rollouts on one free
            core, updates on every core) or a core index.
        devices: split the rollout's worlds over this many devices (one per CPU core);
            'auto': every device with --cpu all, else 1; 1: no split.
    """
    from marlmpc.cli.training import quickstart_command

    if not minutes > 0:
        sys.exit(f"marlmpc quickstart: --minutes must be positive, got {minutes:g}")
    sys.exit(quickstart_command(runs, minutes, _placement(cpu), devices))


def train_command(configs: dict | None = None, required: bool = True) -> Callable[..., None]:
    """``train``, whose first argument picks a preset (one subcommand each): the shipped
    presets, or ``configs`` {name: TrainConfig} (``--config FILE.yaml``: that file's).
    ``required``: the preset must be named (its help then claims no default preset); with
    ``--resume`` it is not, and the first one stands in, unused."""
    from typing import Annotated

    from marlmpc.mappo.config import TrainConfig
    from marlmpc.mappo.presets import load_preset, preset_names

    if configs is None:
        configs = {name: load_preset(name) for name in preset_names()}
    presets = tyro.extras.subcommand_type_from_defaults(configs, prefix_names=False)
    # The default must be one of the presets' own objects: tyro lays any other default over
    # the preset it picks (``train landing_mlp`` then trained TrainConfig's defaults).
    # ``main`` refuses a ``train`` without a preset or --resume, so it is never trained.
    first = next(iter(configs.values()))

    def train(
        config: TrainConfig = first,
        resume: tyro.conf.CascadeSubcommandArgs[Path | None] = None,
        force: tyro.conf.CascadeSubcommandArgs[bool] = False,
        runs: tyro.conf.CascadeSubcommandArgs[Path] = Path("runs"),
        cpu: tyro.conf.CascadeSubcommandArgs[str] = "all",
        devices: tyro.conf.CascadeSubcommandArgs[str] = "auto",
    ) -> None:
        """Train MAPPO: marlmpc train PRESET [--field value ...] | --config FILE | --resume RUN.

        Writes runs/<name>/: config.yaml, metrics.csv, tb/ and checkpoints (the newest and
        the previous one). Ctrl-C or SIGTERM finishes the iteration, checkpoints and exits
        with 130 or 143 (a second signal abandons the iteration); a NaN loss stops the run
        and keeps the last good checkpoint.

        Args:
            config: the preset (a shipped one, or ``--config FILE.yaml`` before the other
                options); its fields follow as --ppo.lr etc.
            resume: continue the run in this directory from its checkpoint (the previous
                one, saying so, if the newest is unusable).
            force: overwrite an existing run directory.
            runs: parent folder of run directories.
            cpu: CPU cores: 'all' (every core), 'auto' (one free core: start a second run
                to use another), 'phased' (rollouts on one free core, updates on every
                core) or a core index.
            devices: split the rollout's worlds over this many devices (one per CPU
                core); 'auto': every device dividing the worlds with --cpu all, else 1;
                1: no split.
        """
        from marlmpc.cli.training import train_command

        sys.exit(train_command(config, resume, force, runs, _placement(cpu), devices))

    train.__annotations__ = {
        **train.__annotations__,
        "config": Annotated[presets, tyro.conf.arg(name="")],
    }
    if required:
        train.__defaults__ = train.__defaults__[1:]
    return train
