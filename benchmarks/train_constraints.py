"""What the evaders' soft state constraints cost a MAPPO iteration: ``pursuit_evasion_mpc``
against ``pursuit_evasion_mpc_safe`` (the same preset plus ``actor.mpc_constraints: safe``),
both starting from the shipped level-10 policy at level 10, in one process.

    python benchmarks/train_constraints.py [--worlds 128 --rollout 64 --repeats 2 --json PATH]

Reports world-steps/s of whole iterations (rollout + linearized update, every core) and
their ratio, and the share of the safe rollout's agent-steps whose MPC met its constraints
(``mpc_constraint_violated``) and converged.
"""

from __future__ import annotations

import argparse
import json
import time

import jax
from row import Row, compared


def measure(preset: str, worlds: int, rollout: int, repeats: int) -> dict:
    from marlmpc.envs import make
    from marlmpc.eval.runs import load_run
    from marlmpc.mappo.config import override
    from marlmpc.mappo.presets import load_preset
    from marlmpc.mappo.trainer import MAPPO
    from marlmpc.resources import pretrained_dir

    cfg = override(
        load_preset(preset),
        {"init_from": None, "level": 10, "ppo": {"n_worlds": worlds, "rollout_length": rollout}},
    )
    env = make(cfg.env, n_worlds=worlds, **cfg.env_kwargs)
    algo = MAPPO(env, cfg)
    ts = algo.init()
    shipped = load_run(pretrained_dir() / "pe_mpc_256x2").params
    params = {g: {**ts.params[g], "actor": shipped[g]["actor"]} for g in ts.params}
    ts = ts.replace(params=params)
    tic = time.perf_counter()
    ts, metrics = jax.block_until_ready(algo.iteration(ts))
    compile_s = time.perf_counter() - tic
    times = []
    for _ in range(repeats):
        tic = time.perf_counter()
        ts, metrics = jax.block_until_ready(algo.iteration(ts))
        times.append(time.perf_counter() - tic)
    best = min(times)
    out = {
        "preset": preset,
        "world_steps_per_s": worlds * rollout / best,
        "iteration_s": best,
        "compile_s": compile_s,
        "mpc_nonconverged": float(metrics["mpc_nonconverged"]),
    }
    if "mpc_constraint_violated" in metrics:
        out["mpc_constraint_violated"] = float(metrics["mpc_constraint_violated"])
    return out


def rows(quick: bool = False) -> list[Row]:
    """The suite's rows (``benchmarks/run.py``): the safe preset's cost per world-step (its
    best iteration over the iteration's world-steps) against the plain one's, and the share
    of the safe rollout's solves that violated a constraint (128 worlds x 64 steps, best of
    2; ``--quick``: 32 x 16, 1)."""
    worlds, rollout, repeats = (32, 16, 1) if quick else (128, 64, 2)
    plain = measure("pursuit_evasion_mpc", worlds, rollout, repeats)
    safe = measure("pursuit_evasion_mpc_safe", worlds, rollout, repeats)
    size, unit = f"{worlds} worlds x {rollout} steps at level 10", "us/world-step"
    plain_cost = 1e6 / plain["world_steps_per_s"]
    safe_cost = 1e6 / safe["world_steps_per_s"]
    bench, base = "train_constraints", "the plain MPC preset"
    out = [
        Row(bench, f"pursuit_evasion_mpc, {size}", plain_cost, unit),
        compared(bench, f"pursuit_evasion_mpc_safe, {size}", safe_cost, unit, base, plain_cost),
    ]
    if "mpc_constraint_violated" in safe:
        case = f"pursuit_evasion_mpc_safe, {size}: solves violating a constraint"
        out.append(Row(bench, case, safe["mpc_constraint_violated"], "share"))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--worlds", type=int, default=128)
    parser.add_argument("--rollout", type=int, default=64)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    plain = measure("pursuit_evasion_mpc", args.worlds, args.rollout, args.repeats)
    safe = measure("pursuit_evasion_mpc_safe", args.worlds, args.rollout, args.repeats)
    result = {
        "worlds": args.worlds,
        "rollout": args.rollout,
        "plain": plain,
        "safe": safe,
        "cost_ratio_per_world_step": plain["world_steps_per_s"] / safe["world_steps_per_s"],
    }
    print(json.dumps(result, indent=2))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=2)


if __name__ == "__main__":
    main()
