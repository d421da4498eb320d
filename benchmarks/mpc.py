"""MPC layer speed next to a 2x256 MLP actor, measured in the same process.

For both models, batch 1 / 256 / 4096 (``--quick``: 1 and 256), float32 and float64:
forward (solve, first control) and forward+backward (gradient of a scalar of u0 with
respect to every cost field and x0) times, the MLP's at the same batch and dtype, their
ratios and the JIT compile times. Run with ``python benchmarks/mpc.py`` or, in the suite,
``python benchmarks/run.py --only mpc``. ``--tail 16 32`` instead compares the forward
solve with each ``SolverSettings.tail`` against none (iterates and speed); ``--iteration``
times one interior-point iteration against its model evaluation.
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np
from row import Row, compared

from marlmpc.dynamics import quadrotor
from marlmpc.mpc import LSCost, quadrotor_ocp, rover_ocp, solve

OBS_DIM = 64
# "wall" (perf_counter) or "cpu" (process time, all threads: robust on a shared machine).
CLOCK = "wall"


def _problems(kind: str, batch: int, dtype):
    rng = np.random.default_rng(0)
    if kind == "rover":
        ocp, u_mid, u_span = rover_ocp(), np.zeros(3), np.array([1.4, 1.4, 7.0])
    else:
        hover = quadrotor.hover_thrust(quadrotor.so_rpy_params())
        ocp, u_mid, u_span = (
            quadrotor_ocp(),
            np.array([0, 0, 0, hover]),
            np.array([0.7, 0.7, 3, 0.4]),
        )
    nx, nu, N = ocp.nx, ocp.nu, ocp.horizon
    x0 = rng.uniform(-0.5, 0.5, (batch, nx))
    xr = x0[:, None] + rng.normal(size=(batch, N, nx)) * 0.2
    ur = u_mid + rng.uniform(-1, 1, (batch, N, nu)) * u_span
    yref = np.concatenate([xr, ur], axis=2)
    W = 10.0 ** rng.uniform(-2, 2, (batch, N, nx + nu))
    cost = LSCost(
        jnp.asarray(yref, dtype),
        jnp.asarray(W, dtype),
        jnp.asarray(x0 + 0.1, dtype),
        jnp.asarray(10.0 ** rng.uniform(-2, 2, (batch, nx)), dtype),
    )
    return ocp, jnp.asarray(x0, dtype), cost


def _mlp(batch: int, nu: int, dtype):
    rng = np.random.default_rng(1)
    sizes = [OBS_DIM, 256, 256, nu]
    params = [
        (jnp.asarray(rng.normal(size=(a, b)) / np.sqrt(a), dtype), jnp.zeros(b, dtype))
        for a, b in zip(sizes[:-1], sizes[1:], strict=True)
    ]
    obs = jnp.asarray(rng.normal(size=(batch, OBS_DIM)), dtype)

    def forward(p, o):
        for i, (w, b) in enumerate(p):
            o = o @ w + b
            if i < len(p) - 1:
                o = jax.nn.relu(o)
        return o

    return forward, params, obs


def _time(fn, *args, repeats: int) -> tuple[float, float]:
    """(compile + first call s, median call ms) on the clock chosen by ``CLOCK``."""
    start = time.perf_counter()
    jax.block_until_ready(fn(*args))
    compile_s = time.perf_counter() - start
    clock = time.process_time if CLOCK == "cpu" else time.perf_counter
    times = []
    for _ in range(repeats):
        start = clock()
        jax.block_until_ready(fn(*args))
        times.append(clock() - start)
    return compile_s, 1e3 * float(np.median(times))


def bench(kind: str, batch: int, dtype_name: str, repeats: int) -> dict:
    with jax.enable_x64(dtype_name == "float64"):
        dtype = jnp.dtype(dtype_name)
        ocp, x0, cost = _problems(kind, batch, dtype)
        fwd = jax.jit(lambda x, c: solve(ocp, x, c).u[:, 0])
        grad = jax.jit(
            jax.grad(lambda c, x: jnp.sum(solve(ocp, x, c).u[:, 0] ** 2), argnums=(0, 1))
        )
        mlp, params, obs = _mlp(batch, ocp.nu, dtype)
        mlp_fwd = jax.jit(mlp)
        mlp_grad = jax.jit(jax.grad(lambda p, o: jnp.sum(mlp(p, o) ** 2)))
        c_f, t_f = _time(fwd, x0, cost, repeats=repeats)
        c_b, t_b = _time(grad, cost, x0, repeats=repeats)
        _, m_f = _time(mlp_fwd, params, obs, repeats=repeats)
        _, m_b = _time(mlp_grad, params, obs, repeats=repeats)
        conv = float(jnp.mean(solve(ocp, x0, cost).converged))
    return dict(
        kind=kind,
        batch=batch,
        dtype=dtype_name,
        fwd=t_f,
        fwdbwd=t_b,
        mlp_fwd=m_f,
        mlp_fwdbwd=m_b,
        compile_fwd=c_f,
        compile_fwdbwd=c_b,
        converged=conv,
    )


def bench_tail(kind: str, batch: int, tails: list[int | None], repeats: int) -> list[dict]:
    """Forward solve (float32) with each ``SolverSettings.tail``, against none: ms and
    whether every problem took the same iterations to the same controls."""
    from marlmpc.mpc.ocp import SolverSettings

    ocp, x0, cost = _problems(kind, batch, jnp.float32)
    rows, base = [], None
    for tail in [None, *tails]:
        settings = SolverSettings(tail=tail)
        fn = jax.jit(lambda x, c, settings=settings: solve(ocp, x, c, settings=settings))
        _, ms = _time(lambda x, c, fn=fn: fn(x, c).u, x0, cost, repeats=repeats)
        sol = fn(x0, cost)
        base = sol if base is None else base
        rows.append(dict(
            kind=kind, batch=batch, tail=tail, fwd=ms,
            same_iterations=bool(jnp.all(sol.iterations == base.iterations)),
            max_du=float(jnp.max(jnp.abs(sol.u - base.u))),
            mean_iterations=float(jnp.mean(base.iterations)),
            max_iterations=int(jnp.max(base.iterations)),
        ))  # fmt: skip
    return rows


def main_iteration(repeats: int, batches=(32, 128, 256)) -> None:
    """One interior-point iteration against its model evaluation (the linearization of the
    dynamics), quadrotor at the paper's N = 2, dt 0.02 s, float32: the slope of 1 vs 11
    fixed iterations, and the model alone."""
    from marlmpc.mpc import condense, interior_point
    from marlmpc.mpc.ocp import SolverSettings

    print("quadrotor N = 2, float32: ms per interior-point iteration and per model evaluation")
    ocp = quadrotor_ocp(horizon=2, dt=0.02)
    for batch in batches:
        _, x0, cost = _problems("quadrotor", batch, jnp.float32)
        p = condense.Params(x0, cost.yref[:, :2], cost.W[:, :2], cost.yref_N, cost.W_N)
        v0 = jnp.zeros((batch, ocp.n_controls), jnp.float32)
        ms = {}
        for k in (1, 11):  # tol 0: exactly k iterations
            st = SolverSettings(iterations=k, tol=0.0, step_tol=0.0, tail=None)
            fn = jax.jit(lambda v, p, st=st: interior_point.run(ocp, v, p, st)[0].v)
            ms[k] = _time(fn, v0, p, repeats=repeats)[1]
        ones = jnp.ones((batch,), jnp.float32)
        model = jax.jit(lambda v, p, ones=ones: interior_point.model(ocp, v, p, ones)[1])
        m = _time(model, v0, p, repeats=repeats)[1]
        per = (ms[11] - ms[1]) / 10
        print(f"batch {batch:>4}: iteration {per:.3f} ms, model {m:.3f} ms ({m / per:.0%})")


def main_tail(tails: list[int | None], repeats: int, batches=(128, 256)) -> list[dict]:
    print("forward solve, float32: SolverSettings.tail vs none (the whole batch iterates)")
    print(f"{'model':<10}{'batch':>6}{'tail':>6}{'fwd ms':>9}{'speed-up':>9}{'same its':>9}"
          f"{'max |du|':>10}{'its mean/max':>14}")  # fmt: skip
    rows = []
    for kind in ("rover", "quadrotor"):
        for batch in batches:
            rs = bench_tail(kind, batch, tails, repeats)
            rows += rs
            for r in rs:
                print(
                    f"{kind:<10}{batch:>6}{str(r['tail']):>6}{r['fwd']:>9.3f}"
                    f"{rs[0]['fwd'] / r['fwd']:>8.2f}x{str(r['same_iterations']):>9}"
                    f"{r['max_du']:>10.1e}{r['mean_iterations']:>8.1f}/{r['max_iterations']}",
                    flush=True,
                )
    return rows


def main(quick: bool = False, repeats: int = 20, clock: str = "wall") -> list[dict]:
    """Run the benchmark and print its table (times on ``clock``); returns the rows."""
    global CLOCK
    CLOCK = clock
    print(f"times: median ms on the {clock} clock")
    batches = (1, 256) if quick else (1, 256, 4096)
    header = (
        f"{'model':<10}{'batch':>6} {'dtype':<8}{'fwd ms':>9}{'f+b ms':>9}{'MLP fwd':>9}"
        f"{'MLP f+b':>9}{'fwd x':>8}{'f+b x':>8}{'fwd/agent ms':>13}{'jit fwd s':>10}"
        f"{'jit f+b s':>10}{'conv':>6}"
    )
    print(header)
    rows = []
    for kind in ("rover", "quadrotor"):
        for dtype in ("float32", "float64"):
            for batch in batches:
                r = bench(kind, batch, dtype, repeats if batch < 4096 else max(3, repeats // 5))
                rows.append(r)
                print(
                    f"{kind:<10}{batch:>6} {dtype:<8}{r['fwd']:>9.3f}{r['fwdbwd']:>9.3f}"
                    f"{r['mlp_fwd']:>9.3f}{r['mlp_fwdbwd']:>9.3f}{r['fwd'] / r['mlp_fwd']:>8.1f}"
                    f"{r['fwdbwd'] / r['mlp_fwdbwd']:>8.1f}{r['fwd'] / batch:>13.4f}"
                    f"{r['compile_fwd']:>10.1f}{r['compile_fwdbwd']:>10.1f}{r['converged']:>6.2f}",
                    flush=True,
                )
    return rows


def rows(quick: bool = False, repeats: int = 20) -> list[Row]:
    """The suite's rows (``benchmarks/run.py``): per model, dtype and batch (``--quick``: 1
    and 256; else also 4096), the forward and forward + backward times against the MLP's,
    the MLP's own, and the compile times."""
    out = []
    for kind in ("rover", "quadrotor"):
        for dtype in ("float32", "float64"):
            for batch in (1, 256) if quick else (1, 256, 4096):
                r = bench(kind, batch, dtype, repeats if batch < 4096 else max(3, repeats // 5))
                case = f"{kind} N=2 batch {batch} {dtype}"
                for program, key in (("forward", "fwd"), ("forward+backward", "fwdbwd")):
                    mlp = r[f"mlp_{key}"]
                    out.append(compared("mpc", f"{case} {program}", r[key], "ms", "the MLP", mlp))
                    out.append(Row("mpc", f"{case} MLP {program}", mlp, "ms"))
                    out.append(Row("mpc", f"{case} {program} compile", r[f"compile_{key}"], "s"))
    return out


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="skip batch 4096")
    parser.add_argument("--repeats", type=int, default=20, help="timed calls per entry")
    parser.add_argument(
        "--clock",
        choices=("wall", "cpu"),
        default="wall",
        help="wall time, or process CPU time (summed over threads; use on a shared machine)",
    )
    parser.add_argument(
        "--iteration", action="store_true", help="only time an iteration against its model"
    )
    parser.add_argument(
        "--tail",
        nargs="+",
        type=int,
        default=None,
        help="only compare these SolverSettings.tail values with none (batches 128, 256)",
    )
    args = parser.parse_args()
    CLOCK = args.clock
    if args.iteration:
        main_iteration(args.repeats)
    elif args.tail:
        main_tail(args.tail, args.repeats)
    else:
        main(quick=args.quick, repeats=args.repeats, clock=args.clock)
