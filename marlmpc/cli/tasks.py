"""What the evaluation and figure subcommands of ``marlmpc`` do, one function each.

A run is a run directory or a shipped policy's name (``marlmpc.resources.resolve_run``).
Outputs go to ``RUN/eval/`` (a shipped policy's to ``./eval/<name>/``) unless an output
path is given. Every function returns the paths it wrote, so the report (and the tests)
can use them.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from marlmpc.envs.registry import task
from marlmpc.resources import output_dir, resolve_run

if TYPE_CHECKING:
    from marlmpc.viz.figures import Figure


def eval_dir(run_dir: Path) -> Path:
    """Default output folder of a run's evaluation (``marlmpc.resources.output_dir``)."""
    return output_dir(run_dir)


def success_label(env_name: str) -> str:
    """What the task's success flag is called ("landing rate"); "success rate" for a task
    without outcomes."""
    found = task(env_name).outcomes
    return "success rate" if found is None else found.success_label


def run_eval(
    run_dir: Path,
    episodes: int,
    level: int | None,
    seed: int,
    randomize: bool,
    out: Path | None = None,
    rows: int = 5,
    transfer: bool = False,
) -> tuple[dict, Path, str]:
    """Evaluate; write the JSON; return (report, path, Markdown table)."""
    run_dir = resolve_run(run_dir)
    from marlmpc.eval.evaluate import evaluate_run

    report, _ = evaluate_run(Path(run_dir), episodes, level, seed, randomize, transfer=transfer)
    text = eval_text(report, Path(run_dir).name, rows)
    name = f"eval_level{report['level']}_seed{seed}{'_transfer' if transfer else ''}.json"
    path = write_json(report, Path(out) if out else eval_dir(run_dir) / name)
    return report, path, text


def eval_text(report: dict, run_name: str, rows: int = 5) -> str:
    """An evaluation report as Markdown: the task's table (``rows`` per-episode rows at
    most) titled with ``run_name``, level, seed and world, then the MPC solves' line."""
    from marlmpc.eval.outcomes import outcomes_for

    where = ", transfer world" if report.get("transfer") else ""
    title = f"{run_name}, level {report['level']}, seed {report['seed']}{where}"
    text = outcomes_for(report["env"]).format_table(title, report["table"], rows)
    if "mpc" in report:
        text += "\n\n" + solver_line(report["mpc"])
    return text


def write_json(record: Any, path: Path) -> Path:
    """Write ``record`` as indented JSON to ``path``, creating folders; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(record, indent=2))
    return path


def solver_line(mpc: dict) -> str:
    """One line on the MPC solves of an evaluation (``evaluate.solver_report``)."""
    line = f"MPC solves: {mpc['steps']} agent-steps, {mpc['nonconverged']} not converged"
    if "constrained_steps" in mpc:
        line += (
            f"; state constraints violated in {mpc['constraint_violated']} of"
            f" {mpc['constrained_steps']} ({100 * mpc['constraint_violated_share']:.2f} %)"
        )
    return line


def run_sweep(
    run_dir: Path, episodes: int, seed: int, out_dir: Path | None = None, progress: Any = None
) -> tuple[dict, list[Path]]:
    """The mass sweep of one run: JSON, CSV and heatmap PNG."""
    run_dir = resolve_run(run_dir)
    from marlmpc.eval.sweep import mass_sweep, write_sweep
    from marlmpc.viz.figures import save
    from marlmpc.viz.sweep_plot import sweep_figure

    out_dir = Path(out_dir) if out_dir else eval_dir(run_dir)
    result = mass_sweep(Path(run_dir), episodes=episodes, seed=seed, progress=progress)
    paths = list(write_sweep(result, out_dir))
    fig = sweep_figure(result, f"{Path(run_dir).name}: evader win rate")
    paths.append(save(fig, out_dir / "mass_sweep.png"))
    return result, paths


def sweep_compare(a: Path, b: Path, out: Path | None, episodes: int, seed: int) -> Path:
    """Figure 4 from two runs' sweeps (computed first where ``RUN/eval`` has none)."""
    a, b = resolve_run(a), resolve_run(b)
    from marlmpc.eval.sweep import read_sweep
    from marlmpc.viz.figures import save
    from marlmpc.viz.sweep_plot import compare_figure

    results = []
    for run in (a, b):
        path = eval_dir(run) / "mass_sweep.json"
        results.append(read_sweep(path) if path.exists() else run_sweep(run, episodes, seed)[0])
    fig = compare_figure(results[0], results[1], Path(a).name, Path(b).name)
    return save(fig, Path(out) if out else eval_dir(a) / "mass_sweep_compare.png")


SEED_FREE = (
    "name",
    "seed",
    "max_minutes",
    "total_world_steps",
    "stop_level",
    "stop_world_steps",
    "checkpoint_every",
)
"""TrainConfig fields in which runs of one setting may differ (seed, name and when to stop):
seeds of a setting plot as one band."""

HOW_NOT_WHAT = ("mpc_hessian",)
"""Actor fields that change how the same quantity is computed (the MPC's Hessian: the same
matrix in every mode, ``tests/mpc/test_mpc_api.py``), not the setting."""


def _setting(config) -> dict:
    """The config without its ``SEED_FREE`` fields, ``HOW_NOT_WHAT`` and the fields of the
    other kind of actor (an MLP's ``mpc_*``, ``drone_mass``; an MPC's ``mlp_*``)."""
    import dataclasses

    setting = {k: v for k, v in dataclasses.asdict(config).items() if k not in SEED_FREE}
    mpc = config.actor.kind == "mpc"
    unused = ("mlp_",) if mpc else ("mpc_", "drone_mass")
    setting["actor"] = {
        k: v
        for k, v in setting["actor"].items()
        if k not in HOW_NOT_WHAT and not k.startswith(unused)
    }
    return setting


def group_seeds(run_dirs: list[Path]) -> dict[str, list[Path]]:
    """Runs grouped by their setting (``_setting``), in first-seen order.

    A group's label is its actor / critic in Table 4's terms ("MPC 256x2/256x2", "MLP
    512x2/512x2 tanh" for a tanh-bounded MLP mean), or, where two groups share one, the
    first run's name.
    """
    run_dirs = [resolve_run(r) for r in run_dirs]
    from marlmpc.eval.bench import net_size
    from marlmpc.mappo.run import load_run_config

    groups: dict[str, list[Path]] = {}
    actors: dict[str, str] = {}
    for run in run_dirs:
        config = load_run_config(run)
        key = json.dumps(_setting(config), sort_keys=True, default=str)
        groups.setdefault(key, []).append(Path(run))
        kind = "MPC" if config.actor.kind == "mpc" else "MLP"
        sizes = f"{net_size(config.actor.hidden)}/{net_size(config.critic.hidden)}"
        tanh = " tanh" if config.actor.kind == "mlp" and config.actor.mlp_mean == "tanh" else ""
        actors[key] = f"{kind} {sizes}{tanh}"
    labels = list(actors.values())
    return {
        actors[k] if labels.count(actors[k]) == 1 else runs[0].name: runs
        for k, runs in groups.items()
    }


def run_plots(
    run_dirs: list[Path],
    out_dir: Path | None = None,
    level: int | None = None,
    evals: tuple[Path, ...] = (),
) -> list[Path]:
    """Figure 3 (training_curves.png) and Figure 7 (success_rate.png) of the runs; runs
    that differ only in their seed are one curve with the seeds' range as a band. With
    ``level``, also level{L}.png: each run's block win rates there and the deterministic
    evaluations ``evals`` (``marlmpc eval`` records at that level) against the world-steps
    it trained at the level."""
    run_dirs = [resolve_run(r) for r in run_dirs]
    from marlmpc.mappo.run import load_run_config, read_metrics
    from marlmpc.viz.curves import level_figure, success_levels_figure, training_curves_figure
    from marlmpc.viz.figures import save

    if not run_dirs:
        raise ValueError("plot needs at least one run directory")
    envs = set()
    for run in run_dirs:
        if not (Path(run) / "metrics.csv").exists():
            raise FileNotFoundError(f"{run} has no metrics.csv: nothing to plot")
        envs.add(load_run_config(run).env)
    runs = {}
    for label, group in group_seeds(run_dirs).items():
        rows = [read_metrics(r) for r in group]
        if len(group) == 1:
            name = group[0].name
            runs[name if label == name else f"{label} ({name})"] = rows[0]
        else:
            runs[label] = rows
    if evals and level is None:
        raise ValueError("--evals needs --level: the evaluations are drawn on the level figure")
    env = envs.pop() if len(envs) == 1 else None
    label = "success rate" if env is None else success_label(env)
    if level is not None and env is None:
        raise ValueError("--level draws runs of one env; these runs are of several")
    at_level = None if level is None else _level_runs(run_dirs, level, evals, env)
    out_dir = Path(out_dir) if out_dir else eval_dir(run_dirs[0])
    paths = [
        save(training_curves_figure(runs, label), out_dir / "training_curves.png"),
        save(success_levels_figure(runs, label), out_dir / "success_rate.png"),
    ]
    if at_level is not None:
        paths.append(save(level_figure(at_level, level, label), out_dir / f"level{level}.png"))
    return paths


def _level_runs(
    run_dirs: list[Path], level: int, evals: tuple[Path, ...], env: str
) -> dict[str, tuple[list, list[tuple[float, float]]]]:
    """{run name: (metrics rows, [(world-steps at the level, deterministic rate)])}.

    An evaluation record belongs to the run whose config name (or directory name) its
    ``run`` path's last part equals or starts with, followed by "_" (snapshots such as
    ``runs/snap/NAME_13107200``); the longest such name wins.
    """
    from marlmpc.mappo.run import load_run_config, read_metrics
    from marlmpc.viz.curves import steps_at_level

    outcomes = task(env).outcomes
    if evals and outcomes is None:
        raise ValueError(f"{env} has no evaluation outcomes: there are no records to draw")
    key = outcomes.success_key if outcomes is not None else ""
    runs: dict[str, tuple[list, list[tuple[float, float]]]] = {}
    names: dict[str, str] = {}
    for run in run_dirs:
        name = load_run_config(run).name
        if name in runs:
            raise ValueError(f"two runs are named {name!r}: the level figure labels runs by name")
        runs[name] = (read_metrics(run), [])
        names[name] = name
        names.setdefault(Path(run).name, name)
    for path in evals:
        record = _eval_record(Path(path), level, key)
        base = Path(record["run"]).name
        matches = [n for n in names if base == n or base.startswith(n + "_")]
        if not matches:
            raise ValueError(
                f"{path}: evaluation of run {record['run']!r}, which is none of the runs "
                f"plotted ({', '.join(runs)})"
            )
        name = names[max(matches, key=len)]
        rows, points = runs[name]
        if record["world_steps"] > rows[-1]["world_steps"]:
            raise ValueError(
                f"{path}: its checkpoint ({record['world_steps']} world-steps) is past the "
                f"end of run {name!r}'s metrics.csv"
            )
        points.append((steps_at_level(rows, level, record["world_steps"]), record["table"][key]))
    return runs


def _eval_record(path: Path, level: int, key: str) -> dict:
    """A nominal ``marlmpc eval`` record at ``level`` with the rate ``key``; ValueError
    naming the file and the problem otherwise."""
    try:
        record = json.loads(path.read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: no such evaluation record") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path} is not an evaluation record (invalid JSON: {exc})") from None
    fields = {"run", "level", "world_steps", "table"}
    if not isinstance(record, dict) or not fields <= set(record):
        have = sorted(record) if isinstance(record, dict) else type(record).__name__
        raise ValueError(f"{path} is not an evaluation record (needs {sorted(fields)}; has {have})")
    if record["level"] != level:
        raise ValueError(f"{path} evaluated level {record['level']}, not level {level}")
    if record.get("randomize") or record.get("transfer"):
        raise ValueError(f"{path} is a randomized or transfer evaluation; draw nominal ones")
    if key not in record["table"]:
        raise ValueError(f"{path} has no {key!r} in its table: an evaluation of another task?")
    return record


def run_trajectories(
    run_dir: Path,
    trials: int,
    level: int | None,
    seed: int,
    out: Path | None = None,
    transfer: bool = False,
) -> Path:
    """Figure 5 (pursuit-evasion, first trial) or Figure 9 (landing, ``trials`` trials;
    ``transfer``: in the transfer trials' perturbed world), titled with the outcome of each
    episode drawn."""
    run_dir = resolve_run(run_dir)
    from marlmpc.eval.evaluate import evaluate_run
    from marlmpc.viz.figures import save

    if trials < 1:
        raise ValueError(f"trials must be positive, got {trials}")
    report, res = evaluate_run(Path(run_dir), trials, level, seed, trace=True, transfer=transfer)
    fig = trajectory_figure(report, res, trials, Path(run_dir).name)
    name = f"trajectories_{report['env']}{'_transfer' if transfer else ''}.png"
    return save(fig, Path(out) if out else eval_dir(run_dir) / name)


def drawn_episodes(env_name: str, trials: int, episodes: int) -> int:
    """How many of ``episodes`` evaluated episodes the task's trajectory figure draws when
    asked for ``trials``: one for the "episode" figure (Figure 5), else up to ``trials``."""
    from marlmpc.eval.outcomes import outcomes_for

    return 1 if outcomes_for(env_name).figure == "episode" else min(trials, episodes)


def trajectory_figure(report: dict, results: Any, trials: int, run_name: str) -> Figure:
    """The task's trajectory figure of a traced evaluation (``evaluate_run(...,
    trace=True)``: its report and results): Figure 5 of its first episode or Figure 9 of
    its first ``trials``, headed by ``run_name``, the level, the transfer world if it was
    one, and each drawn episode's outcome in words (``report["per_episode"]``)."""
    from marlmpc.eval.outcomes import outcomes_for
    from marlmpc.viz.trajectories import episode_figure, trials_figure

    found = outcomes_for(report["env"])
    where = ", transfer" if report.get("transfer") else ""
    head = f"{run_name}, level {report['level']}{where}"
    described = [row["description"] for row in report.get("per_episode", ())]
    if found.figure == "episode":
        what = f"episode 1: {described[0]}" if described else "episode 1"
        return episode_figure(
            results.trace, results.in_episode, found.body_names, 0, title=f"{head}\n{what}"
        )
    return trials_figure(
        results.trace,
        results.in_episode,
        results.finals["success"],
        trials,
        head,
        found.body_names,
        described,
    )


REPORT_TRIALS = 5
"""Most episodes a report's trajectory figure draws (of those its table evaluated)."""


def run_bench_inference(
    run_dirs: list[Path], repeats: int, out: Path | None = None
) -> tuple[list[dict], str, Path]:
    """Table 4 rows for the runs; writes JSON; returns (rows, Markdown, path)."""
    run_dirs = [resolve_run(r) for r in run_dirs]
    from marlmpc.eval.bench import format_inference_table, inference_table

    rows = [r for run in run_dirs for r in inference_table(Path(run), repeats)]
    path = Path(out) if out else eval_dir(run_dirs[0]) / "inference.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(rows, indent=2))
    return rows, format_inference_table(rows), path


def run_render(
    run_dir: Path,
    out: Path,
    level: int | None,
    seed: int,
    every: int,
    width: int,
    height: int,
    max_seconds: float | None,
) -> tuple[Path, Path, int]:
    """Render the first evaluation episode (world 0) to ``out`` (.mp4) and a .png still."""
    run_dir = resolve_run(run_dir)
    from marlmpc.eval.episodes import episode_runner, learned_controller
    from marlmpc.eval.evaluate import episode_steps
    from marlmpc.eval.outcomes import outcomes_for
    from marlmpc.eval.runs import eval_env, load_run
    from marlmpc.viz.render import ensure_gl, lift_rovers, render_episode

    ensure_gl()
    import jax

    run = load_run(Path(run_dir))
    found = outcomes_for(run.config.env)
    env = eval_env(run.config, 1, run.level if level is None else level)
    runner = episode_runner(
        env,
        learned_controller(env, run.learners),
        found.summary,
        episode_steps(env),
        trace=found.poses,
    )
    res = jax.device_get(runner(run.params, jax.random.key(seed), None))
    poses = np.asarray(res.trace)[np.asarray(res.in_episode)[:, 0], 0]
    if max_seconds is not None:
        poses = poses[: max(1, int(max_seconds * env.cfg.control_freq))]
    frames = render_episode(
        lift_rovers(poses, found.bodies),
        found.bodies.count("drone"),
        out,
        rover="rover" in found.bodies,
        every=every,
        control_freq=env.cfg.control_freq,
        width=width,
        height=height,
    )
    return Path(out), Path(out).with_suffix(".png"), frames


def run_report(
    run_dirs: list[Path], out_dir: Path, episodes: int, seed: int, repeats: int = 100
) -> tuple[Path, Path]:
    """One report of the runs: training curves, evaluation tables, trajectories, mass
    sweeps found in ``RUN/eval`` (and their comparison for two pursuit runs), Table 4."""
    run_dirs = [resolve_run(r) for r in run_dirs]
    from marlmpc.eval.evaluate import evaluate_run
    from marlmpc.mappo.run import load_run_config
    from marlmpc.viz.figures import save
    from marlmpc.viz.report import Block, write_report

    out_dir = Path(out_dir)
    names = ", ".join(Path(r).name for r in run_dirs)
    blocks = [Block("h1", f"marlmpc report: {names}")]
    blocks.append(
        Block(
            "p",
            f"Deterministic (Gaussian-mean) actions, seed {seed}, {episodes}"
            " evaluation episodes per run, randomization off.",
        )
    )
    blocks.append(Block("h2", "Training curves"))
    for path in run_plots(run_dirs, out_dir):
        blocks.append(Block("img", str(path), path.stem.replace("_", " ")))
    sweeps = []
    for run in run_dirs:
        name = Path(run).name
        blocks.append(Block("h2", f"Run {name}"))
        # One traced evaluation gives the table and the figure: the figure draws episodes
        # of the table (its first ones), not of another draw.
        report, res = evaluate_run(Path(run), episodes, None, seed, trace=True)
        write_json(report, out_dir / f"{name}_eval.json")
        blocks.append(Block("md", eval_text(report, name)))
        drawn = drawn_episodes(report["env"], REPORT_TRIALS, episodes)
        traj = save(
            trajectory_figure(report, res, drawn, name), out_dir / f"{name}_trajectories.png"
        )
        which = "episode 1" if drawn == 1 else f"episodes 1-{drawn}"
        blocks.append(Block("img", str(traj), f"{name}: trajectories of {which} of {episodes}"))
        sweep = eval_dir(run) / "mass_sweep.png"
        if sweep.exists():
            copy = out_dir / f"{name}_mass_sweep.png"  # the report folder stays self-contained
            shutil.copyfile(sweep, copy)
            blocks.append(Block("img", str(copy), f"{name}: mass sweep (evader win rate)"))
            sweeps.append(run)
    swept = [r for r in sweeps if task(load_run_config(r).env).outcomes.mass_sweep]
    if len(swept) >= 2:
        path = sweep_compare(swept[0], swept[1], out_dir / "mass_sweep_compare.png", 0, seed)
        blocks.append(Block("h2", "Mass sweep comparison"))
        blocks.append(Block("img", str(path), "A, B and A − B (red: A wins more)"))
    blocks.append(Block("h2", "Network sizes, training and inference time (Table 4)"))
    _, table, _ = run_bench_inference(run_dirs, repeats, out_dir / "inference.json")
    blocks.append(Block("md", table))
    return write_report(blocks, out_dir, f"marlmpc report: {names}")
