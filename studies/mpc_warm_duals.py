"""Would warm-starting the slacks and multipliers across rollout steps save iterations?

The MPC actors warm-start each solve's controls from the previous step's solution; the
interior point's slacks and multipliers start cold (``interior_point.start``: slacks
max(-g, 0.1), multipliers one). This records the solver inputs of ``--steps`` consecutive
rollout steps of a run's checkpoint, then re-solves every step t + 1 from step t's
solution (as the rollout does) with the duals cold, and with step t's duals floored at
``delta`` (the usual interior-point warm start: pushed off the boundary). It prints the
iterations per solve (mean, the batch's slowest per call, p90), the largest control
difference and the converged share. Measurement only: the library does not warm-start
duals (docs/results/training_cost.md says why). Run:
``python studies/mpc_warm_duals.py RUN [--steps 40 --deltas 0.001 0.01 0.1 1]``.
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
    parser.add_argument("--steps", type=int, default=40)
    parser.add_argument("--skip", type=int, default=10, help="first steps left out")
    parser.add_argument("--deltas", type=float, nargs="+", default=[1e-3, 1e-2, 1e-1, 1.0])
    args = parser.parse_args()

    import marlmpc.policies.mpc_actor as mpc_actor
    from marlmpc.mappo import checkpoint
    from marlmpc.mappo.rollout import rollout
    from marlmpc.mappo.run import load_run_config, make_env
    from marlmpc.mappo.trainer import MAPPO
    from marlmpc.mpc import condense
    from marlmpc.mpc import interior_point as ip
    from marlmpc.mpc.ocp import SolverSettings

    inputs, ocps, solve = [], [], mpc_actor.solve

    def recording(ocp, x0, cost, init=None, settings=None):
        ocps.append(ocp)
        leaves = (x0, cost.yref, cost.W, cost.yref_N, cost.W_N, init)
        jax.debug.callback(lambda *a: inputs.append([np.asarray(t) for t in a]), *leaves)
        return solve(ocp, x0, cost, init=init, settings=settings)

    mpc_actor.solve = recording
    config = load_run_config(args.run)
    env = make_env(config)
    algo = MAPPO(env, config)
    state, _ = checkpoint.load(args.run, algo.init())
    if len(algo.learners.names) != 1:
        raise SystemExit("this measurement takes runs with one policy group (pursuit-evasion)")
    scales = {n: (s.mean, s.std) for n, s in state.value_stats.items()}
    roll = jax.jit(
        lambda p, c, k: rollout(env, algo.learners, p, scales, c, k, args.steps)[1].reward
    )
    jax.block_until_ready(roll(state.params, state.carry, jax.random.key(1)))

    ocp, settings = ocps[0], SolverSettings(tail=None)
    center, half = condense.scaling(ocp, jnp.float32)
    cold_start, duals = ip.start, {}

    def start(ocp_, v0, params):  # the solver's start, with the duals given if any
        it, scale, m0 = cold_start(ocp_, v0, params)
        if duals:
            d = duals["delta"]
            it = it.replace(s=jnp.maximum(duals["s"], d), z=jnp.maximum(duals["z"], d))
        return it, scale, m0

    ip.start = start

    def solve_warm(v0, params, s, z, delta):
        duals.update(s=s, z=z, delta=delta)
        try:
            return ip.run(ocp, v0, params, settings)[0]
        finally:
            duals.clear()

    cold = jax.jit(lambda v0, p: ip.run(ocp, v0, p, settings)[0])
    warm = jax.jit(solve_warm)

    def problem(rec):
        x0, yref, W, yref_n, W_n, init = rec
        B, N = x0.shape[0], ocp.horizon
        stage = lambda a: jnp.broadcast_to(jnp.asarray(a), (B, N, a.shape[-1]))  # noqa: E731
        params = condense.Params(jnp.asarray(x0), stage(yref), stage(W), jnp.asarray(yref_n),
                                 jnp.asarray(W_n))  # fmt: skip
        v0 = jnp.clip((jnp.asarray(init).reshape(B, -1) - center) / half, -0.99, 0.99)
        return params, v0

    rows: dict[str, list] = {}
    for t in range(args.skip, len(inputs) - 1):
        (pa, va), (pb, _) = problem(inputs[t]), problem(inputs[t + 1])
        first = cold(va, pa)
        # Step t + 1 starts from step t's controls, as the actor's warm start does.
        v0 = jnp.clip(jnp.clip(first.v, -1.0, 1.0), -0.99, 0.99)
        base = cold(v0, pb)
        rows.setdefault("cold", []).append((np.asarray(base.iterations), 0.0, 1.0))
        for d in args.deltas:
            it = warm(v0, pb, first.s, first.z, jnp.float32(d))
            du = float(jnp.max(jnp.abs(jnp.clip(it.v, -1, 1) - jnp.clip(base.v, -1, 1))))
            rows.setdefault(f"warm, delta {d:g}", []).append(
                (np.asarray(it.iterations), du, float(jnp.mean(it.done)))
            )
    print(f"{len(inputs) - 1 - args.skip} steps x {inputs[0][0].shape[0]} problems")
    for name, rs in rows.items():
        its = np.stack([r[0] for r in rs])
        print(
            f"duals {name:16s}: iterations mean {its.mean():.2f}, slowest per call"
            f" {its.max(axis=1).mean():.2f}, p90 {np.percentile(its, 90):.0f};"
            f" max |dv| vs cold {max(r[1] for r in rs):.1e}; converged >="
            f" {min(r[2] for r in rs):.3f}"
        )


if __name__ == "__main__":
    main()
