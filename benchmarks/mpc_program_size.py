"""Size and compile time of the MPC's jitted programs: StableHLO ops, trace and compile s.

For the production OCPs (quadrotor and rover, N = 2, batch 64, float32) and the rover with
a nonlinear disk constraint (N = 5, batch 8, float64, as ``tests/test_mpc_constraints.py``):
the forward solve and the Jacobian of the first control (``jax.jacrev``, the backward pass).
Op counts are deterministic; times are one cold compile each (no persistent cache), so
compare two versions of the code run one after the other on the same idle core::

    JAX_ENABLE_COMPILATION_CACHE=false taskset -c 1 python benchmarks/mpc_program_size.py
"""

from __future__ import annotations

import argparse
import re
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from row import Row, compared

from marlmpc.mpc import LSCost, quadrotor_ocp, rover_ocp, solve


def _disk_case():
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    import test_mpc_constraints as t

    return t._ocp(), [np.asarray(a) for a in t._problems(8, seed=5)], jnp.float64


def _production_case(make):
    ocp = make()
    ny, batch = ocp.nx + ocp.nu, 64
    mid = 0.5 * (ocp.u_upper + ocp.u_lower)
    yref = np.zeros((batch, ocp.horizon, ny))
    yref[..., ocp.nx :] = mid
    problems = [
        np.zeros((batch, ocp.nx)),
        yref,
        np.ones((batch, ocp.horizon, ny)),
        np.zeros((batch, ocp.nx)),
        np.ones((batch, ocp.nx)),
    ]
    return ocp, problems, jnp.float32


def _measure(fn, args) -> dict:
    tic = time.perf_counter()
    lowered = jax.jit(fn).lower(*args)
    traced = time.perf_counter() - tic
    ops = len(re.findall(r"= \"?stablehlo\.", lowered.as_text()))
    tic = time.perf_counter()
    lowered.compile()
    return {"ops": ops, "trace_s": traced, "compile_s": time.perf_counter() - tic}


MAKERS = {
    "quadrotor": lambda: _production_case(quadrotor_ocp),
    "rover": lambda: _production_case(rover_ocp),
    "rover_disk": _disk_case,
}


def measure_case(case: str) -> dict[str, dict]:
    """{program: {ops, trace_s, compile_s}} of the forward solve and its Jacobian."""
    ocp, problems, dtype = MAKERS[case]()

    def u0(x0, *cost, ocp=ocp):
        return solve(ocp, x0, LSCost(*cost)).u[..., 0, :]

    with jax.enable_x64(dtype == jnp.float64):
        xs = [jnp.asarray(a, dtype) for a in problems]
        programs = {
            "forward": jax.vmap(u0),
            "jacobian": jax.vmap(jax.jacrev(u0, argnums=(0, 1, 2, 3, 4))),
        }
        return {name: _measure(fn, xs) for name, fn in programs.items()}


def rows(quick: bool = False) -> list[Row]:
    """The suite's rows (``benchmarks/run.py``): per case (``--quick``: the quadrotor), the
    Jacobian's ops and compile time against the forward solve's, XLA's optimizations off
    (as the tests compile)."""
    jax.config.update("jax_disable_most_optimizations", True)
    out = []
    for case in ("quadrotor",) if quick else tuple(MAKERS):
        r = measure_case(case)
        fwd, jac = r["forward"], r["jacobian"]
        out.append(Row("mpc_program_size", f"{case} forward", fwd["ops"], "ops"))
        out.append(
            compared("mpc_program_size", f"{case} jacobian", jac["ops"], "ops",
                     "the forward solve", fwd["ops"])
        )  # fmt: skip
        out.append(Row("mpc_program_size", f"{case} forward compile", fwd["compile_s"], "s"))
        out.append(
            compared("mpc_program_size", f"{case} jacobian compile", jac["compile_s"], "s",
                     "the forward solve", fwd["compile_s"])
        )  # fmt: skip
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", nargs="+", default=list(MAKERS))
    parser.add_argument("--optimized", action="store_true", help="XLA optimizations on")
    args = parser.parse_args()
    jax.config.update("jax_disable_most_optimizations", not args.optimized)
    print(f"{'case':<12}{'program':<10}{'ops':>8}{'trace s':>9}{'compile s':>11}")
    for case in args.cases:
        for name, r in measure_case(case).items():
            print(
                f"{case:<12}{name:<10}{r['ops']:>8}{r['trace_s']:>9.1f}{r['compile_s']:>11.1f}",
                flush=True,
            )


if __name__ == "__main__":
    main()
