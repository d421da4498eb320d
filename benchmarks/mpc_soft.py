"""What soft state constraints cost the MPC layer: the quadrotor MPC at the paper's size
(N = 2, dt = 20 ms), batch 256, float32, forward and forward + backward, without and with
the constraints a pursuit-evasion evader would carry (a teammate-separation barrier with the
teammate at constant velocity, and the geofence 0.5 <= z <= 2 m, |x|, |y| <= 5 m on the
predicted positions: 7 soft rows a stage), in one process.

    python benchmarks/mpc_soft.py [--repeats 20] [--json PATH]

Same problems both ways (``benchmarks/mpc.py``'s random quadrotor problems, spread so that
some teammates come within the separation); ratios are with / without.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time

import jax
import jax.numpy as jnp
import numpy as np
from mpc import _problems
from row import Row, compared

from marlmpc.mpc import SolverSettings, solve

SEPARATION_M = 0.3  # evader-evader collision distance of the paper's level 10 is 0.2 m
GAMMA = 0.5
FENCE = (5.0, 0.5, 2.0)  # |x|, |y| <= 5 m; 0.5 <= z <= 2 m


def evader_constraints(x, x_next, u, p, k, dt=0.02):
    """(7,) soft rows, feasible <= 0: the separation barrier from the teammate at p[:3]
    moving at p[3:6] (constant velocity, stage k), then the geofence on x_{k+1}."""
    mate = lambda j: p[:3] + (j * dt) * p[3:6]  # noqa: E731
    h = lambda s, j: jnp.sum((s[:3] - mate(j)) ** 2) - SEPARATION_M**2  # noqa: E731
    barrier = (1 - GAMMA) * h(x, k) - h(x_next, k + 1)
    xy, lo, hi = FENCE
    pos = x_next[:3]
    fence = jnp.stack(
        [pos[0] - xy, -xy - pos[0], pos[1] - xy, -xy - pos[1], lo - pos[2], pos[2] - hi]
    )
    return jnp.concatenate([barrier[None], fence])


def _timed(fn, args, repeats: int) -> float:
    jax.block_until_ready(fn(*args))
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - t)
    return float(np.median(times))


def hessian_cost(soft, x0, cost, hp, repeats: int) -> dict:
    """The exact Lagrangian Hessian of the backward pass: over every variable (controls and
    slacks) against the controls' block alone (``condense.lagrangian_hessian``; the
    slacks' rows and columns are zero), at random iterates, in one process."""
    import functools

    from marlmpc.mpc import condense

    params, v = _iterates(soft, x0, cost, hp)
    batch, m = x0.shape[0], condense.n_general(soft)
    rng = np.random.default_rng(1)
    c = jnp.ones((batch,), jnp.float32)
    z = jnp.asarray(rng.uniform(0, 1, (batch, m)), jnp.float32)
    full = jax.jit(jax.vmap(jax.jacfwd(jax.jacfwd(functools.partial(condense.lagrangian, soft)))))
    block = jax.jit(jax.vmap(functools.partial(condense.lagrangian_hessian, soft)))
    a, b = full(v, params, c, z), block(v, params, c, z)
    diff = float(jnp.max(jnp.abs(0.5 * (a + jnp.swapaxes(a, 1, 2)) - b)))
    t_full = _timed(full, (v, params, c, z), repeats)
    t_block = _timed(block, (v, params, c, z), repeats)
    return {"full_s": t_full, "block_s": t_block, "ratio": t_full / t_block, "max_diff": diff}


def linearization_cost(soft, x0, cost, hp, repeats: int) -> dict:
    """The Gauss-Newton model's linearization: forward-mode over every variable (controls
    and slacks) against the controls alone with the slacks' constant columns
    (``condense.gauss_newton``), at random iterates, in one process."""
    from marlmpc.mpc import condense

    params, v = _iterates(soft, x0, cost, hp)

    def outputs(w, p):
        u = condense.controls(soft, w)
        xs = condense.rollout(soft, p.x0, u)
        g = condense.general_constraints(soft, xs, u, condense.slacks(soft, w), p.hp)
        return jnp.concatenate([xs[1:].reshape(-1), g])

    every = jax.jit(jax.vmap(jax.jacfwd(outputs)))
    controls = jax.jit(jax.vmap(lambda w, p: condense.gauss_newton(soft, w, p)[3]))
    n_x = soft.horizon * soft.nx
    diff = float(jnp.max(jnp.abs(every(v, params)[:, n_x:] - controls(v, params))))
    t_every = _timed(every, (v, params), repeats)
    t_model = _timed(controls, (v, params), repeats)
    return {"every_variable_s": t_every, "gauss_newton_model_s": t_model, "max_diff": diff}


def _iterates(soft, x0, cost, hp):
    """Params of the batch and random scaled iterates v (B, n) of the soft problem."""
    from marlmpc.mpc import condense

    batch, N, ny = x0.shape[0], soft.horizon, soft.nx + soft.nu
    params = condense.Params(
        x0=x0,
        yref=jnp.broadcast_to(cost.yref, (batch, N, ny)),
        W=jnp.broadcast_to(cost.W, (batch, N, ny)),
        yref_N=jnp.broadcast_to(cost.yref_N, (batch, soft.nx)),
        W_N=jnp.broadcast_to(cost.W_N, (batch, soft.nx)),
        hp=hp,
    )
    rng = np.random.default_rng(0)
    v = jnp.asarray(rng.uniform(-0.5, 0.5, (batch, soft.n_vars)), jnp.float32)
    return params, v


def main(repeats: int = 20, batch: int = 256) -> dict:
    ocp, x0, cost = _problems("quadrotor", batch, jnp.float32)
    x0 = x0.at[:, 2].set(1.0)  # inside the fence's height band
    soft = dataclasses.replace(ocp, soft=evader_constraints, n_soft_params=6)
    rng = np.random.default_rng(2)
    mate = np.asarray(x0[:, :3]) + rng.normal(size=(batch, 3)) * 0.3
    hp = jnp.asarray(np.concatenate([mate, rng.normal(size=(batch, 3)) * 0.5], 1), jnp.float32)

    gn = SolverSettings(exact_curvature=False)

    def forward(o, p, s=None):
        return lambda x, c: solve(o, x, c, constraint_params=p, settings=s).u[:, 0]

    def backward(o, p, s=None):
        def loss(x, c):
            return jnp.sum(solve(o, x, c, constraint_params=p, settings=s).u[:, 0] ** 2)

        return jax.grad(loss, argnums=(0, 1))

    out = {"batch": batch, "repeats": repeats, "soft_rows_per_stage": soft.n_soft}
    for name, make in (("forward", forward), ("forward_backward", backward)):
        plain = _timed(jax.jit(make(ocp, None)), (x0, cost), repeats)
        with_soft = _timed(jax.jit(make(soft, hp)), (x0, cost), repeats)
        with_gn = _timed(jax.jit(make(soft, hp, gn)), (x0, cost), repeats)
        out[name] = {
            "plain_s": plain,
            "soft_s": with_soft,
            "ratio": with_soft / plain,
            "soft_gauss_newton_s": with_gn,
            "ratio_gauss_newton": with_gn / plain,
        }
    sol = jax.jit(lambda x, c: solve(soft, x, c, constraint_params=hp))(x0, cost)
    out["converged"] = float(jnp.mean(sol.converged))
    out["violated"] = float(jnp.mean(sol.soft_violation > 1e-4))
    out["median_iterations"] = float(jnp.median(sol.iterations))
    sol_gn = jax.jit(lambda x, c: solve(soft, x, c, constraint_params=hp, settings=gn))(x0, cost)
    out["gauss_newton"] = {
        "converged": float(jnp.mean(sol_gn.converged)),
        "median_iterations": float(jnp.median(sol_gn.iterations)),
        "max_iterations": int(jnp.max(sol_gn.iterations)),
        "max_control_difference": float(jnp.max(jnp.abs(sol_gn.u - sol.u))),
    }
    out["hessian"] = hessian_cost(soft, x0, cost, hp, repeats)
    out["linearization"] = linearization_cost(soft, x0, cost, hp, repeats)
    plain_sol = jax.jit(lambda x, c: solve(ocp, x, c))(x0, cost)
    out["median_iterations_plain"] = float(jnp.median(plain_sol.iterations))
    return out


def rows(quick: bool = False) -> list[Row]:
    """The suite's rows (``benchmarks/run.py``): forward and forward + backward with the soft
    constraints (exact curvature and Gauss-Newton) against without, and the two backward
    pieces against their cheaper forms (medians of 5 calls with ``--quick``, else 20)."""
    r = main(5 if quick else 20)
    case = f"quadrotor N=2 batch {r['batch']} float32"
    out = []
    for program in ("forward", "forward_backward"):
        p = r[program]
        name = program.replace("_", "+")
        out.append(Row("mpc_soft", f"{case} {name} plain", 1e3 * p["plain_s"], "ms"))
        for label, key in (("soft", "soft_s"), ("soft, Gauss-Newton", "soft_gauss_newton_s")):
            out.append(
                compared(
                    "mpc_soft", f"{case} {name} {label}", 1e3 * p[key], "ms",
                    "the plain MPC", 1e3 * p["plain_s"],
                )
            )  # fmt: skip
    h, lin = r["hessian"], r["linearization"]
    out.append(
        compared(
            "mpc_soft", f"{case} Hessian over every variable", 1e3 * h["full_s"], "ms",
            "the controls' block", 1e3 * h["block_s"],
        )
    )  # fmt: skip
    out.append(
        compared(
            "mpc_soft", f"{case} linearization over every variable",
            1e3 * lin["every_variable_s"], "ms", "the Gauss-Newton model",
            1e3 * lin["gauss_newton_model_s"],
        )
    )  # fmt: skip
    return out


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    result = main(args.repeats)
    print(json.dumps(result, indent=2))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=2)
