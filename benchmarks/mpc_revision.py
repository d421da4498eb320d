"""The forward solve of this checkout's MPC solver against a git revision's, in one process.

``marlmpc/mpc/interior_point.py`` and ``marlmpc/mpc/condense.py`` (the model: RK4
rollout, its Jacobian and the Gauss-Newton arrays) as they were at ``--baseline`` are
loaded as second modules, the old interior point calling the old condense (``--old``
picks which of the two come from the revision; linalg and the OCP are this checkout's),
and both ``run`` the same batched problems (``benchmarks/mpc.py``'s random problems of
each model, float32) from the same start: cold (the references' controls, as ``solve``
starts without a warm start) and warm (the converged controls perturbed by 1 % of the
box, as a rollout's next step starts). Calls of the two alternate; per setting the median
time of each, their ratio, the iterations and the largest difference of the solutions.
``python benchmarks/mpc_revision.py --baseline REV [--old condense --batch 256 1
--repeats 30 --json OUT]``.
"""

from __future__ import annotations

import argparse
import importlib.util
import subprocess
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import mpc as bench_mpc
import numpy as np
from row import Row, compared
from train import write_json

from marlmpc.mpc import condense, interior_point
from marlmpc.mpc.ocp import SolverSettings

ROOT = Path(__file__).resolve().parents[1]


def module_at(rev: str | None, name: str):
    """``marlmpc.mpc.<name>`` as of git revision ``rev`` (None: this checkout's file), as a
    module of its own."""
    path = f"marlmpc/mpc/{name}.py"
    if rev is None:
        text = (ROOT / path).read_text()
    else:
        src = subprocess.run(
            ["git", "show", f"{rev}:{path}"], cwd=ROOT, capture_output=True, text=True
        )
        if src.returncode != 0:
            raise SystemExit(f"no {path} at revision {rev!r}: {src.stderr.strip()}")
        text = src.stdout
    spec = importlib.util.spec_from_loader(f"{name}_{rev or 'checkout'}", loader=None)
    module = importlib.util.module_from_spec(spec)
    exec(compile(text, f"{rev or 'checkout'}:{path}", "exec"), module.__dict__)
    return module


def solver_at(rev: str, old: list[str]):
    """An interior point made of revision ``rev``'s modules named in ``old``
    ("interior_point", "condense") and this checkout's others."""
    ip = module_at(rev if "interior_point" in old else None, "interior_point")
    if "condense" in old:
        ip.condense = module_at(rev, "condense")
    return ip


def _start(ocp, x0, cost, u):
    """(v0, Params) of B problems started from controls u (B, N, nu)."""
    batch = x0.shape[0]
    N, ny = ocp.horizon, ocp.nx + ocp.nu
    params = condense.Params(
        x0=x0,
        yref=jnp.broadcast_to(cost.yref, (batch, N, ny)),
        W=jnp.broadcast_to(cost.W, (batch, N, ny)),
        yref_N=cost.yref_N,
        W_N=cost.W_N,
    )
    center, half = condense.scaling(ocp, x0.dtype)
    return jnp.clip((u.reshape(batch, -1) - center) / half, -0.99, 0.99), params


def compare(kind: str, batch: int, repeats: int, old) -> list[dict]:
    ocp, x0, cost = bench_mpc._problems(kind, batch, jnp.float32)
    settings = SolverSettings()
    runs = {
        "baseline": jax.jit(lambda v, p: old.run(ocp, v, p, settings)[0]),
        "this checkout": jax.jit(lambda v, p: interior_point.run(ocp, v, p, settings)[0]),
    }
    u_ref = jnp.clip(cost.yref[..., ocp.nx :], ocp.u_lower, ocp.u_upper)
    v_cold, params = _start(ocp, x0, cost, u_ref)
    solved = runs["this checkout"](v_cold, params).v
    center, half = condense.scaling(ocp, x0.dtype)
    u_sol = (center + half * solved).reshape(u_ref.shape)
    box = jnp.asarray(ocp.u_upper) - jnp.asarray(ocp.u_lower)
    noise = jax.random.uniform(jax.random.key(0), u_sol.shape, minval=-0.01, maxval=0.01) * box
    v_warm, _ = _start(ocp, x0, cost, u_sol + noise)
    rows = []
    for start, v0 in (("cold", v_cold), ("warm", v_warm)):
        times = {name: [] for name in runs}
        outs = {name: jax.block_until_ready(fn(v0, params)) for name, fn in runs.items()}
        for _ in range(repeats):
            for name, fn in runs.items():
                tic = time.perf_counter()
                jax.block_until_ready(fn(v0, params))
                times[name].append(time.perf_counter() - tic)
        base, new = (1e3 * float(np.median(times[n])) for n in runs)
        row = {
            "model": kind,
            "batch": batch,
            "start": start,
            "baseline_ms": base,
            "this_checkout_ms": new,
            "speedup": base / new,
            "mean_iterations": float(jnp.mean(outs["this checkout"].iterations)),
            "iterations_equal": bool(
                jnp.all(outs["baseline"].iterations == outs["this checkout"].iterations)
            ),
            "max_abs_dv": float(jnp.max(jnp.abs(outs["baseline"].v - outs["this checkout"].v))),
        }
        rows.append(row)
        print(
            f"{kind:9s} batch {batch:4d} {start}: baseline {base:8.3f} ms, this checkout"
            f" {new:8.3f} ms ({row['speedup']:.2f}x); {row['mean_iterations']:.2f} iterations"
            f" (equal: {row['iterations_equal']}), largest |dv| {row['max_abs_dv']:.1e}",
            flush=True,
        )
    return rows


def rows(quick: bool = False, baseline: str = "HEAD") -> list[Row]:
    """The suite's rows (``benchmarks/run.py``): per model, batch (``--quick``: 256) and
    start, this checkout's forward solve against ``baseline``'s (default: the last commit,
    so the suite shows what uncommitted solver changes do; 1.00x when there are none)."""
    old = solver_at(baseline, ["interior_point", "condense"])
    out = []
    for kind in ("quadrotor", "rover"):
        for batch in (256,) if quick else (256, 1):
            for r in compare(kind, batch, 10 if quick else 30, old):
                out.append(
                    compared(
                        "mpc_revision", f"{kind} batch {batch} {r['start']} start",
                        r["this_checkout_ms"], "ms", f"git {baseline}'s solver", r["baseline_ms"],
                    )
                )  # fmt: skip
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", required=True, help="git revision to compare against")
    parser.add_argument("--models", nargs="+", default=["quadrotor", "rover"])
    parser.add_argument("--batch", type=int, nargs="+", default=[256, 1])
    parser.add_argument("--repeats", type=int, default=30)
    parser.add_argument(
        "--old",
        nargs="+",
        default=["interior_point", "condense"],
        choices=["interior_point", "condense"],
        help="the modules taken from the baseline revision",
    )
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    old = solver_at(args.baseline, args.old)
    rows = []
    for kind in args.models:
        for batch in args.batch:
            rows += compare(kind, batch, args.repeats, old)
    write_json(args.json, rows)


if __name__ == "__main__":
    main()
