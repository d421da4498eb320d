"""Learning equivalence of the two MPC updates (``ppo.mpc_update``: resolve vs linearized).

Trains one (task, update, seed) for a fixed number of iterations in this process and writes
one CSV row per iteration: world-steps, wall seconds, curriculum level, the training
success rate (landings / evader wins over the episodes ended in the iteration) and the
episodes behind it, the block success rate, reward per step, non-converged solves and, for
the linearized update, the logged linearization error (``lin_err_rms``, ``lin_err_max`` in
policy standard deviations, ``lin_kl``). ``--summary`` prints the comparison table of the
CSVs in a folder.

Tasks: ``landing`` = the quickstart's settings (``landing_mpc_prior`` with
``marlmpc.cli.training.QUICKSTART``, 64 worlds x 64 steps); ``pursuit_evasion`` = the
paper preset ``pursuit_evasion_mpc`` from scratch (128 worlds x 256 steps).

    python studies/linearized_equivalence.py landing linearized 0 --iterations 80
    python studies/linearized_equivalence.py --summary runs/equiv [--plot curves.png]
    python studies/linearized_equivalence.py pursuit_evasion linearized 0 --iterations 40 \
        --entropy-reduction sum   # the bonus of the CSVs in docs/results/training_cost
    python studies/linearized_equivalence.py pursuit_evasion resolve 0 --iterations 40 \
        --import-run experiments/pe_mpc   # a run trained earlier with the same preset
"""

from __future__ import annotations

import argparse
import csv
import time
from pathlib import Path

import numpy as np

COLUMNS = [
    "iteration",
    "world_steps",
    "wall_s",
    "level",
    "success_rate",
    "episodes",
    "last_block_success_rate",
    "reward_per_step",
    "mpc_nonconverged",
    "approx_kl",
    "lin_err_rms",
    "lin_err_max",
    "lin_kl",
]


def config_for(task: str, mode: str, seed: int, entropy_reduction: str | None = None):
    from marlmpc.cli.training import QUICKSTART, QUICKSTART_PRESET
    from marlmpc.mappo.presets import load_preset

    if task == "landing":
        overrides = {k: v for k, v in QUICKSTART.items() if k not in ("name", "max_minutes")}
        preset = QUICKSTART_PRESET
    elif task == "pursuit_evasion":
        overrides, preset = {}, "pursuit_evasion_mpc"
    else:
        raise SystemExit(f"unknown task {task!r}: choose landing or pursuit_evasion")
    ppo = {**overrides.get("ppo", {}), "mpc_update": mode}
    if entropy_reduction is not None:
        ppo["entropy_reduction"] = entropy_reduction
    return load_preset(preset, {**overrides, "seed": seed, "ppo": ppo})


def train(
    task: str, mode: str, seed: int, iterations: int, out: Path, entropy_reduction: str | None
) -> Path:
    import jax

    from marlmpc.mappo.run import make_env
    from marlmpc.mappo.trainer import MAPPO

    config = config_for(task, mode, seed, entropy_reduction)
    algo = MAPPO(make_env(config), config)
    state = algo.init()
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{task}_{mode}_s{seed}.csv"
    tic = time.perf_counter()
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, COLUMNS)
        writer.writeheader()
        for it in range(1, iterations + 1):
            state, metrics = algo.iteration(state)
            m = jax.device_get(metrics)
            row = {
                "iteration": it,
                "world_steps": it * config.world_steps_per_iteration,
                "wall_s": round(time.perf_counter() - tic, 2),
            }
            row.update({k: float(m[k]) for k in COLUMNS[3:] if k in m})
            writer.writerow(row)
            f.flush()
    return path


def _read(path: Path) -> dict:
    with path.open() as f:
        rows = list(csv.DictReader(f))
    return {k: np.array([float(r[k]) if r.get(k) not in (None, "") else np.nan for r in rows])
            for k in COLUMNS}  # fmt: skip


def _pooled(d: dict, lo: int, hi: int) -> float:
    """Success over episodes pooled across iterations lo..hi (1-based, inclusive)."""
    sl = slice(lo - 1, hi)
    ep = d["episodes"][sl]
    return float(np.sum(d["success_rate"][sl] * ep) / max(np.sum(ep), 1.0))


def summary(folder: Path, window: int) -> None:
    runs = sorted(folder.glob("*.csv"))
    groups: dict[tuple[str, str], list[dict]] = {}
    for p in runs:
        task, rest = p.stem.rsplit("_", 2)[0], p.stem.rsplit("_", 2)[1:]
        d = _read(p)
        if len(d["iteration"]):
            groups.setdefault((task, rest[0]), []).append({"seed": rest[1], **d})
    for (task, mode), ds in sorted(groups.items()):
        n = min(len(d["iteration"]) for d in ds)
        print(f"\n{task} / {mode}: seeds {[d['seed'] for d in ds]}, {n} common iterations")
        edges = list(range(0, n, window)) + [n]
        for lo, hi in zip(edges[:-1], edges[1:], strict=False):
            rates = [_pooled(d, lo + 1, hi) for d in ds]
            levels = [int(d["level"][hi - 1]) for d in ds]
            ws = ds[0]["world_steps"][hi - 1]
            print(f"  it {lo + 1:3d}-{hi:3d} (to {ws / 1e6:.2f}M): success "
                  f"{np.mean(rates):.3f} [{min(rates):.3f}, {max(rates):.3f}]  level "
                  f"{levels}")  # fmt: skip
        # Curriculum blocks: the success rate of each closed block (the level rises where it
        # reaches the env's threshold), per seed.
        for d in ds:
            b = d["last_block_success_rate"][:n]
            ends = [i for i in range(n) if b[i] >= 0 and (i == 0 or b[i] != b[i - 1])]
            print(f"  seed {d['seed']}: blocks closed at iterations {[i + 1 for i in ends]}, "
                  f"success {[round(float(b[i]), 3) for i in ends]}")  # fmt: skip
        if not np.all(np.isnan(ds[0]["lin_err_rms"])):
            rms = np.concatenate([d["lin_err_rms"][:n] for d in ds])
            mx = np.concatenate([d["lin_err_max"][:n] for d in ds])
            kl = np.concatenate([d["lin_kl"][:n] for d in ds])
            print(f"  linearization error (all iterations, seeds pooled): rms median "
                  f"{np.median(rms):.4f} max {np.max(rms):.4f}; max |dmu|/sigma median "
                  f"{np.median(mx):.3f} max {np.max(mx):.3f}; KL median {np.median(kl):.2e} "
                  f"max {np.max(kl):.2e}")  # fmt: skip
        walls = [d["wall_s"][n - 1] / n for d in ds]
        print(f"  wall per iteration {np.mean(walls):.2f} s")


def plot(folder: Path, window: int, out: Path) -> Path:
    """Success rate (pooled over windows of ``window`` iterations; line = seed mean, band =
    seed range) against world-steps, resolve vs linearized, one panel per task."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups: dict[str, dict[str, list[dict]]] = {}
    for p in sorted(folder.glob("*.csv")):
        task, mode, seed = p.stem.rsplit("_", 2)
        d = _read(p)
        if len(d["iteration"]):
            groups.setdefault(task, {}).setdefault(mode, []).append(d)
    fig, axes = plt.subplots(1, len(groups), figsize=(5.5 * len(groups), 3.8), squeeze=False)
    for ax, (task, modes) in zip(axes[0], sorted(groups.items()), strict=True):
        for mode, ds in sorted(modes.items()):
            n = min(len(d["iteration"]) for d in ds)
            edges = list(range(0, n, window)) + [n]
            x = [ds[0]["world_steps"][hi - 1] / 1e6 for hi in edges[1:]]
            rates = np.array([[_pooled(d, lo + 1, hi) for lo, hi in zip(edges[:-1], edges[1:],
                                                                      strict=False)]
                              for d in ds])  # fmt: skip
            line = ax.plot(x, rates.mean(0), marker="o", label=f"{mode} ({len(ds)} seeds)")[0]
            ax.fill_between(x, rates.min(0), rates.max(0), color=line.get_color(), alpha=0.2)
        ax.set_title(task.replace("_", "-"))
        ax.set_xlabel("world-steps (M)")
        ax.set_ylabel(f"success rate (windows of {window} iterations)")
        ax.set_ylim(0, 1)
        ax.grid(alpha=0.3)
        ax.legend()
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    return out


def import_run(run_dir: Path, task: str, mode: str, seed: int, iterations: int, out: Path):
    """Write the first ``iterations`` rows of a ``marlmpc train`` run's metrics.csv in this
    script's format (for a run trained earlier with the same preset)."""
    with (run_dir / "metrics.csv").open() as f:
        rows = list(csv.DictReader(f))[:iterations]
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{task}_{mode}_s{seed}.csv"
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, COLUMNS)
        writer.writeheader()
        wall = 0.0
        for r in rows:
            wall += float(r["iteration_s"])
            row = {k: r.get(k, "") for k in COLUMNS}
            writer.writerow({**row, "wall_s": round(wall, 2)})
    return path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("task", nargs="?", choices=["landing", "pursuit_evasion"])
    ap.add_argument("mode", nargs="?", choices=["resolve", "linearized"])
    ap.add_argument("seed", nargs="?", type=int)
    ap.add_argument("--iterations", type=int, default=80)
    ap.add_argument("--out", type=Path, default=Path("runs/equiv"))
    ap.add_argument(
        "--entropy-reduction",
        choices=["mean", "sum"],
        default=None,
        help="ppo.entropy_reduction (default: the preset's; 'sum': as the committed CSVs)",
    )
    ap.add_argument("--summary", type=Path, default=None, help="print the table of a folder")
    ap.add_argument("--window", type=int, default=10, help="iterations per summary row")
    ap.add_argument("--plot", type=Path, default=None, help="with --summary: write this PNG")
    ap.add_argument(
        "--import-run", type=Path, default=None, help="convert RUN/metrics.csv (TASK MODE SEED)"
    )
    a = ap.parse_args()
    if a.import_run is not None:
        print(import_run(a.import_run, a.task, a.mode, a.seed, a.iterations, a.out))
        return
    if a.summary is not None:
        summary(a.summary, a.window)
        if a.plot is not None:
            print(plot(a.summary, a.window, a.plot))
        return
    if a.task is None or a.mode is None or a.seed is None:
        ap.error("give TASK MODE SEED, or --summary FOLDER")
    print(train(a.task, a.mode, a.seed, a.iterations, a.out, a.entropy_reduction))


if __name__ == "__main__":
    main()
