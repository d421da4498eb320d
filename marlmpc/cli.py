"""The ``marlmpc`` command line: one tyro subcommand per task.

Every subcommand is a small typed function here whose body imports the heavy modules it
needs, so ``marlmpc --help`` and ``marlmpc --version`` stay fast. A subcommand is added to
``_commands()`` only once it works end to end.
"""

from __future__ import annotations

import contextlib
import importlib.abc
import io
import re
import sys
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any, Literal

import tyro.conf

from marlmpc import __version__

# Shipped policies, addressable by name where a run directory is expected (``export``).
_PRETRAINED = Path(__file__).resolve().parents[1] / "pretrained"

_DESCRIPTION = (
    "marlmpc: multi-agent reinforcement learning with differentiable MPC actors (MA-AC-MPC) in JAX."
)

# Third-party messages that say nothing to a marlmpc user, each matched exactly; every
# other line, warning and MuJoCo message still shows.
# mujoco.mjx.warp print()s these on import when the optional NVIDIA warp is not installed.
_WARP_IMPORT = re.compile(r"^Failed to import (warp|mujoco_warp): .*$")
# crazyflow attaches its drone model with an empty prefix: a MuJoCo warning (through its
# C handler: stderr and MUJOCO_LOG.TXT) and a Python UserWarning (from spec.to_xml).
_EMPTY_PREFIX = "Attaching a spec with an empty prefix"


def _commands() -> dict[str, Callable[..., object]]:
    """Subcommand name -> function; tyro turns each signature into its options."""
    return {
        "quickstart": quickstart,
        "train": _train_command(),
        "eval": evaluate,
        "sweep-mass": sweep_mass,
        "plot": plot,
        "trajectories": trajectories,
        "bench": bench,
        "render": render,
        "report": report,
        "export": export,
    }


def _task(fn: Callable[..., object], *args: object):
    """Run ``fn(*args)``; a missing run, checkpoint or result, an unusable checkpoint, or an
    env without evaluation exits with its one-line message."""
    from marlmpc.eval.outcomes import NoEvaluation

    try:
        return fn(*args)
    except (FileNotFoundError, NoEvaluation) as e:
        sys.exit(f"marlmpc: {e.args[0] if isinstance(e, NoEvaluation) else e}")
    except ValueError as e:
        from marlmpc.mappo.checkpoint import CheckpointError

        if not isinstance(e, CheckpointError):
            raise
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
        run: run directory (runs/<name>).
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
    from marlmpc.viz.tasks import run_eval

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
        runs: one run directory; with --compare, two (A and B).
        compare: draw Figure 4 (A, B, A - B) from the two runs' sweeps (computed if missing).
        episodes: episodes per grid cell.
        seed: seed of the spawns (the same in every cell).
        out: output folder (one run) or PNG path (--compare); default RUN/eval.
        cpu: CPU cores: 'all', 'auto' (one free core, so that two jobs use two cores) or a
            core index.
    """
    from marlmpc.viz.tasks import run_sweep, sweep_compare

    _pin(cpu)
    if compare:
        if len(runs) != 2:
            sys.exit(f"sweep-mass --compare needs two run directories, got {len(runs)}")
        print(f"wrote {_task(sweep_compare, runs[0], runs[1], out, episodes, seed)}")
        return
    if len(runs) != 1:
        sys.exit(f"sweep-mass takes one run directory (or --compare A B), got {len(runs)}")

    def progress(cell: int, cells: int, seconds: float) -> None:
        print(f"cell {cell}/{cells}  {seconds:.0f} s", flush=True)

    result, paths = _task(run_sweep, runs[0], episodes, seed, out, progress)
    print(f"{result['seconds']:.0f} s; wrote " + ", ".join(map(str, paths)))


def plot(runs: tyro.conf.Positional[tuple[Path, ...]], out: Path | None = None) -> None:
    """Training curves of runs on shared axes (paper Figures 3 and 7).

    Args:
        runs: run directories.
        out: output folder (default: the first run's eval/).
    """
    from marlmpc.viz.tasks import run_plots

    for path in _task(run_plots, list(runs), out):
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
        run: run directory.
        trials: episodes drawn (landing); pursuit-evasion draws the first.
        level: curriculum level (default: the checkpoint's).
        seed: seed of the spawns.
        out: PNG path (default RUN/eval/trajectories_<env>[_transfer].png).
        transfer: landing only: fly the trials in the transfer world (as ``eval --transfer``).
    """
    from marlmpc.viz.tasks import run_trajectories

    print(f"wrote {_task(run_trajectories, run, trials, level, seed, out, transfer)}")


def export(
    run: tyro.conf.Positional[Path],
    out: Path,
    force: bool = False,
    platforms: tuple[Literal["cpu", "cuda"], ...] = ("cpu",),
) -> None:
    """Export a run's deterministic policies for deployment: one serialized jax.export
    program per policy (batch 1, normalization and MPC inside) and model_card.json, loadable
    with marlmpc.deploy.runtime (JAX only).

    Args:
        run: run directory, or the name of a shipped policy (pretrained/<name>).
        out: artifact directory to write (must not exist, or be empty, without --force).
        force: overwrite ``out``.
        platforms: platforms the programs are compiled for.
    """
    from marlmpc.deploy.export import export_run

    path = run if run.exists() else _PRETRAINED / run
    if not path.exists():
        sys.exit(f"marlmpc: {run} is neither a run directory nor a shipped policy in {_PRETRAINED}")
    try:
        written = _task(export_run, path, out, force, tuple(platforms))
    except FileExistsError as e:
        sys.exit(f"marlmpc: {e}")
    print(f"wrote {written}")


def bench(
    benchmark: tyro.conf.Positional[Literal["inference", "mpc"]],
    runs: tyro.conf.Positional[tuple[Path, ...]] = (),
    repeats: int = 200,
    out: Path | None = None,
    quick: bool = False,
) -> None:
    """Benchmarks; "inference": the paper's Table 4 (net sizes, training, inference time).

    "mpc": MPC layer vs a 2x256 MLP (benchmarks/mpc.py of a source checkout).

    Args:
        benchmark: which benchmark to run.
        runs: run directories (inference).
        repeats: timed batch-1 actor calls per actor (inference) or timed calls (mpc).
        out: JSON path (default: the first run's eval/inference.json).
        quick: mpc only: skip batch 4096.
    """
    if benchmark == "mpc":
        _bench_mpc(quick, repeats)
    if benchmark == "inference":
        from marlmpc.viz.tasks import run_bench_inference

        if not runs:
            sys.exit("bench inference needs at least one run directory")
        _, table, path = _task(run_bench_inference, list(runs), repeats, out)
        print(table)
        print(f"\nwrote {path}")


def _bench_mpc(quick: bool, repeats: int) -> None:
    import runpy

    script = Path(__file__).resolve().parents[1] / "benchmarks" / "mpc.py"
    if not script.is_file():
        sys.exit(f"bench mpc needs a source checkout: {script} not found")
    runpy.run_path(str(script))["main"](quick=quick, repeats=min(repeats, 20))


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
        run: run directory.
        out: mp4 path; the still is written next to it as .png.
        level: curriculum level (default: the checkpoint's).
        seed: seed of the spawn.
        every: render every n-th 50 Hz step (2: 25 fps, real time).
        width: frame width in pixels.
        height: frame height in pixels.
        max_seconds: render only the first seconds of the episode.
    """
    from marlmpc.viz.tasks import run_render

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
        runs: run directories.
        out: output folder (report.md, report.html and the figures).
        episodes: evaluation episodes per run.
        seed: seed of the evaluation.
        repeats: timed calls per actor for the inference table.
    """
    from marlmpc.viz.tasks import run_report

    md, page = _task(run_report, list(runs), out, episodes, seed, repeats)
    print(f"wrote {md} and {page}")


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
    from marlmpc.mappo.commands import quickstart_command

    sys.exit(quickstart_command(runs, minutes, _placement(cpu), devices))


def _train_command() -> Callable[..., None]:
    """``train``, whose first argument picks a preset from configs/ (one subcommand each)."""
    from typing import Annotated

    from marlmpc.mappo.config import TrainConfig
    from marlmpc.mappo.presets import load_preset, preset_names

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
        """Train MAPPO: marlmpc train PRESET [--field value ...] | marlmpc train --resume RUN.

        Writes runs/<name>/: config.yaml, metrics.csv, tb/ and checkpoints (the newest and
        the previous one). Ctrl-C or SIGTERM finishes the iteration, checkpoints and exits
        with 130 or 143 (a second signal abandons the iteration); a NaN loss stops the run
        and keeps the last good checkpoint.

        Args:
            config: the preset (configs/<PRESET>.yaml); its fields follow as --ppo.lr etc.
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
        from marlmpc.mappo.commands import train_command

        sys.exit(train_command(config, resume, force, runs, _placement(cpu), devices))

    train.__annotations__ = {
        **train.__annotations__,
        "config": Annotated[presets, tyro.conf.arg(name="")],
    }
    return train


class _QuietImport(importlib.abc.MetaPathFinder):
    """Imports ``mujoco.mjx.warp`` without its warp messages and gives ``mujoco``, once
    imported, a warning handler without the empty-prefix message (see ``_EMPTY_PREFIX``).
    Heavy modules load lazily inside commands, so the filter must wait for their import."""

    def find_spec(self, name: str, path: Any, target: Any = None) -> Any:
        if name not in ("mujoco", "mujoco.mjx.warp"):
            return None
        for finder in sys.meta_path:
            find = None if finder is self else getattr(finder, "find_spec", None)
            spec = None if find is None else find(name, path, target)
            if spec is not None and spec.loader is not None:
                spec.loader = _QuietLoader(spec.loader)
                return spec
        return None


class _QuietLoader(importlib.abc.Loader):
    """A module loader whose ``exec_module`` drops ``_WARP_IMPORT`` lines from stdout."""

    def __init__(self, loader: Any):
        self.loader = loader

    def __getattr__(self, name: str) -> Any:  # resource readers etc. of the real loader
        return getattr(self.loader, name)

    def create_module(self, spec: Any) -> Any:
        return self.loader.create_module(spec)

    def exec_module(self, module: Any) -> None:
        out = io.StringIO()
        try:
            with contextlib.redirect_stdout(out):
                self.loader.exec_module(module)
        finally:
            kept = [ln for ln in out.getvalue().splitlines() if not _WARP_IMPORT.match(ln)]
            if kept:
                print("\n".join(kept))
        if module.__name__ == "mujoco":
            _filter_mujoco_warnings(module)


def _filter_mujoco_warnings(mujoco: Any) -> None:
    """MuJoCo warnings go to stderr as ``MuJoCo warning: ...``, the empty-prefix one not."""

    def warning(message: str) -> None:
        if not message.startswith(_EMPTY_PREFIX):
            print(f"MuJoCo warning: {message}", file=sys.stderr)

    mujoco.set_mju_user_warning(warning)


def _quiet_third_party() -> None:
    """Filter the third-party messages above for the rest of the process (idempotent)."""
    warnings.filterwarnings("ignore", message=re.escape(_EMPTY_PREFIX), category=UserWarning)
    if not any(isinstance(f, _QuietImport) for f in sys.meta_path):
        sys.meta_path.insert(0, _QuietImport())
        if "mujoco" in sys.modules:
            _filter_mujoco_warnings(sys.modules["mujoco"])
    if not getattr(warnings.showwarning, "_marlmpc", False):
        warnings.showwarning = _show_warning


_python_show_warning = warnings.showwarning


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """Checkpoint fallbacks as one ``marlmpc: warning:`` line; other warnings as Python's."""
    module = sys.modules.get("marlmpc.mappo.checkpoint")
    if module is not None and issubclass(category, module.CheckpointFallback):
        print(f"marlmpc: warning: {message}", file=sys.stderr if file is None else file)
        return
    _python_show_warning(message, category, filename, lineno, file, line)


_show_warning._marlmpc = True  # type: ignore[attr-defined]


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``marlmpc`` console script."""
    args = list(sys.argv[1:] if argv is None else argv)
    if args[:1] in (["--version"], ["-V"]):
        print(f"marlmpc {__version__}")
        return
    _quiet_third_party()
    # One JAX CPU device per core, before anything computes: training splits its worlds
    # over them (marlmpc.mappo.sharding); every other command runs on the first.
    from marlmpc.mappo.sharding import cpu_devices_flag

    cpu_devices_flag()
    commands = _commands()
    if not commands or not args or args[:1] in (["-h"], ["--help"]):
        _print_help(commands)
        if args and args[0] not in ("-h", "--help"):
            sys.exit(f"marlmpc: unknown command {args[0]!r}")
        return
    if args[0] == "train" and not _names_preset_or_resume(args[1:]):
        from marlmpc.mappo.presets import preset_names

        sys.exit("marlmpc train: name a preset (" + ", ".join(preset_names()) + ") or --resume")
    import tyro

    tyro.extras.subcommand_cli_from_dict(commands, args=args, description=_DESCRIPTION)


def _names_preset_or_resume(args: list[str]) -> bool:
    """Whether ``marlmpc train ARGS`` picks a preset, resumes a run or asks for help."""
    from marlmpc.mappo.presets import preset_names

    names = set(preset_names())
    return any(a in names or a in ("-h", "--help") or a.startswith("--resume") for a in args)


def _print_help(commands: dict[str, Callable[..., object]]) -> None:
    lines = [f"usage: marlmpc [-h] [--version] {{{','.join(commands)}}} ...", "", _DESCRIPTION]
    lines += ["", "options:", "  -h, --help     show this message and exit"]
    lines += ["  --version, -V  print the version and exit"]
    if commands:
        lines += ["", "commands:"]
        for name, fn in commands.items():
            summary = (fn.__doc__ or "").strip().splitlines()[0] if fn.__doc__ else ""
            lines.append(f"  {name:<14} {summary}")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
