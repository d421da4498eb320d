"""Training throughput of MAPPO: MLP vs MPC actors on both environments, in one process.

For each (env, actor) at the paper's defaults (128 worlds, rollout 256, 4 epochs x 4
minibatches, 256x256 networks) it reports world-steps/s of a whole iteration (rollout +
update) and splits the time into rollout, update and the MPC solves inside them (the
actors timed alone at the rollout's and the minibatches' batch sizes, forward and
forward+backward). MPC actors are measured with each ``--mpc-update`` (``resolve``: the
update re-solves every sample's MPC; ``linearized``: the rollout also computes the MPC
sensitivities and the update uses the first-order model), and with each
``--mpc-hessian`` (how the solver differentiates its exact Hessian,
``actor.mpc_hessian``). Each is timed, on the same compiled functions, with the process's
threads on every core (``--cpu all``), on one core
(``pinned``) and with the rollout on one core and the update on every core (``phased``,
``marlmpc.hostcpu``); ``split`` runs the rollout split by worlds over one CPU device per
core (``marlmpc.mappo.sharding``, what ``marlmpc train`` does by default) and the update on
the first. ``--rounds R`` then times one iteration of every configuration per round, in turn,
and takes the ratios from the medians (on a VM whose speed drifts, back-to-back timings of
the same program differed by 1.6x). Run: ``python benchmarks/train.py [--worlds 128
--rollout 256 --mpc-update resolve linearized --mpc-hessian model forward reverse --cpu all
pinned phased split --rounds 5]``.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import jax
import jax.numpy as jnp
from row import Row, compared

_ALL_CORES = sorted(os.sched_getaffinity(0))


def timed(fn, *args, repeats: int = 1):
    """Seconds per call of ``fn(*args)`` after one warm-up call (compilation), over
    ``repeats`` calls; also used by ``host_cores.py``."""
    jax.block_until_ready(fn(*args))
    tic = time.perf_counter()
    for _ in range(repeats):
        out = fn(*args)
    jax.block_until_ready(out)
    return (time.perf_counter() - tic) / repeats


def write_json(path: str | None, results: list[dict]) -> None:
    """Write a benchmark's result rows to ``path`` as JSON (nothing if None); also used by
    the other scripts here that take ``--json``."""
    if path:
        with open(path, "w") as f:
            json.dump(results, f, indent=2)


def measure(
    env_name: str,
    kind: str,
    worlds: int,
    rollout_len: int,
    repeats: int,
    mpc_iterations=None,
    mpc_update_mode: str = "resolve",
    cpus: tuple[str, ...] = ("all",),
    mpc_hessian: str = "forward",
) -> list[dict]:
    from marlmpc.envs import make
    from marlmpc.mappo.config import TrainConfig, override
    from marlmpc.mappo.trainer import MAPPO

    cfg = override(
        TrainConfig(),
        {"env": env_name,
         "ppo": {"n_worlds": worlds, "rollout_length": rollout_len,
                 "mpc_update": mpc_update_mode},
         "actor": {"kind": kind, "mpc_iterations": mpc_iterations,
                   "mpc_hessian": mpc_hessian}},
    )  # fmt: skip
    env = make(env_name, n_worlds=worlds)
    results, algos = [], {}
    for cpu in cpus:
        layout = "split" if cpu == "split" else "one"
        if layout not in algos:
            devices = jax.devices() if layout == "split" else None
            algo = MAPPO(env, cfg, devices=devices)
            ts = algo.init()
            tic = time.perf_counter()
            ts, _ = jax.block_until_ready(algo.iteration(ts))
            algos[layout] = (algo, ts, time.perf_counter() - tic)
        algo, ts, compile_s = algos[layout]
        if layout == "one":
            algo.placement = _placement(cpu)
        r = _split(algo, env, ts, env_name, kind, worlds, rollout_len, repeats, mpc_update_mode)
        run = (algo, ts, algo.placement)
        results.append({**r, "cpu": cpu, "compile_s": compile_s, "_run": run})
    return results


def interleave(rows: list[dict], rounds: int) -> None:
    """Time one iteration of every row's run per round, the rows in turn, and store the
    median as ``iteration_interleaved_s``: a machine whose speed drifts (a shared VM) then
    slows every row alike, so their ratios hold where back-to-back timings do not."""
    times = [[] for _ in rows]
    for _ in range(rounds):
        for r, t in zip(rows, times, strict=True):
            algo, ts, placement = r["_run"]
            algo.placement = placement
            t.append(timed(lambda s, algo=algo: algo.iteration(s)[1], ts))
    for r, t in zip(rows, times, strict=True):
        r["iteration_interleaved_s"] = sorted(t)[len(t) // 2]


def _placement(cpu: str):
    """``all``: every phase on every core this process started with; ``pinned``: every
    phase on one core; ``phased``: the rollout on one core, the update on every core
    (``marlmpc train``'s default, ``marlmpc.hostcpu.Placement``)."""
    from marlmpc import hostcpu

    every, one = frozenset(_ALL_CORES), frozenset({hostcpu.choose_core()})
    return {
        "all": hostcpu.Placement(every, every),
        "pinned": hostcpu.Placement(one, one),
        "phased": hostcpu.Placement(one, every),
    }[cpu]


def _split(algo, env, ts, env_name, kind, worlds, rollout_len, repeats, mpc_update_mode) -> dict:
    cfg, place = algo.config, algo.placement
    iteration_s = timed(lambda s: algo.iteration(s)[1], ts, repeats=repeats)

    # The rollout phase as the iteration runs it (split over the devices, if so).
    parallel_update = None
    if algo.split is not None:
        ts = jax.device_put(ts, algo.split.replicated())
        # The update data parallel instead (XLA partitions it over the devices from the
        # rollout's world-split arrays, one gradient over all of them); the iteration runs
        # it on the first device, which was faster.
        collected = jax.block_until_ready(algo._collect_jit(ts))
        parallel_update = timed(lambda s, c: algo._learn_jit(s, c)[1], ts, collected)
    with place.rollout():
        rollout_s = timed(lambda s: algo._collect_jit(s)[1].reward, ts, repeats=repeats)

    # The actors alone: forward at the rollout's batch (once per step), forward+backward at
    # the minibatch size (once per minibatch and epoch), per policy group.
    ppo, mpc_roll, mpc_update, sens = cfg.ppo, 0.0, 0.0, 0.0
    if kind == "mpc":
        mb = worlds * rollout_len // ppo.minibatches
        x0 = env.mpc_state(ts.carry.env_state)
        for name, group in zip(algo.learners.names, algo.learners.groups, strict=True):
            actor, a = algo.learners.actors[name], group[0]
            p = ts.params[name]["actor"]
            obs, x = ts.carry.obs[a], x0[a]
            b = len(group) * worlds

            def mean(p, o, x, actor=actor):
                return actor(p, o, x, actor.cold_start(o.shape[0])).mean

            fwd = jax.jit(mean)
            tile = lambda z, n: jnp.tile(z, (n // z.shape[0] + 1, 1))[:n]  # noqa: E731
            with place.rollout():
                mpc_roll += rollout_len * timed(fwd, p, tile(obs, b), tile(x, b), repeats=3)
            if mpc_update_mode == "linearized":
                # Forward solve plus the act_dim adjoints of J, once per rollout step.
                jac = jax.jit(
                    lambda p, o, x, actor=actor: (
                        actor.act_with_sensitivity(p, o, x, actor.cold_start(o.shape[0]))[1].jac
                    )
                )
                with place.rollout():
                    sens += rollout_len * timed(jac, p, tile(obs, b), tile(x, b), repeats=3)
                continue
            grad = jax.jit(jax.grad(lambda p, o, x, mean=mean: mean(p, o, x).sum()))
            n = len(group) * mb
            with place.update():
                per = timed(grad, p, tile(obs, n), tile(x, n), repeats=1)
            mpc_update += ppo.epochs * ppo.minibatches * per
    steps = worlds * rollout_len
    return {
        "env": env_name,
        "actor": kind,
        "mpc_update": mpc_update_mode if kind == "mpc" else None,
        "world_steps_per_s": steps / iteration_s,
        "iteration_s": iteration_s,
        "rollout_s": rollout_s,
        "update_s": iteration_s - rollout_s,
        "mpc_in_rollout_s": mpc_roll,
        "mpc_in_update_s": mpc_update,
        "sensitivities_s": sens,
        "data_parallel_update_s": parallel_update,
    }


def _one_device_per_core() -> None:
    """One CPU device per core, before JAX starts (the split placement uses them all)."""
    jax.config.update("jax_num_cpu_devices", len(_ALL_CORES))


def rows(quick: bool = False) -> list[Row]:
    """The suite's rows (``benchmarks/run.py``): per env and placement, the cost per
    world-step of a whole iteration (rollout + update) with MPC actors (each update mode)
    against MLP actors, and the MLP's on each placement against every core (the paper's
    128 worlds x 256 steps, every placement; ``--quick``: 64 x 64, the linearized update,
    every core)."""
    _one_device_per_core()
    worlds, rollout = (64, 64) if quick else (128, 256)
    updates = ("linearized",) if quick else ("resolve", "linearized")
    cpus = ("all",) if quick else ("all", "pinned", "phased", "split")
    unit, out = "us/world-step", []
    for env_name in ("landing", "pursuit_evasion"):
        results = []
        for kind, upd in [("mlp", "resolve")] + [("mpc", u) for u in updates]:
            for r in measure(env_name, kind, worlds, rollout, 1, None, upd, cpus, "model"):
                r.pop("_run")
                results.append(r)
        cost = {
            (r["actor"], r["mpc_update"], r["cpu"]): 1e6 * r["iteration_s"] / (worlds * rollout)
            for r in results
        }
        for cpu in cpus:
            mlp = cost["mlp", None, cpu]
            case = f"{env_name} {worlds} worlds x {rollout} steps, cpu {cpu}"
            if cpu == "all":
                out.append(Row("train", f"{case}, MLP", mlp, unit))
            else:
                out.append(
                    compared("train", f"{case}, MLP", mlp, unit, "the MLP on every core",
                             cost["mlp", None, "all"])
                )  # fmt: skip
            for upd in updates:
                out.append(
                    compared("train", f"{case}, MPC {upd}", cost["mpc", upd, cpu], unit,
                             f"the MLP (cpu {cpu})", mlp)
                )  # fmt: skip
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--worlds", type=int, default=128)
    parser.add_argument("--rollout", type=int, default=256)
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument(
        "--rounds",
        type=int,
        default=0,
        help="then time an iteration of every configuration per round, in turn, this many"
        " rounds; the ratios use their medians (0: the back-to-back timings)",
    )
    parser.add_argument("--envs", nargs="+", default=["landing", "pursuit_evasion"])
    parser.add_argument("--json", default=None, help="also write the results here")
    parser.add_argument(
        "--mpc-iterations",
        type=int,
        nargs="+",
        default=[None],
        help="MPC solver iteration bounds to measure (default: the solver's)",
    )
    parser.add_argument(
        "--mpc-update",
        nargs="+",
        default=["resolve", "linearized"],
        choices=["resolve", "linearized"],
        help="update modes of the MPC actor to measure",
    )
    parser.add_argument(
        "--mpc-hessian",
        nargs="+",
        default=["model"],
        choices=["model", "forward", "reverse", "stages"],
        help="how the MPC actors differentiate the exact Hessian (actor.mpc_hessian)",
    )
    parser.add_argument(
        "--cpu",
        nargs="+",
        default=["all", "pinned", "phased", "split"],
        choices=["all", "pinned", "phased", "split"],
        help="placements to measure: every phase on every core, on one core, the rollout on"
        " one core and the update on every core, or the rollout split by worlds over one"
        " device per core (marlmpc train's default)",
    )
    args = parser.parse_args()
    _one_device_per_core()
    results = []
    for env_name in args.envs:
        runs = [("mlp", None, "resolve", "forward")] + [
            ("mpc", it, upd, hess)
            for it in args.mpc_iterations
            for upd in args.mpc_update
            for hess in args.mpc_hessian
        ]
        start = len(results)
        for kind, its, upd, hess in runs:
            rs = measure(
                env_name, kind, args.worlds, args.rollout, args.repeats, its, upd, args.cpu, hess
            )
            for r in rs:
                r["mpc_iterations"] = its
                r["mpc_hessian"] = hess if kind == "mpc" else None
                results.append(r)
                label = (
                    kind
                    if kind == "mlp"
                    else f"mpc {upd} (iterations {its or 'default'}, {hess} Hessian)"
                )
                print(
                    f"{env_name:16s} {label}, cpu {r['cpu']}:"
                    f" {r['world_steps_per_s']:8.0f} world-steps/s"
                    f"  iteration {r['iteration_s']:6.2f} s = rollout {r['rollout_s']:6.2f}"
                    f" + update {r['update_s']:6.2f}"
                    f"  (MPC solves: rollout {r['mpc_in_rollout_s']:.2f},"
                    f" update {r['mpc_in_update_s']:.2f}; forward + sensitivities alone"
                    f" {r['sensitivities_s']:.2f})  compile {r['compile_s']:.0f} s",
                    flush=True,
                )
                if r["data_parallel_update_s"] is not None:
                    print(
                        f"{'':16s} update data parallel over the devices instead:"
                        f" {r['data_parallel_update_s']:.2f} s (on the first device:"
                        f" {r['update_s']:.2f} s)"
                    )
        ours = results[start:]
        key = "iteration_s"
        if args.rounds:
            interleave(ours, args.rounds)
            key = "iteration_interleaved_s"
            for r in ours:
                print(
                    f"{env_name:16s} {r['actor']} {r['mpc_update'] or ''} {r['mpc_hessian'] or ''}"
                    f" cpu {r['cpu']}: iteration {r[key]:.2f} s, median of {args.rounds}"
                    " interleaved rounds"
                )
        for cpu in args.cpu:
            mlp = next(r for r in ours if r["actor"] == "mlp" and r["cpu"] == cpu)
            for mpc in (r for r in ours if r["actor"] == "mpc" and r["cpu"] == cpu):
                ratio = mpc[key] / mlp[key]
                its = mpc["mpc_iterations"] or "default"
                print(
                    f"{env_name:16s} cpu {cpu}: MPC {mpc['mpc_update']} (iterations {its},"
                    f" {mpc['mpc_hessian']} Hessian) / MLP"
                    f" cost per world-step: {ratio:.1f}x (target <= 3x)"
                )
        for r in ours:
            if r["cpu"] != "all" and "all" in args.cpu:
                base = next(
                    b for b in ours
                    if b["cpu"] == "all"
                    and (b["actor"], b["mpc_update"], b["mpc_iterations"], b["mpc_hessian"])
                    == (r["actor"], r["mpc_update"], r["mpc_iterations"], r["mpc_hessian"])
                )  # fmt: skip
                print(
                    f"{env_name:16s} {r['actor']} {r['mpc_update'] or ''}: {r['cpu']} / all cores"
                    f" speed {base[key] / r[key]:.2f}x"
                )
        for r in ours:
            r.pop("_run")
    write_json(args.json, results)


if __name__ == "__main__":
    main()
