"""A landing policy's transfer-world trials with the MPC's thrust adaptation at several time
constants (``actor.mpc_thrust_adaptation_s``; 0: off), the parameters unchanged.

Each setting evaluates the run's deterministic policy on the same seeded trials of the
transfer world (``marlmpc eval RUN --transfer``) with the drone's thrust-gain estimate
switched on at that time constant, and prints the landing rate, the crashes by primary cause
and the landed trials by quartile of the drone's true thrust gain (the model's mass over
the drawn one, times the drawn thrust coefficient): whether the policy fails the heavy,
weak drones or the light ones.

Run: ``python studies/thrust_adaptation.py RUN... [--tau 0 0.5 1 2 --episodes 64 --level
6 --seed 1 --json OUT]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import jax
import numpy as np

from marlmpc.envs.landing.transfer import TransferConfig, TransferLanding
from marlmpc.eval.episodes import learned_controller
from marlmpc.eval.evaluate import outcome_table, run_episodes
from marlmpc.eval.runs import eval_env, load_run
from marlmpc.mappo.learners import Learners
from marlmpc.mappo.run import make_env
from marlmpc.resources import resolve_run


def with_adaptation(run, tau: float) -> Learners:
    """The run's learners with the drone MPC's thrust adaptation at ``tau`` s (0: off)."""
    actor = dataclasses.replace(run.config.actor, mpc_thrust_adaptation_s=tau)
    config = dataclasses.replace(run.config, actor=actor)
    old = run.learners
    return Learners.build(
        make_env(config), actor, config.critic, old.normalize_inputs, old.linearized
    )


def true_gains(env: TransferLanding, seed: int, level: int, model_mass: float) -> np.ndarray:
    """(W,) each trial's true thrust gain against the MPC model's drone of ``model_mass``
    kg: the episode draws of ``run_episodes`` (its reset key) of mass and thrust."""
    k_reset, _ = jax.random.split(jax.random.key(seed))
    _, state = env.reset(k_reset, level)
    mass = np.asarray(state.inner.sim.params.mass).reshape(-1)
    return np.asarray(state.thrust_gain) * model_mass / mass


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", help="landing run directories or shipped names")
    parser.add_argument("--tau", type=float, nargs="+", default=[0.0, 0.5, 1.0, 2.0])
    parser.add_argument("--episodes", type=int, default=64)
    parser.add_argument("--level", type=int, default=6)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--json", default=None, help="also write the results here")
    args = parser.parse_args()
    results = []
    for name in args.runs:
        run = load_run(resolve_run(name))
        env = TransferLanding(eval_env(run.config, args.episodes, args.level), TransferConfig())
        gains = true_gains(env, args.seed, args.level, run.config.actor.drone_mass)
        quartiles = np.array_split(np.argsort(gains), 4)
        for tau in args.tau:
            controller = learned_controller(env, with_adaptation(run, tau))
            res = run_episodes(env, "landing", controller, run.params, args.seed, level=args.level)
            table = outcome_table("landing", res)
            landed = res.finals["success"].astype(bool)
            by_gain = [int(landed[q].sum()) for q in quartiles]
            causes = {k: v for k, v in table["crash_causes"].items() if v}
            results.append(
                {"run": name, "tau_s": tau, "episodes": args.episodes, "seed": args.seed,
                 "landed": table["landed"], "timeout": table["timeout"],
                 "crash_causes": causes, "landed_by_gain_quartile": by_gain,
                 "gain_quartile_ranges": [[float(gains[q].min()), float(gains[q].max())]
                                          for q in quartiles]}
            )  # fmt: skip
            print(
                f"{name} tau {tau:4.1f} s: landed {table['landed']:3d}/{args.episodes},"
                f" timeouts {table['timeout']}, crashes {causes}, landed by gain quartile"
                f" (low to high) {by_gain}",
                flush=True,
            )
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
