"""CasADi + IPOPT reference ("oracle") for the MPC tests: the identical RK4 single-shooting NLP.

The dynamics are re-written here in CasADi from the same equations and coefficients; the
parameter vector is p = [x0, yref (N*ny), W (N*ny), yref_N, W_N] (then the soft
constraints' parameters, if any). Soft constraints get explicit slack variables T (one a
stage, shared by its soft rows) after the controls, bounded to [0, soft_max], with the
penalty soft_penalty * sum(T).
"""

from __future__ import annotations

import casadi as cs
import numpy as np

from marlmpc.dynamics import quadrotor
from marlmpc.dynamics.mecanum import X3


def rover_f(x, u):
    th, vx, vy, om = x[2], x[3], x[4], x[5]
    return cs.vertcat(
        vx * cs.cos(th) - vy * cs.sin(th),
        vx * cs.sin(th) + vy * cs.cos(th),
        om,
        (u[0] - vx) / X3.tau,
        (u[1] - vy) / X3.tau,
        (u[2] - om) / X3.tau,
    )


def quadrotor_f(mass: float = quadrotor.NOMINAL_MASS_KG):
    p = quadrotor.so_rpy_params(mass)

    def f(x, u):
        r, pi, y = x[3], x[4], x[5]
        z_axis = cs.vertcat(
            cs.cos(y) * cs.sin(pi) * cs.cos(r) + cs.sin(y) * cs.sin(r),
            cs.sin(y) * cs.sin(pi) * cs.cos(r) - cs.cos(y) * cs.sin(r),
            cs.cos(pi) * cs.cos(r),
        )
        thrust = p.acc_coef + p.cmd_f_coef * u[3]
        acc = thrust / p.mass * z_axis - cs.vertcat(0, 0, p.gravity)
        ang = cs.vertcat(
            *[
                p.rpy_coef[i] * x[3 + i] + p.rpy_rates_coef[i] * x[9 + i] + p.cmd_rpy_coef[i] * u[i]
                for i in range(3)
            ]
        )
        return cs.vertcat(x[6:9], x[9:12], acc, ang)

    return f


class Oracle:
    """IPOPT (tol 1e-10, no bound relaxation) on the condensed NLP of an OCP."""

    def __init__(self, ocp, f_cs, h_cs=None, soft_cs=None):
        nx, nu, N, dt = ocp.nx, ocp.nu, ocp.horizon, ocp.dt
        ny = nx + nu
        ns = ocp.n_soft if soft_cs is not None else 0
        self.ocp = ocp
        U = cs.SX.sym("U", N * nu)
        T = cs.SX.sym("T", N if ns else 0)
        P = cs.SX.sym("P", nx + 2 * N * ny + 2 * nx + (ocp.n_soft_params if ns else 0))
        x = P[:nx]
        yref = cs.reshape(P[nx : nx + N * ny], ny, N)
        W = cs.reshape(P[nx + N * ny : nx + 2 * N * ny], ny, N)
        yref_N = P[nx + 2 * N * ny : 2 * nx + 2 * N * ny]
        W_N = P[2 * nx + 2 * N * ny : 3 * nx + 2 * N * ny]
        hp = P[3 * nx + 2 * N * ny :]
        J = ocp.soft_penalty * cs.sum1(T) if ns else 0
        g, lbg, ubg = [], [], []
        for k in range(N):
            u = U[k * nu : (k + 1) * nu]
            y = cs.vertcat(x, u)
            J += 0.5 * cs.sum1(W[:, k] * (y - yref[:, k]) ** 2)
            if ocp.C is not None:
                g.append(cs.mtimes(cs.DM(ocp.C), x) + cs.mtimes(cs.DM(ocp.D), u))
                lbg += list(ocp.lg)
                ubg += list(ocp.ug)
            if h_cs is not None:
                hk = h_cs(x, u)
                g.append(hk)
                lbg += [-np.inf] * hk.shape[0]
                ubg += [0.0] * hk.shape[0]
            k1 = f_cs(x, u)
            k2 = f_cs(x + 0.5 * dt * k1, u)
            k3 = f_cs(x + 0.5 * dt * k2, u)
            k4 = f_cs(x + dt * k3, u)
            x_next = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
            if ns:
                g.append(soft_cs(x, x_next, u, hp, k) - T[k])
                lbg += [-np.inf] * ns
                ubg += [0.0] * ns
            x = x_next
        J += 0.5 * cs.sum1(W_N * (x - yref_N) ** 2)
        G = cs.vertcat(*g) if g else cs.SX(0, 1)
        opts = {
            "ipopt.tol": 1e-10,
            "ipopt.print_level": 0,
            "print_time": 0,
            "ipopt.bound_relax_factor": 0.0,
            "ipopt.max_iter": 500,
        }
        X = cs.vertcat(U, T)
        self.solver = cs.nlpsol("oracle", "ipopt", {"x": X, "p": P, "f": J, "g": G}, opts)
        n_t = N if ns else 0
        self.lbx = np.concatenate([np.tile(ocp.u_lower, N), np.zeros(n_t)])
        self.ubx = np.concatenate([np.tile(ocp.u_upper, N), np.full(n_t, ocp.soft_max)])
        self.lbg, self.ubg = np.asarray(lbg), np.asarray(ubg)
        self.g_fn = cs.Function("g", [X, P], [G])
        self.n_u, self.last_slacks = N * nu, np.zeros(n_t)

    @staticmethod
    def pack(x0, yref, W, yref_N, W_N, hp=None) -> np.ndarray:
        """p from one problem's x0 (nx,), yref/W (N, ny), yref_N/W_N (nx,) and the soft
        constraints' parameters hp."""
        parts = [x0, yref.reshape(-1), W.reshape(-1), yref_N, W_N]
        return np.concatenate(parts + ([] if hp is None else [np.asarray(hp).reshape(-1)]))

    def solve(self, p: np.ndarray, u0: np.ndarray | None = None):
        """(controls (N, nu), success, constraint values (m,), active-set signature (bool));
        the slacks of the soft constraints are kept in ``last_slacks``."""
        x_init = (self.lbx + self.ubx) / 2
        if u0 is not None:
            x_init[: self.n_u] = np.asarray(u0).reshape(-1)[: self.n_u]
            x_init[self.n_u :] = self.last_slacks
        r = self.solver(x0=x_init, p=p, lbx=self.lbx, ubx=self.ubx, lbg=self.lbg, ubg=self.ubg)
        ok = self.solver.stats()["success"]
        xs = np.asarray(r["x"]).reshape(-1)
        g = np.asarray(self.g_fn(xs, p)).reshape(-1)
        lam = np.concatenate(
            [np.asarray(r["lam_x"]).reshape(-1), np.asarray(r["lam_g"]).reshape(-1)]
        )
        slack = np.concatenate([xs - self.lbx, self.ubx - xs, g - self.lbg, self.ubg - g])
        # Dual and primal activity: at degenerate points (a constraint at its bound with a
        # zero multiplier) either one alone misses a change of the active set.
        active = np.concatenate([np.abs(lam) > 1e-7, slack < 1e-9])
        if u0 is None:
            self.last_slacks = xs[self.n_u :]
        return xs[: self.n_u].reshape(self.ocp.horizon, self.ocp.nu), ok, g, active

    def violation(self, u: np.ndarray, p: np.ndarray) -> float:
        """Largest bound or constraint violation of controls u (N, nu) (hard constraints)."""
        u = np.asarray(u, np.float64).reshape(-1)
        g = np.asarray(self.g_fn(u, p)).reshape(-1)
        parts = [self.lbx - u, u - self.ubx]
        if g.size:
            parts += [self.lbg - g, g - self.ubg]
        return float(max(0.0, np.max(np.concatenate(parts))))


def safe_quadrotor_actor(task: str, agent: str, n_worlds: int, level: int):
    """(env, the agent's ``safe`` constraint set, its quadrotor MPC actor with that set) of a
    registered task at a level."""
    from marlmpc.envs import make
    from marlmpc.policies.mpc_actor import make_mpc_actor

    env = make(task, n_worlds=n_worlds, level=level)
    spec = env.specs[agent]
    cons = spec.mpc_constraints["safe"]
    actor = make_mpc_actor(spec.obs_dim, "quadrotor", spec.action_low, spec.action_high,
                           constraints=cons)  # fmt: skip
    return env, cons, actor


def random_problems(kind: str, rng: np.random.Generator, count: int, horizon: int = 2):
    """Random problems (x0, yref, W, yref_N, W_N) as float64 arrays with a batch axis `count`.

    x0 is spread over the operating range, the state references lie around x0, the input
    references reach ~1.4x beyond the bounds (so many problems have active constraints) and
    the weights are log-uniform in [1e-2, 1e2].
    """
    if kind == "rover":
        nx, nu = 6, 3
        x0 = rng.uniform(-1, 1, (count, nx)) * np.array([1, 1, np.pi, 0.8, 0.8, 3.0])
        u_span = np.array([1.4, 1.4, 7.0])
        u_mid = np.zeros(nu)
        x_noise = np.array([0.3, 0.3, 0.5, 0.5, 0.5, 2.0])
    elif kind == "quadrotor":
        nx, nu = 12, 4
        scale = np.array([1, 1, 1, 0.3, 0.3, 1.0, 1, 1, 1, 1, 1, 1])
        x0 = rng.uniform(-1, 1, (count, nx)) * scale
        hover = quadrotor.hover_thrust(quadrotor.so_rpy_params())
        u_span = np.array([0.75, 0.75, 3.5, 0.45])
        u_mid = np.array([0, 0, 0, hover])
        x_noise = np.array([0.25, 0.25, 0.25, 0.2, 0.2, 0.5, 0.5, 0.5, 0.5, 1, 1, 1])
    else:
        raise ValueError(kind)
    ny = nx + nu
    xr = x0[:, None, :] + rng.normal(size=(count, horizon, nx)) * x_noise
    ur = u_mid + rng.uniform(-1, 1, (count, horizon, nu)) * u_span
    yref = np.concatenate([xr, ur], axis=2)
    W = 10.0 ** rng.uniform(-2, 2, (count, horizon, ny))
    yref_N = x0 + rng.normal(size=(count, nx)) * x_noise
    W_N = 10.0 ** rng.uniform(-2, 2, (count, nx))
    return x0, yref, W, yref_N, W_N


def implicit_jacobian(ocp, problems, constraint_params=None) -> np.ndarray:
    """d u0 / d p of our solver in float64, (count, nu, p.size), p ordered as Oracle.pack
    without the soft constraints' parameters (``constraint_params`` (count, k): held
    fixed, not differentiated)."""
    import jax
    import jax.numpy as jnp

    from marlmpc.mpc import LSCost, solve

    def u0(x0, hp, *cost):
        return solve(ocp, x0, LSCost(*cost), constraint_params=hp).u[..., 0, :]

    count = problems[0].shape[0]
    with jax.enable_x64(True):
        args = [jnp.asarray(a, jnp.float64) for a in problems]
        hp = None if constraint_params is None else jnp.asarray(constraint_params, jnp.float64)
        jac = jax.jit(
            jax.vmap(
                jax.jacrev(u0, argnums=(0, 2, 3, 4, 5)),
                in_axes=(0, 0 if hp is not None else None, 0, 0, 0, 0),
            )
        )(args[0], hp, *args[1:])
        return np.concatenate([np.asarray(j).reshape(count, ocp.nu, -1) for j in jac], axis=2)


def finite_difference_error(
    oracle: Oracle,
    problems,
    J: np.ndarray,
    check_base=None,
    constraint_params=None,
    directions: int | None = None,
    seed: int = 0,
):
    """(worst |J - FD|, entries compared, entries skipped) against central differences of IPOPT.

    ``directions``: None differences every parameter (the full Jacobian, one column at a
    time); k differences each problem along k random directions instead, comparing J d with
    the directional difference (each direction's entries scaled like a column's step, so a
    direction is as sensitive as a column; cheap: 2 k IPOPT solves a problem, not 2 per
    parameter). Entries whose active set changes within the step (or whose one-sided slopes
    differ by more than 1e-4: a kink) are skipped. ``check_base(g)`` may assert on each base
    solution's constraint values. ``constraint_params`` (count, k), the soft constraints'
    parameters, are appended to each problem's p and not perturbed.
    """
    rng = np.random.default_rng(seed)
    worst, compared, skipped = 0.0, 0, 0
    for i in range(J.shape[0]):
        hp = None if constraint_params is None else constraint_params[i]
        p = Oracle.pack(*[a[i] for a in problems], hp)
        u_base, _, g, act = oracle.solve(p)
        if check_base is not None:
            check_base(g)
        n = J.shape[2]  # J's columns: p without the appended hp
        if directions is None:
            steps = [np.eye(len(p))[j] * 1e-5 * max(1.0, abs(p[j])) for j in range(n)]
        else:
            steps = []
            for _ in range(directions):
                z = rng.normal(size=n)
                d = np.zeros(len(p))
                d[:n] = z / np.linalg.norm(z) * 1e-5 * np.maximum(1.0, np.abs(p[:n]))
                steps.append(d)
        for step in steps:
            h = float(np.linalg.norm(step[:n] / np.maximum(1.0, np.abs(p[:n])))) * 1e5
            up, _, _, act_p = oracle.solve(p + step, u_base)
            um, _, _, act_m = oracle.solve(p - step, u_base)
            forward, backward = up[0] - u_base[0], u_base[0] - um[0]
            changed = not (np.array_equal(act, act_p) and np.array_equal(act, act_m))
            scale = float(np.abs(step).max()) / h  # the largest entry's step, as a column's
            if changed or np.abs(forward - backward).max() / scale > 1e-4:
                skipped += 1
                continue
            compared += 1
            slope = 0.5 * (forward + backward) / scale
            worst = max(worst, np.abs(slope - J[i] @ step[:n] / scale).max())
    return worst, compared, skipped


def soft_solves_against_ipopt(actor, oracle: Oracle, problems, params, row: int, n_rows: int):
    """Solve ``problems`` (x0, yref, W, yref_N, W_N; float64) with the soft constraints'
    ``params`` by the actor's OCP at its solver settings and by IPOPT; returns (problems
    where soft row ``row`` of ``n_rows`` a stage binds in IPOPT's solution, the largest
    |u0 - u0_IPOPT| over our converged solves, how many converged)."""
    import jax
    import jax.numpy as jnp

    from marlmpc.mpc import LSCost, solve

    with jax.enable_x64(True):
        run = jax.jit(
            lambda x, c, p: solve(actor.ocp, x, c, settings=actor.settings, constraint_params=p)
        )
        sol = run(jnp.asarray(problems[0]), LSCost(*map(jnp.asarray, problems[1:])), params)
        sol = jax.tree.map(np.asarray, sol)
    binding, worst, compared = 0, 0.0, 0
    for i in range(len(params)):
        u_ref, ok, g, _ = oracle.solve(Oracle.pack(*[a[i] for a in problems], params[i]))
        assert ok
        binding += int(oracle.last_slacks.max() > 1e-6 or np.any(np.abs(g[row::n_rows]) < 1e-6))
        if sol.converged[i]:
            compared += 1
            worst = max(worst, np.abs(sol.u[i, 0] - u_ref[0]).max())
    return binding, worst, compared
