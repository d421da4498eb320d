"""Forward-over-forward against reverse-over-reverse exact Lagrangian Hessians (``OCP.hessian``).

For each model, at the rollout's batch (float32, the random problems of
``benchmarks/mpc.py``), in one process with the modes' calls interleaved: the Hessian
alone (``condense.lagrangian_hessian`` vmapped over the batch), and the forward solve plus
the ``nu`` adjoints of the first control's sensitivity to the cost (what a linearized
MPC actor computes at every rollout step, ``MPCActor.act_with_sensitivity``), warm-started
from the solution; their compile times; and the largest difference between the modes'
Hessians and sensitivities and those of the first mode.
``python benchmarks/mpc_hessian.py [--batch 256 --repeats 30] [--models quadrotor]
[--modes reverse mixed]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import time

import jax
import jax.numpy as jnp
import mpc as bench_mpc
import numpy as np
from row import Row, compared

from marlmpc.mpc import condense, solve
from marlmpc.mpc.ocp import HESSIAN_MODES


def _params(ocp, x0, cost, batch):
    N, ny = ocp.horizon, ocp.nx + ocp.nu
    return condense.Params(
        x0=x0,
        yref=jnp.broadcast_to(cost.yref, (batch, N, ny)),
        W=jnp.broadcast_to(cost.W, (batch, N, ny)),
        yref_N=cost.yref_N,
        W_N=cost.W_N,
    )


def _programs(ocp, x0, cost, warm):
    """(Hessian alone, forward + sensitivity) jitted for this OCP, with their arguments."""
    batch = x0.shape[0]
    params = _params(ocp, x0, cost, batch)
    center, half = condense.scaling(ocp, x0.dtype)
    v = jnp.clip((warm.reshape(batch, -1) - center) / half, -0.99, 0.99)
    scale = jnp.ones((batch,), x0.dtype)
    z = jnp.full((batch, condense.n_general(ocp)), 0.1, x0.dtype)
    hess = jax.jit(jax.vmap(functools.partial(condense.lagrangian_hessian, ocp)))

    def sensitivity(x0, cost, warm):
        mean, vjp = jax.vjp(lambda c: solve(ocp, x0, c, init=warm).u[:, 0, :], cost)
        basis = jnp.eye(ocp.nu, dtype=mean.dtype)
        rows = jax.vmap(lambda e: vjp(jnp.broadcast_to(e, mean.shape))[0])(basis)
        return mean, rows.W

    return (hess, (v, params, scale, z)), (jax.jit(sensitivity), (x0, cost, warm))


def compare(kind: str, batch: int, repeats: int, modes: tuple[str, ...] = HESSIAN_MODES) -> dict:
    base, x0, cost = bench_mpc._problems(kind, batch, jnp.float32)
    warm = solve(base, x0, cost).u
    out: dict = {"model": kind, "batch": batch}
    programs, values = {}, {}
    for mode in modes:
        ocp = dataclasses.replace(base, hessian=mode)
        hess, sens = _programs(ocp, x0, cost, warm)
        for name, (fn, args) in (("hessian", hess), ("forward_sensitivity", sens)):
            start = time.perf_counter()
            values[mode, name] = jax.block_until_ready(fn(*args))
            out[f"{name}_{mode}_compile_s"] = time.perf_counter() - start
            programs[mode, name] = (fn, args)
    for name in ("hessian", "forward_sensitivity"):
        times = {mode: [] for mode in modes}
        for _ in range(repeats):  # interleaved, so that a change of machine load hits all
            for mode in modes:
                fn, args = programs[mode, name]
                start = time.perf_counter()
                jax.block_until_ready(fn(*args))
                times[mode].append(time.perf_counter() - start)
        a = jax.tree.leaves(values[modes[0], name])
        scale = max(float(jnp.max(jnp.abs(x))) for x in a)
        for mode in modes:
            out[f"{name}_{mode}_ms"] = 1e3 * float(np.median(times[mode]))
            b = jax.tree.leaves(values[mode, name])
            diff = max(float(jnp.max(jnp.abs(x - y))) for x, y in zip(a, b, strict=True))
            out[f"{name}_{mode}_max_rel_diff"] = diff / scale
    return out


def rows(quick: bool = False) -> list[Row]:
    """The suite's rows (``benchmarks/run.py``): per model (``--quick``: the quadrotor) and
    program, each mode's time against the first mode's, batch 256."""
    out, first = [], HESSIAN_MODES[0]
    for kind in ("quadrotor",) if quick else ("quadrotor", "rover"):
        r = compare(kind, 256, 10 if quick else 30)
        for name in ("hessian", "forward_sensitivity"):
            base = r[f"{name}_{first}_ms"]
            for mode in HESSIAN_MODES:
                case = f"{kind} batch 256 {name} {mode}"
                ms = r[f"{name}_{mode}_ms"]
                if mode == first:
                    out.append(Row("mpc_hessian", case, ms, "ms"))
                else:
                    out.append(compared("mpc_hessian", case, ms, "ms", f"the {first} mode", base))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=256)
    parser.add_argument("--repeats", type=int, default=30)
    parser.add_argument("--models", nargs="+", default=["quadrotor", "rover"])
    parser.add_argument("--modes", nargs="+", default=list(HESSIAN_MODES), choices=HESSIAN_MODES)
    args = parser.parse_args()
    print(f"batch {args.batch}, float32, medians of {args.repeats} interleaved calls")
    first = args.modes[0]
    for kind in args.models:
        r = compare(kind, args.batch, args.repeats, tuple(args.modes))
        for name in ("hessian", "forward_sensitivity"):
            for mode in args.modes:
                ms = r[f"{name}_{mode}_ms"]
                print(
                    f"{kind:>9} {name:>19} {mode:>8}: {ms:8.2f} ms"
                    f" ({first} / {mode} {r[f'{name}_{first}_ms'] / ms:.2f}x);"
                    f" compile {r[f'{name}_{mode}_compile_s']:.1f} s;"
                    f" max rel diff to {first} {r[f'{name}_{mode}_max_rel_diff']:.1e}",
                    flush=True,
                )


if __name__ == "__main__":
    main()
