"""World-steps per second of every registered env next to crazyflow's bare step.

Each env runs ``--steps`` control steps with uniform random actions inside one jitted
``lax.scan``; the baseline is crazyflow's own step function (first_principles, attitude
control at the same frequencies, the same worlds and drones per world) in the same scan, with
a constant hover command. Both run in this process, so the printed ratio is meaningful even
on a loaded machine (absolute numbers are not).

    python benchmarks/envs.py --worlds 128 --steps 200
"""

from __future__ import annotations

import argparse
import time

import crazyflow  # noqa: F401  (before scipy users)
import jax
import jax.numpy as jnp
from crazyflow.control import Control
from crazyflow.sim import Sim
from row import Row, compared

from marlmpc.dynamics.quadrotor import DRONE, NOMINAL_MASS_KG
from marlmpc.envs import make, registered


def best_times(fns: list, repeats: int) -> list[float]:
    """Best wall time (s) of each zero-argument ``fn`` after a warm-up call; the runs are
    interleaved so that a change in machine load hits every candidate alike."""
    for fn in fns:
        jax.block_until_ready(fn())
    best = [float("inf")] * len(fns)
    for _ in range(repeats):
        for i, fn in enumerate(fns):
            t0 = time.perf_counter()
            jax.block_until_ready(fn())
            best[i] = min(best[i], time.perf_counter() - t0)
    return best


def env_rollout(name: str, n_worlds: int, steps: int) -> tuple[object, object, int]:
    """(jitted zero-argument rollout, env, drones per world) of env ``name``, random actions."""
    env = make(name, n_worlds=n_worlds)
    world = getattr(env, "world", None)
    n_drones = world.n_drones if world is not None else 1

    def rollout(key):
        _, state = env.reset(key)

        def body(state, k):
            ka, ks = jax.random.split(k)
            keys = jax.random.split(ka, len(env.agents))
            actions = {
                a: jax.random.uniform(kk, (n_worlds, env.act_dim[a]), minval=-1.0, maxval=1.0)
                for a, kk in zip(env.agents, keys, strict=True)
            }
            _, state, rewards, _, _ = env.step(ks, state, actions)
            return state, rewards[env.agents[0]].sum()

        return jax.lax.scan(body, state, jax.random.split(key, steps))[1]

    fn = jax.jit(rollout)
    return (lambda: fn(jax.random.key(0))), env, n_drones


def bare_rollout(env: object, n_worlds: int, n_drones: int, steps: int) -> object:
    """Jitted zero-argument rollout of crazyflow's own step at the env's frequencies."""
    world = getattr(env, "world", None)
    sim_freq = world.sim_freq if world is not None else 500
    control_freq = world.control_freq if world is not None else 50
    attitude_freq = getattr(getattr(env, "cfg", None), "attitude_freq", control_freq)
    sim = Sim(
        n_worlds=n_worlds,
        n_drones=n_drones,
        drone=DRONE,
        dynamics="first_principles",
        control=Control.attitude,
        freq=sim_freq,
        attitude_freq=attitude_freq,
    )
    substeps = sim_freq // control_freq
    sim_step = sim.build_step_fn()
    cmd = jnp.zeros((n_worlds, n_drones, 4)).at[..., 3].set(NOMINAL_MASS_KG * 9.81)

    def rollout(data):
        def body(data, _):
            att = data.controls.attitude.replace(staged_cmd=cmd)
            data = sim_step(data.replace(controls=data.controls.replace(attitude=att)), substeps)
            return data, data.states.pos[0, 0, 2]

        return jax.lax.scan(body, data, length=steps)[1]

    fn, data = jax.jit(rollout), sim.data
    return lambda: fn(data)


def measure(name: str, worlds: int, steps: int, repeats: int) -> dict:
    """{env, drones, env_rate, bare_rate} (world-steps/s) of env ``name`` and its bare step."""
    env_fn, env, n_drones = env_rollout(name, worlds, steps)
    bare_fn = bare_rollout(env, worlds, n_drones, steps)
    t_env, t_bare = best_times([env_fn, bare_fn], repeats)
    return {
        "env": name,
        "drones": n_drones,
        "env_rate": worlds * steps / t_env,
        "bare_rate": worlds * steps / t_bare,
    }


def rows(quick: bool = False) -> list[Row]:
    """The suite's rows (``benchmarks/run.py``): every registered env's world-steps/s
    against crazyflow's bare step (128 worlds x 200 steps, best of 5; ``--quick``: 32 worlds
    x 50 steps, best of 2)."""
    worlds, steps, repeats = (32, 50, 2) if quick else (128, 200, 5)
    out = []
    for name in registered():
        r = measure(name, worlds, steps, repeats)
        case = f"{name} ({r['drones']} drones) x {worlds} worlds"
        out.append(Row("envs", f"{case}, bare crazyflow step", r["bare_rate"], "world-steps/s"))
        out.append(
            compared("envs", case, r["env_rate"], "world-steps/s", "crazyflow's bare step",
                     r["bare_rate"])
        )  # fmt: skip
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--worlds", type=int, default=128, help="parallel worlds")
    parser.add_argument("--steps", type=int, default=200, help="control steps per timed run")
    parser.add_argument("--repeats", type=int, default=5, help="timed runs (best is kept)")
    parser.add_argument("--envs", nargs="*", default=None, help="env names (default: all)")
    args = parser.parse_args()
    print(f"{'env':<18}{'drones':>7}{'env w-steps/s':>16}{'bare w-steps/s':>16}{'bare/env':>10}")
    for name in args.envs or registered():
        r = measure(name, args.worlds, args.steps, args.repeats)
        rate, bare = r["env_rate"], r["bare_rate"]
        print(f"{name:<18}{r['drones']:>7}{rate:>16,.0f}{bare:>16,.0f}{bare / rate:>10.2f}")


if __name__ == "__main__":
    main()
