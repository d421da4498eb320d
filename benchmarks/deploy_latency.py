"""Per-agent batch-1 inference latency of exported policies (``marlmpc export``) against the
run's own jitted deterministic policy, in one process.

For each agent: ``--calls`` consecutive calls on recorded observations of one world (an
episode of the run's deterministic policy), the memory (MPC warm start) carried from call to
call as in flight, each timed to its result (``block_until_ready``); median and p99 in ms.
The baseline is ``jax.jit`` of the same actor call through the training code (learners),
batch 1, warm start carried.

Run: ``python benchmarks/deploy_latency.py RUN... [--calls 2000 --json OUT]`` (a run
directory or pretrained/<name>; the export is written to a temporary folder).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from marlmpc.deploy.export import export_run
from marlmpc.deploy.runtime import load
from marlmpc.eval.episodes import learned_controller
from marlmpc.eval.runs import eval_env, load_run
from marlmpc.policies import distributions


def recorded_inputs(run, steps: int):
    """{agent: (obs (T, obs_dim), mpc_x0 (T, nx))} of one world under the run's policy."""
    env = eval_env(run.config, 1, run.level)
    controller = learned_controller(env, run.learners)
    act, step = jax.jit(controller.act), jax.jit(env.step)
    obs, state = jax.jit(env.reset)(jax.random.key(0))
    memory = controller.init_memory(1)
    rec = {a: ([], []) for a in env.agents}
    for t in range(steps):
        x0 = env.mpc_state(state)
        for a in env.agents:
            rec[a][0].append(np.asarray(obs[a][0]))
            rec[a][1].append(np.asarray(x0[a][0]))
        actions, memory = act(run.params, obs, state, memory)
        obs, state, *_ = step(jax.random.key(t), state, actions)
    return {a: (np.stack(o), np.stack(x)) for a, (o, x) in rec.items()}


def timed(call, inputs, memory, calls: int) -> np.ndarray:
    """Seconds of each of ``calls`` calls ``call(obs, x0, memory) -> (..., memory)``."""
    obs, x0 = inputs
    out = call(obs[0], x0[0], memory)  # compile and warm up
    jax.block_until_ready(out)
    times = np.empty(calls)
    for i in range(calls):
        k = i % len(obs)
        tic = time.perf_counter()
        out = call(obs[k], x0[k], memory)
        jax.block_until_ready(out)
        times[i] = time.perf_counter() - tic
        memory = out[-1]
    return times


def baseline_call(run, group: str):
    """The run's own batch-1 deterministic actor (training code: normalization statistics,
    actor call, ``record``), jitted."""
    actor, params = run.learners.actors[group], run.params[group]

    @jax.jit
    def call(obs, x0, memory):
        x = obs[None]
        if "obs_norm" in params:
            x = params["obs_norm"].standardize(x)
        out = actor(params["actor"], x, x0[None], memory)
        action = jnp.clip(distributions.sample(out, None, True), -1.0, 1.0)
        return action, actor.record(out.warm, action)

    return call, actor.cold_start(1)


def main() -> None:
    from train import write_json  # this folder's training benchmark

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+")
    parser.add_argument("--calls", type=int, default=2000)
    parser.add_argument("--steps", type=int, default=200, help="recorded steps (cycled)")
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    rows = []
    for path in args.runs:
        run = load_run(Path(path))
        inputs = recorded_inputs(run, args.steps)
        with tempfile.TemporaryDirectory() as tmp:
            policy = load(export_run(run, Path(tmp) / "artifact"))
            for agent in policy.agents:
                group = policy.group_of(agent)
                base, cold = baseline_call(run, group)
                t_base = timed(base, inputs[agent], cold, args.calls)
                t_exp = timed(
                    lambda o, x, m, a=agent, p=policy: p.act(a, o, x, m),
                    inputs[agent],
                    policy.initial_memory(agent),
                    args.calls,
                )
                row = {
                    "run": path,
                    "agent": agent,
                    "actor": policy.card["groups"][group]["actor"]["kind"],
                    "calls": args.calls,
                    "exported_median_ms": 1e3 * float(np.median(t_exp)),
                    "exported_p99_ms": 1e3 * float(np.percentile(t_exp, 99)),
                    "jitted_median_ms": 1e3 * float(np.median(t_base)),
                    "jitted_p99_ms": 1e3 * float(np.percentile(t_base, 99)),
                }
                rows.append(row)
                print(
                    f"{path} {agent:9s} {row['actor']}: exported median"
                    f" {row['exported_median_ms']:.3f} ms, p99 {row['exported_p99_ms']:.3f} ms;"
                    f" jitted (training code) median {row['jitted_median_ms']:.3f} ms, p99"
                    f" {row['jitted_p99_ms']:.3f} ms",
                    flush=True,
                )
    write_json(args.json, rows)


if __name__ == "__main__":
    main()
