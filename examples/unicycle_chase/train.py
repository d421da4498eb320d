"""Train the unicycle chase for a few iterations, then print its success rate.

    python examples/unicycle_chase/train.py --actor mpc --iterations 12
    python examples/unicycle_chase/train.py --actor mlp --iterations 20

The run goes to ``runs/unicycle_chase_<actor>/`` (``--runs`` for another folder). Training's
success rate (sampled actions) is printed per iteration; the trained policy's
deterministic success rate over ``--eval-episodes`` episodes after it.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
# Run as a script, the folder above this one makes ``unicycle_chase`` importable.
if str(HERE.parent) not in sys.path:
    sys.path.insert(0, str(HERE.parent))

import jax  # noqa: E402
import numpy as np  # noqa: E402

import marlmpc  # noqa: E402
import unicycle_chase.env  # noqa: E402, F401 - registers "unicycle_chase"
from marlmpc.mappo.config import TrainConfig  # noqa: E402
from marlmpc.mappo.presets import load_preset_file  # noqa: E402
from marlmpc.mappo.run import read_metrics  # noqa: E402

PRESET = HERE / "unicycle_chase.yaml"


def chase_config(actor: str, iterations: int, n_worlds: int, rollout: int) -> TrainConfig:
    """The preset ``unicycle_chase.yaml`` with actor kind ``actor`` ("mpc" or "mlp"),
    trained for ``iterations`` iterations of ``n_worlds`` worlds x ``rollout`` steps."""
    return load_preset_file(
        PRESET,
        {
            "name": f"unicycle_chase_{actor}",
            "total_world_steps": iterations * n_worlds * rollout,
            "actor": {"kind": actor},
            "ppo": {"n_worlds": n_worlds, "rollout_length": rollout},
        },
    )


def evaluate(run_dir: Path, episodes: int, seed: int = 0) -> float:
    """Success rate of the run's deterministic policy over the first episode of each of
    ``episodes`` worlds, at the curriculum level the run reached."""
    policy = marlmpc.load_policy(run_dir)
    env = marlmpc.make("unicycle_chase", n_worlds=episodes)
    step = jax.jit(env.step)
    obs, state = jax.jit(env.reset)(jax.random.key(seed), policy.level)
    memory = policy.init_memory(episodes)
    ended, success = np.zeros(episodes, bool), np.zeros(episodes, bool)
    key = jax.random.key(seed + 1)
    # Every world's first episode ends within max_steps (the time limit truncates it).
    for _ in range(env.max_steps):
        actions, memory = policy.act(obs, env.mpc_state(state), memory)
        key, k = jax.random.split(key)
        obs, state, _, _, infos = step(k, state, actions)
        first = ~ended & np.asarray(infos["episode_done"])
        success |= first & np.asarray(infos["success"])
        ended |= first
    return float(success.mean())


def main(argv: list[str] | None = None) -> dict:
    """Train and evaluate as the command line says; returns the last training metrics
    (``metrics``), the run directory (``run_dir``) and the evaluated success rate
    (``eval_success_rate``, None with ``--eval-episodes 0``)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--actor", choices=("mpc", "mlp"), default="mpc")
    parser.add_argument("--iterations", type=int, default=10)
    parser.add_argument("--worlds", type=int, default=64, help="parallel worlds")
    parser.add_argument("--rollout", type=int, default=64, help="steps per world and iteration")
    parser.add_argument("--eval-episodes", type=int, default=64)
    parser.add_argument("--runs", type=Path, default=Path("runs"))
    parser.add_argument("--force", action="store_true", help="overwrite an existing run")
    args = parser.parse_args(argv)

    config = chase_config(args.actor, args.iterations, args.worlds, args.rollout)
    result = marlmpc.train(config, runs=args.runs, force=args.force)
    run_dir = args.runs / config.name
    print("iteration  world-steps  episodes  success rate  episode return  level")
    for row in read_metrics(run_dir):
        print(
            f"{int(row['iteration']):9d}  {int(row['world_steps']):11d}  {int(row['episodes']):8d}"
            f"  {row['success_rate']:12.2f}  {row['episode_return']:14.2f}  {int(row['level']):5d}"
        )
    rate = None
    if args.eval_episodes > 0:
        rate = evaluate(run_dir, args.eval_episodes)
        print(f"deterministic success rate over {args.eval_episodes} episodes: {rate:.2f}")
    return {"metrics": result.metrics, "run_dir": run_dir, "eval_success_rate": rate}


if __name__ == "__main__":
    main()
