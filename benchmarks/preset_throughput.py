"""Training throughput of presets at their own settings, in one process on one core.

``train.py`` compares MLP and MPC actors at one network size; this times whole MAPPO
iterations (rollout + update) of the named presets as they train (their actor and critic
sizes, heads, MPC settings and update mode), each pinned to the same core, and prints
world-steps/s and each preset's cost per world-step as a ratio to the first one.

Run: ``python benchmarks/preset_throughput.py pursuit_evasion_mlp_256x2
pursuit_evasion_mlp_512x2 pursuit_evasion_mpc [--repeats 2 --json OUT]``.
"""

from __future__ import annotations

import argparse
import time

import jax
from row import Row, compared


def measure(preset: str, repeats: int) -> dict:
    """Iteration, rollout and update seconds of ``preset`` (128 worlds x its rollout)."""
    from train import timed  # this folder's training benchmark (the script's directory)

    from marlmpc import hostcpu
    from marlmpc.mappo.presets import load_preset
    from marlmpc.mappo.run import make_env
    from marlmpc.mappo.trainer import MAPPO

    config = load_preset(preset)
    env = make_env(config)
    algo = MAPPO(env, config)
    core = frozenset({hostcpu.choose_core()})
    algo.placement = hostcpu.Placement(core, core)
    ts = algo.init()
    tic = time.perf_counter()
    ts, _ = jax.block_until_ready(algo.iteration(ts))
    compile_s = time.perf_counter() - tic
    iteration_s = timed(lambda s: algo.iteration(s)[1], ts, repeats=repeats)
    with algo.placement.rollout():
        rollout_s = timed(lambda s: algo._collect_jit(s)[1].reward, ts, repeats=repeats)
    steps = config.ppo.n_worlds * config.ppo.rollout_length
    return {
        "preset": preset,
        "actor": config.actor.kind,
        "actor_hidden": list(config.actor.hidden),
        "critic_hidden": list(config.critic.hidden),
        "world_steps_per_s": steps / iteration_s,
        "iteration_s": iteration_s,
        "rollout_s": rollout_s,
        "update_s": iteration_s - rollout_s,
        "compile_s": compile_s,
    }


SUITE_PRESETS = ("pursuit_evasion_mlp_256x2", "pursuit_evasion_mlp_512x2", "pursuit_evasion_mpc")
"""The presets the suite times, the first the baseline."""


def rows(quick: bool = False) -> list[Row]:
    """The suite's rows (``benchmarks/run.py``): each preset's training cost per world-step
    (a whole iteration's time over its world-steps) against the first preset's
    (``--quick``: the 256x2 MLP and the MPC, one timed iteration each)."""
    presets = SUITE_PRESETS[::2] if quick else SUITE_PRESETS
    results = [measure(p, 1 if quick else 2) for p in presets]
    cost = {r["preset"]: 1e6 / r["world_steps_per_s"] for r in results}
    base = presets[0]
    unit = "us/world-step"
    out = [Row("preset_throughput", f"{base} iteration", cost[base], unit)]
    for p in presets[1:]:
        out.append(compared("preset_throughput", f"{p} iteration", cost[p], unit, base, cost[base]))
    return out


def main() -> None:
    from train import write_json  # this folder's training benchmark

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("presets", nargs="+", help="preset names (configs/<name>.yaml)")
    parser.add_argument("--repeats", type=int, default=2, help="timed iterations each")
    parser.add_argument("--json", default=None, help="also write the results here")
    args = parser.parse_args()
    results = []
    for preset in args.presets:
        r = measure(preset, args.repeats)
        results.append(r)
        base = results[0]
        print(
            f"{preset:28s} {r['actor']} {r['actor_hidden']} / critic {r['critic_hidden']}:"
            f" {r['world_steps_per_s']:7.0f} world-steps/s, iteration {r['iteration_s']:6.2f} s"
            f" = rollout {r['rollout_s']:6.2f} + update {r['update_s']:6.2f}"
            f"  cost per world-step {r['iteration_s'] / base['iteration_s']:.2f}x"
            f" {base['preset']}",
            flush=True,
        )
    write_json(args.json, results)


if __name__ == "__main__":
    main()
