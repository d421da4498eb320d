"""Which part of a pursuit-evasion level's randomization costs a policy its wins: the same
seeded episodes, deterministic actions, with the level's mass and inertia draws alone, its
disturbance forces and torques alone, and both (``marlmpc eval --randomize``); the
physical draws split further into mass alone and inertia alone, and the pursuers' mass
alone (the evaders' held at the nominal). Every drone's draws, the pursuers' included, as
in training.

    python studies/randomization_split.py RUN [RUN ...] [--level 10] [--episodes 500]
        [--seed 1] [--parts physics mass inertia disturbance pursuer_mass] [--json OUT]

Nominal and both-parts rates come from ``marlmpc eval`` (without and with --randomize);
this script runs each part on its own with the env's ``draws`` setting (the other sigmas
of Table 2 at 0).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from marlmpc.envs.pursuit_evasion.config import PursuitEvasionConfig
from marlmpc.eval.episodes import learned_controller
from marlmpc.eval.evaluate import outcome_table, run_episodes
from marlmpc.eval.runs import eval_env, load_run

PARTS = {
    "physics": ("mass", "inertia"),  # the env's draws a part keeps
    "mass": ("mass",),
    "inertia": ("inertia",),
    "disturbance": ("force", "torque"),
    "pursuer_mass": ("mass",),  # with the evaders' masses held at the nominal
}


def evaluate_part(run_dir: Path, part: str, level: int, episodes: int, seed: int) -> dict:
    """The outcome table of ``episodes`` deterministic episodes with one part's draws on."""
    run = load_run(run_dir)
    if run.config.env != "pursuit_evasion":
        raise ValueError(f"{run_dir} is a {run.config.env} run; this splits pursuit-evasion's")
    extra = {"draws": PARTS[part]}
    if part == "pursuer_mass":
        nominal = run.config.env_kwargs.get("nominal_mass", PursuitEvasionConfig.nominal_mass)
        extra["evader_mass"] = (nominal, nominal)
    env = eval_env(run.config, episodes, level, randomize=True, **extra)
    controller = learned_controller(env, run.learners)
    results = run_episodes(env, run.config.env, controller, run.params, seed, level=level)
    return {
        "run": str(run_dir),
        "part": part,
        "level": level,
        "episodes": episodes,
        "seed": seed,
        "world_steps": run.meta.get("world_steps"),
        "table": outcome_table(run.config.env, results),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--level", type=int, default=10)
    parser.add_argument("--episodes", type=int, default=500)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--parts", nargs="+", default=list(PARTS), choices=list(PARTS))
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    out = []
    for run_dir in args.runs:
        for part in args.parts:
            r = evaluate_part(run_dir, part, args.level, args.episodes, args.seed)
            t = r["table"]
            print(
                f"{run_dir} level {args.level}, {part} only: evader wins {t['evader_win_rate']:.1%}"
                f" (captured {t['captures']}, teammate {t['evader_collisions']},"
                f" boundary {t['boundary']}, timeouts {t['timeout']})",
                flush=True,
            )
            out.append(r)
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
