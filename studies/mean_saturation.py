"""How often a trained policy's deterministic command sits at (or, for an unbounded MLP
mean, beyond) the edge of the action box, per action axis: the measurement behind the choice
of a tanh-bounded MLP mean (CHANGELOG.md), and a first look at how often an actor's
commands sit at their bounds.

    python studies/mean_saturation.py RUN [RUN ...] [--worlds 256] [--seed 0] [--level L]

Every world plays its first episode at the run's last level (default) with the actors'
means as actions (clipped to [-1, 1], as ``marlmpc eval``); a step counts while the world's
first episode runs, for every agent. Prints, per run and axis, the share of steps with
|mean| >= 0.99 and with |mean| > 1 (the latter is possible only for an unbounded mean).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from marlmpc.eval.evaluate import episode_steps
from marlmpc.eval.runs import eval_env, load_run


def saturation(run_dir: Path, worlds: int, seed: int, level: int | None) -> dict:
    """{run, level, steps, edge[axis], beyond[axis], mean_abs[axis]} of one run."""
    run = load_run(run_dir)
    probe = eval_env(run.config, 1, 1)
    level = probe.n_levels if level is None else level
    env = eval_env(run.config, worlds, level)
    learners = run.learners
    steps = episode_steps(env)

    def rollout(params, key):
        k_reset, k_run = jax.random.split(key)
        obs, state = env.reset(k_reset)
        warm = {a: learners.actors[n].cold_start(worlds) for n, _, a in learners.members()}

        def body(carry, k):
            obs, state, warm, seen = carry
            x0 = env.mpc_state(state)
            actions, means, new_warm = {}, [], {}
            for name in learners.names:
                for agent, out in learners.act(params, name, obs, x0, warm).items():
                    actions[agent] = jnp.clip(out.mean, -1.0, 1.0)
                    means.append(out.mean)
                    new_warm[agent] = out.warm
            obs, state, _, _, infos = env.step(k, state, actions)
            return (obs, state, new_warm, seen | infos["episode_done"]), (jnp.stack(means), ~seen)

        carry = (obs, state, warm, jnp.zeros((worlds,), bool))
        _, (means, live) = jax.lax.scan(body, carry, jax.random.split(k_run, steps))
        return means, live  # (T, agents, W, act_dim), (T, W)

    means, live = jax.device_get(jax.jit(rollout)(run.params, jax.random.key(seed)))
    weight = np.broadcast_to(live[:, None, :, None], means.shape).astype(float)
    total = weight.sum(axis=(0, 1, 2))
    share = lambda mask: (mask * weight).sum(axis=(0, 1, 2)) / total  # noqa: E731
    return {
        "run": str(run_dir),
        "level": level,
        "agent_steps": int(live.sum()) * means.shape[1],
        "edge": share(np.abs(means) >= 0.99).round(4).tolist(),
        "beyond": share(np.abs(means) > 1.0).round(4).tolist(),
        "mean_abs": share(np.abs(means)).round(4).tolist(),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--worlds", type=int, default=256)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--level", type=int, default=None)
    parser.add_argument("--out", type=Path, default=None, help="JSON file for the results")
    args = parser.parse_args()
    results = [saturation(r, args.worlds, args.seed, args.level) for r in args.runs]
    for r in results:
        print(f"## {r['run']} (level {r['level']}, {r['agent_steps']} agent-steps)")
        for key in ("edge", "beyond", "mean_abs"):
            print(f"  {key:8s} " + "  ".join(f"{v:.3f}" for v in r[key]))
    if args.out:
        args.out.write_text(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
