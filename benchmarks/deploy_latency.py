"""Per-agent batch-1 inference latency of exported policies (``marlmpc export``) against the
run's own jitted deterministic policy, in one process.

For each agent: ``--calls`` consecutive calls on recorded observations of one world (an
episode of the run's deterministic policy), the memory (MPC warm start) carried from call to
call as in flight, each timed to its result (``block_until_ready``); median and p99 in ms.
The baseline is ``jax.jit`` of the same actor call through the training code (learners),
batch 1, warm start carried.

Run: ``python benchmarks/deploy_latency.py RUN... [--calls 2000 --json OUT --breakdown]`` (a
run directory, pretrained/<name> or a shipped policy's name; the export is written to a
temporary folder; ``--breakdown`` also times the parts of each MPC actor's call,
``breakdown``).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from row import Row, compared

from marlmpc.deploy.export import export_run
from marlmpc.deploy.runtime import load
from marlmpc.eval.episodes import learned_controller
from marlmpc.eval.runs import eval_env, load_run
from marlmpc.mpc import solve as mpc_solve
from marlmpc.policies import distributions
from marlmpc.resources import resolve_run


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


def breakdown(run, group: str, inputs, calls: int) -> dict:
    """Medians (ms) of the parts of the run's batch-1 MPC actor call, each jitted alone on
    the recorded inputs: the call itself, the dispatch floor (a jitted call returning its
    inputs' sum and the memory), the planner (normalization, network, cost and warm start)
    and the MPC solve from the planner's outputs (warm start carried), with the solve's
    mean iterations (plain MPC actors, with or without delay compensation)."""
    actor, params = run.learners.actors[group], run.params[group]
    ocp, settings = actor.ocp, actor.settings
    if actor.adaptation is not None or actor.constraints is not None:
        return {"skipped": "actors with thrust adaptation or state constraints"}

    @jax.jit
    def planner(obs, x0, memory):
        x = obs[None]
        if "obs_norm" in params:
            x = params["obs_norm"].standardize(x)
        raw = actor.outputs(params["actor"], x)
        start = actor.predicted_state(x0[None].astype(raw.dtype), memory)
        cost = actor.cost(raw, start)
        u_ref = jnp.clip(cost.yref[..., ocp.nx :], ocp.u_lower, ocp.u_upper)
        init = jnp.where(memory["ok"][:, None, None], memory["u"].astype(start.dtype), u_ref)
        return start, cost, init, memory

    solve = jax.jit(lambda x0, cost, init: mpc_solve(ocp, x0, cost, init=init, settings=settings))
    obs, x0 = inputs
    memory, problems, iterations = actor.cold_start(1), [], []
    for k in range(len(obs)):
        start, cost, init, _ = planner(obs[k], x0[k], memory)
        sol = solve(start, cost, init)
        problems.append((start, cost, init))
        iterations.append(int(sol.iterations[0]))
        memory = {**memory, "u": sol.u, "ok": jnp.ones_like(memory["ok"])}
    full, cold = baseline_call(run, group)
    floor = jax.jit(lambda o, x, m: (o.sum() + x.sum(), m))
    times = {
        "call": timed(full, inputs, cold, calls),
        "dispatch_floor": timed(floor, inputs, cold, calls),
        "planner": timed(planner, inputs, cold, calls),
    }
    jax.block_until_ready(solve(*problems[0]))
    t_solve = np.empty(calls)
    for i in range(calls):
        tic = time.perf_counter()
        jax.block_until_ready(solve(*problems[i % len(problems)]).u)
        t_solve[i] = time.perf_counter() - tic
    times["solve"] = t_solve
    out = {f"{k}_median_ms": 1e3 * float(np.median(t)) for k, t in times.items()}
    out["solve_mean_iterations"] = float(np.mean(iterations))
    return out


def measure(path: str, calls: int, steps: int, with_breakdown: bool = False) -> list[dict]:
    """One row per agent of run ``path``: median and p99 ms of the exported program and of
    the jitted training code (``breakdown`` of MPC agents too, if asked); printed."""
    run = load_run(resolve_run(path))
    inputs = recorded_inputs(run, steps)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        policy = load(export_run(run, Path(tmp) / "artifact"))
        for agent in policy.agents:
            group = policy.group_of(agent)
            base, cold = baseline_call(run, group)
            t_base = timed(base, inputs[agent], cold, calls)
            t_exp = timed(
                lambda o, x, m, a=agent, p=policy: p.act(a, o, x, m),
                inputs[agent],
                policy.initial_memory(agent),
                calls,
            )
            row = {
                "run": path,
                "agent": agent,
                "actor": policy.card["groups"][group]["actor"]["kind"],
                "calls": calls,
                "exported_median_ms": 1e3 * float(np.median(t_exp)),
                "exported_p99_ms": 1e3 * float(np.percentile(t_exp, 99)),
                "jitted_median_ms": 1e3 * float(np.median(t_base)),
                "jitted_p99_ms": 1e3 * float(np.percentile(t_base, 99)),
            }
            if with_breakdown and row["actor"] == "mpc":
                row["breakdown"] = breakdown(run, group, inputs[agent], calls)
                print(f"{path} {agent:9s} parts:", row["breakdown"], flush=True)
            rows.append(row)
            print(
                f"{path} {agent:9s} {row['actor']}: exported median"
                f" {row['exported_median_ms']:.3f} ms, p99 {row['exported_p99_ms']:.3f} ms;"
                f" jitted (training code) median {row['jitted_median_ms']:.3f} ms, p99"
                f" {row['jitted_p99_ms']:.3f} ms",
                flush=True,
            )
    return rows


SUITE_RUNS = ("landing_mpc_robust", "pe_mpc_256x2", "landing_mlp_256x2")
"""The shipped policies the suite times (``docs/deploying.md``'s table)."""


def rows(quick: bool = False) -> list[Row]:
    """The suite's rows (``benchmarks/run.py``): per agent of the shipped policies in
    ``SUITE_RUNS`` (``--quick``: ``pe_mpc_256x2`` alone, 200 calls; else 2000), the exported
    program's median and p99 against the jitted training code's."""
    out = []
    for name in SUITE_RUNS[1:2] if quick else SUITE_RUNS:
        for r in measure(name, 200 if quick else 2000, 50 if quick else 200):
            case = f"{name} {r['agent']} ({r['actor']}) batch 1"
            for stat in ("median", "p99"):
                jitted = r[f"jitted_{stat}_ms"]
                out.append(Row("deploy_latency", f"{case} jitted {stat}", jitted, "ms"))
                out.append(
                    compared("deploy_latency", f"{case} exported {stat}",
                             r[f"exported_{stat}_ms"], "ms", "the jitted training code", jitted)
                )  # fmt: skip
    return out


def main() -> None:
    from train import write_json  # this folder's training benchmark

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+")
    parser.add_argument("--calls", type=int, default=2000)
    parser.add_argument("--steps", type=int, default=200, help="recorded steps (cycled)")
    parser.add_argument("--json", default=None)
    parser.add_argument(
        "--breakdown",
        action="store_true",
        help="also time the parts of each MPC actor's call (dispatch, planner, solve)",
    )
    args = parser.parse_args()
    rows = []
    for path in args.runs:
        rows += measure(path, args.calls, args.steps, args.breakdown)
    write_json(args.json, rows)


if __name__ == "__main__":
    main()
