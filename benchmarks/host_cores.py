"""How to use a small CPU host: one XLA device on all cores, pinned to one core, or two
devices in one process (``--xla_force_host_platform_device_count=2``, the worlds split by
``shard_map``), timed in one process on the same workload.

The workload is the MPC evaders' share of a pursuit-evasion rollout: ``--steps`` steps of
the untrained ``pursuit_evasion_mpc`` actor (forward solve and sensitivities, as the
linearized update's rollout does) on ``--worlds`` worlds x 2 evaders, as one ``lax.scan``.
With two devices each device scans its half of the worlds with no communication (the
best case for in-process data parallelism). Run: ``python benchmarks/host_cores.py [--worlds
128 --steps 40 --repeats 3]``.
"""

from __future__ import annotations

import argparse
import os

os.environ["XLA_FLAGS"] = (
    os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2"
).strip()
ALL = set(os.sched_getaffinity(0))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from jax.sharding import AxisType, Mesh, NamedSharding  # noqa: E402
from jax.sharding import PartitionSpec as P  # noqa: E402
from row import Row, compared  # noqa: E402


def workload(worlds: int, steps: int):
    from marlmpc.mappo.learners import Learners
    from marlmpc.mappo.presets import load_preset
    from marlmpc.mappo.run import make_env

    cfg = load_preset(
        "pursuit_evasion_mpc", {"ppo": {"mpc_update": "linearized", "n_worlds": worlds}}
    )
    env = make_env(cfg)
    learners = Learners.build(env, cfg.actor, cfg.critic, linearized=True)
    params = learners.init(jax.random.key(0))
    obs, state = env.reset(jax.random.key(1))
    name = learners.names[0]
    x0 = env.mpc_state(state)
    warm = {a: learners.actors[name].cold_start(worlds) for a in learners.groups[0]}

    def scan(p, obs, x0, warm):
        def body(c, _):
            o, w = c
            out, _ = learners.act_with_sensitivity(p, name, o, x0, w)
            o = {a: o[a] + 0.01 * jnp.tanh(out[a].mean.sum(-1, keepdims=True)) for a in o}
            return (o, {a: out[a].warm for a in o}), None

        (o, _), _ = jax.lax.scan(body, (obs, warm), None, length=steps)
        return o

    return scan, (params, obs, x0, warm)


def measure(worlds: int, steps: int, repeats: int) -> list[tuple[str, float]]:
    """(layout, seconds per scan) of the three layouts, the first the baseline."""
    from train import timed  # this folder's training benchmark (the script's directory)

    from marlmpc import hostcpu

    scan, args = workload(worlds, steps)
    one = jax.jit(scan)
    mesh = Mesh(np.array(jax.devices()[:2]), ("worlds",), axis_types=(AxisType.Auto,))
    split = P("worlds")
    two = jax.jit(
        jax.shard_map(
            scan, mesh=mesh, in_specs=(P(), split, split, split), out_specs=split, check_vma=False
        )
    )
    args2 = jax.device_put(args, NamedSharding(mesh, P()))
    core = hostcpu.choose_core()
    rows = []
    hostcpu.set_affinity(ALL)
    rows.append(("one device, every core", timed(one, *args, repeats=repeats)))
    hostcpu.set_affinity({core})
    rows.append((f"one device, pinned to core {core}", timed(one, *args, repeats=repeats)))
    hostcpu.set_affinity(ALL)
    rows.append(("two devices (shard_map), every core", timed(two, *args2, repeats=repeats)))
    return rows


def rows(quick: bool = False) -> list[Row]:
    """The suite's rows (``benchmarks/run.py``): each layout's seconds against one device on
    every core (128 worlds x 40 steps, 3 repeats; ``--quick``: 64 x 10, 1)."""
    worlds, steps, repeats = (64, 10, 1) if quick else (128, 40, 3)
    (base_label, base), *others = measure(worlds, steps, repeats)
    case = f"{steps} steps x {worlds} worlds x 2 evaders"
    out = [Row("host_cores", f"{case}, {base_label}", base, "s")]
    for label, s in others:
        out.append(
            compared("host_cores", f"{case}, {label}", s, "s", "one device on every core", base)
        )
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--worlds", type=int, default=128)
    ap.add_argument("--steps", type=int, default=40)
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    rows = measure(a.worlds, a.steps, a.repeats)
    base = rows[0][1]
    print(f"{a.steps} steps x {a.worlds} worlds x 2 evaders (MPC forward + sensitivities):")
    for label, t in rows:
        print(f"  {label:40s} {t:7.3f} s   speed {base / t:4.2f}x of one device on every core")


if __name__ == "__main__":
    main()
