"""Interior-point iterations of the MPC actors' solves in a training rollout.

Loads a run's checkpoint, runs ``--steps`` rollout steps of its worlds (the actors' warm
starts as in training) and prints, per policy group, how many iterations (each one
linearization of the dynamics) a solve took: mean, median, 90th percentile, the batch's
slowest problem per call (what one loop over the whole batch runs for), and the model
evaluations per call with and without ``SolverSettings.tail`` (``marlmpc.mpc.
interior_point.run``). ``--warm shifted`` starts each solve from the previous solution
shifted one stage ahead (its last control repeated) instead of the previous solution as
it is, the actors' warm start. Run: ``python studies/mpc_iterations.py RUN [--steps 64
--warm previous|shifted]``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path, help="a run directory with a checkpoint")
    parser.add_argument("--steps", type=int, default=64)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--warm", choices=["previous", "shifted"], default="previous")
    args = parser.parse_args()

    import marlmpc.policies.mpc_actor as mpc_actor
    from marlmpc.mappo import checkpoint
    from marlmpc.mappo.rollout import rollout
    from marlmpc.mappo.run import load_run_config, make_env
    from marlmpc.mappo.trainer import MAPPO

    calls: dict[int, list[np.ndarray]] = {}
    tails: dict[int, int | None] = {}
    solve = mpc_actor.solve

    def recording(ocp, x0, cost, init=None, **k):
        if args.warm == "shifted":
            init = jnp.concatenate([init[:, 1:], init[:, -1:]], axis=1)
        sol = solve(ocp, x0, cost, init=init, **k)
        tails[id(ocp)] = k["settings"].tail
        jax.debug.callback(lambda it: calls.setdefault(id(ocp), []).append(np.asarray(it)),
                           sol.iterations)  # fmt: skip
        return sol

    mpc_actor.solve = recording
    config = load_run_config(args.run)
    env = make_env(config)
    algo = MAPPO(env, config)
    state, _ = checkpoint.load(args.run, algo.init())
    scales = {n: (s.mean, s.std) for n, s in state.value_stats.items()}
    roll = jax.jit(
        lambda p, c, k: rollout(env, algo.learners, p, scales, c, k, args.steps)[1].reward
    )
    jax.block_until_ready(roll(state.params, state.carry, jax.random.key(args.seed)))
    for ocp_id, rows in calls.items():
        its = np.stack(rows)  # (steps, batch)
        batch, tail = its.shape[1], tails[ocp_id]
        slowest = its.max(axis=1)
        whole = batch * slowest.mean()
        if tail is not None and tail < batch:
            # Until at most `tail` problems iterate, all do; then only `tail` of them.
            srt = np.sort(its, axis=1)
            k = srt[:, batch - tail - 1]
            compact = (batch * k + tail * (slowest - k)).mean()
        else:
            compact = whole
        print(
            f"batch {batch}, {its.shape[0]} calls: iterations per solve mean"
            f" {its.mean():.2f}, median {np.median(its):.0f}, p90 {np.percentile(its, 90):.0f},"
            f" max {its.max()}; slowest problem per call mean {slowest.mean():.2f}"
        )
        print(
            f"  model evaluations per call (about): whole batch to its slowest {whole:.0f},"
            f" with tail {tail}: {compact:.0f} ({whole / compact:.2f}x fewer),"
            f" one per problem-iteration {its.sum(axis=1).mean():.0f}"
        )


if __name__ == "__main__":
    main()
