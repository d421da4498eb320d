"""RK4 discretization and the condensed (single-shooting) problem of one OCP instance.

Everything here acts on one problem (no batch axis) and is vmapped by the callers. The
decision variable is the scaled vector v (n = N (nu + ns),): the controls, U = center +
half * v[:N nu], then the soft constraints' slacks (one a stage), t = soft_max (v[N nu:] +
1) / 2, so the input box and the slack bounds 0 <= t <= soft_max become -1 <= v <= 1 for
every entry.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from marlmpc.mpc.ocp import OCP


@struct.dataclass
class Params:
    """One problem's data, stage-wise, in the solver dtype.

    Attributes:
        x0: (nx,) initial state.
        yref: (N, ny) stage references of [x, u].
        W: (N, ny) stage weights.
        yref_N: (nx,) terminal reference.
        W_N: (nx,) terminal weights.
        hp: (n_soft_params,) parameters of the soft constraints, or None without them.
    """

    x0: jax.Array
    yref: jax.Array
    W: jax.Array
    yref_N: jax.Array
    W_N: jax.Array
    hp: jax.Array | None = None


def _rk4(f, h: float, x: jax.Array) -> jax.Array:
    """One RK4 step of x' = f(x, j) over h, j = 0..3 the stage: (nx,) -> (nx,)."""
    k1 = f(x, 0)
    k2 = f(x + 0.5 * h * k1, 1)
    k3 = f(x + 0.5 * h * k2, 2)
    k4 = f(x + h * k3, 3)
    return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def rk4_step(ocp: OCP, x: jax.Array, u: jax.Array) -> jax.Array:
    """One RK4 step of ocp.dynamics over ocp.dt: (nx,), (nu,) -> (nx,)."""
    return _rk4(lambda xi, _: ocp.dynamics(xi, u), ocp.dt, x)


def rollout(ocp: OCP, x0: jax.Array, u: jax.Array) -> jax.Array:
    """States (N+1, nx) from x0 (nx,) under controls u (N, nu)."""
    xs = [x0]
    for k in range(ocp.horizon):
        xs.append(rk4_step(ocp, xs[-1], u[k]))
    return jnp.stack(xs)


def staged_rollout(
    ocp: OCP, x0: jax.Array, u: jax.Array, delta: jax.Array
) -> tuple[jax.Array, jax.Array]:
    """``rollout`` with every evaluation of the dynamics exposed: (states (N+1, nx), the
    state each of the 4 N evaluations of f reads (4 N, nx)), from x0 (nx,), u (N, nu) and
    delta (4 N, nx) added to those evaluations' outputs (zero: the rollout itself)."""
    xs, inputs = [x0], []

    def stage(k):
        def f(xi, j):
            inputs.append(xi)
            return ocp.dynamics(xi, u[k]) + delta[4 * k + j]

        return f

    for k in range(ocp.horizon):
        xs.append(_rk4(stage(k), ocp.dt, xs[-1]))
    return jnp.stack(xs), jnp.stack(inputs)


def scaling(ocp: OCP, dtype) -> tuple[jax.Array, jax.Array]:
    """(center, half), each (n,): U_flat = center + half * v maps the box onto [-1, 1]^n."""
    center = np.tile(0.5 * (ocp.u_upper + ocp.u_lower), ocp.horizon)
    half = np.tile(0.5 * (ocp.u_upper - ocp.u_lower), ocp.horizon)
    return jnp.asarray(center, dtype), jnp.asarray(half, dtype)


def controls(ocp: OCP, v: jax.Array) -> jax.Array:
    """Controls (N, nu) from the scaled vector v (n,)."""
    center, half = scaling(ocp, v.dtype)
    return (center + half * v[: ocp.n_controls]).reshape(ocp.horizon, ocp.nu)


def slacks(ocp: OCP, v: jax.Array) -> jax.Array:
    """Slacks t (N, 1) of the soft constraints, one a stage, from the scaled vector v (n,)."""
    t = 0.5 * ocp.soft_max * (v[ocp.n_controls :] + 1.0)
    return t.reshape(ocp.horizon, -1)


def slack_init(ocp: OCP, batch: int, dtype) -> jax.Array:
    """Scaled starting slacks (batch, N ns): t at 5 % of ``soft_max``."""
    return jnp.full((batch, ocp.n_vars - ocp.n_controls), -0.9, dtype)


def _linear_rows(ocp: OCP) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Finite one-sided rows a x + b u <= c of lg <= C x + D u <= ug, each row normalized."""
    if ocp.C is None:
        return np.zeros((0, ocp.nx)), np.zeros((0, ocp.nu)), np.zeros(0), np.zeros(0)
    up = np.isfinite(ocp.ug)
    lo = np.isfinite(ocp.lg)
    a = np.concatenate([ocp.C[up], -ocp.C[lo]])
    b = np.concatenate([ocp.D[up], -ocp.D[lo]])
    c = np.concatenate([ocp.ug[up], -ocp.lg[lo]])
    norm = np.linalg.norm(np.concatenate([a, b], axis=1), axis=1)
    norm = np.where(norm > 0, norm, 1.0)
    return a / norm[:, None], b / norm[:, None], c / norm, norm


def n_general(ocp: OCP) -> int:
    """Number of general (non-box) inequality rows over the horizon."""
    nlin = _linear_rows(ocp)[0].shape[0]
    nh = 0
    if ocp.h is not None:
        probe = jax.eval_shape(ocp.h, jnp.zeros(ocp.nx), jnp.zeros(ocp.nu))
        if len(probe.shape) != 1:
            raise ValueError(f"h(x, u) must return a vector (nh,), got shape {probe.shape}")
        nh = probe.shape[0]
    return ocp.horizon * (nlin + nh + ocp.n_soft)


def general_constraints(
    ocp: OCP, xs: jax.Array, u: jax.Array, t: jax.Array | None = None, hp: jax.Array | None = None
) -> jax.Array:
    """General inequality values (m,), feasible where <= 0, from xs (N+1, nx), u (N, nu),
    the slacks t (N, 1) and parameters hp (n_soft_params,) of the soft rows; the rows of a
    stage are its linear ones, then h, then the soft ones minus the stage's slack."""
    a, b, c, _ = _linear_rows(ocp)
    dt = u.dtype
    parts = []
    if a.shape[0]:
        lin = xs[:-1] @ jnp.asarray(a.T, dt) + u @ jnp.asarray(b.T, dt) - jnp.asarray(c, dt)
        parts.append(lin)
    if ocp.h is not None:
        parts.append(jax.vmap(ocp.h)(xs[:-1], u))
    if ocp.soft is not None:
        stages = jnp.arange(ocp.horizon, dtype=jnp.int32)
        soft = jax.vmap(ocp.soft, in_axes=(0, 0, 0, None, 0))(xs[:-1], xs[1:], u, hp, stages)
        parts.append(soft.astype(dt) - t)
    if not parts:
        return jnp.zeros((0,), dt)
    return jnp.concatenate(parts, axis=1).reshape(-1)


def slack_jacobian(ocp: OCP) -> np.ndarray:
    """(N nx + m, n - N nu) derivative of the predicted states x_1..x_N and the general
    constraints in the scaled slacks: zero but for each stage's soft rows, which fall by
    ``soft_max / 2`` per unit of their stage's scaled slack (``slacks``)."""
    n_x, m, ns = ocp.horizon * ocp.nx, n_general(ocp), ocp.n_soft
    per_stage = m // ocp.horizon
    jac = np.zeros((n_x + m, ocp.n_vars - ocp.n_controls))
    for k in range(ocp.horizon):
        first = n_x + k * per_stage + per_stage - ns
        jac[first : first + ns, k] = -0.5 * ocp.soft_max
    return jac


def constant_jacobian(ocp: OCP) -> np.ndarray | None:
    """(m, n) Jacobian of the general constraints in v when they are linear in u alone."""
    a, b, _, _ = _linear_rows(ocp)
    if ocp.h is not None or ocp.soft is not None or (a.size and np.any(a != 0)):
        return None
    half = np.tile(0.5 * (ocp.u_upper - ocp.u_lower), ocp.horizon)
    n_lin = b.shape[0]
    jac = np.zeros((ocp.horizon * n_lin, ocp.n_controls))
    for k in range(ocp.horizon):
        jac[k * n_lin : (k + 1) * n_lin, k * ocp.nu : (k + 1) * ocp.nu] = b
    return jac * half[None, :]


def _cost(ocp: OCP, xs: jax.Array, u: jax.Array, t: jax.Array, p: Params) -> jax.Array:
    """Least-squares cost of states xs (N+1, nx) and controls u (N, nu) plus the soft
    constraints' penalty on their slacks t (N, 1) (scalar)."""
    y = jnp.concatenate([xs[:-1], u], axis=1)
    stage = 0.5 * jnp.sum(p.W * (y - p.yref) ** 2)
    penalty = ocp.soft_penalty * jnp.sum(t) if ocp.soft is not None else 0.0
    return stage + 0.5 * jnp.sum(p.W_N * (xs[-1] - p.yref_N) ** 2) + penalty


def objective_and_constraints(ocp: OCP, v: jax.Array, p: Params) -> tuple[jax.Array, jax.Array]:
    """(cost (scalar), general inequality values (m,)) of v (n,) from one rollout.

    One rollout instead of two halves the program that differentiates both (the exact
    Lagrangian Hessian is the largest part of a solve with a nonlinear h).
    """
    u, t = controls(ocp, v), slacks(ocp, v)
    xs = rollout(ocp, p.x0, u)
    return _cost(ocp, xs, u, t, p), general_constraints(ocp, xs, u, t, p.hp)


def lagrangian(ocp: OCP, v: jax.Array, p: Params, c: jax.Array, z: jax.Array) -> jax.Array:
    """Scaled Lagrangian c J(v) + z^T g(v) (scalar); c the objective scale, z (m,)."""
    cost, g = objective_and_constraints(ocp, v, p)
    return c * cost + jnp.dot(z, g)


def lagrangian_hessian(ocp: OCP, v: jax.Array, p: Params, c: jax.Array, z: jax.Array) -> jax.Array:
    """Exact Hessian (n, n) of ``lagrangian`` in v (n,), symmetrized.

    Differentiated as ``ocp.hessian`` says: forward over forward (for these small n it
    compiles ~8x faster than jax.hessian's forward over reverse), reverse over reverse
    (faster where the model has many nonlinear terms, e.g. the quadrotor's rotation) or by
    stages (``_stagewise_hessian``: no second-order pass through the rollout). The
    slacks enter the Lagrangian linearly (the penalty rho t, the rows soft - t), so their
    rows and columns are zero: only the controls' block is differentiated, (N nu)^2
    directions instead of n^2.
    """
    nc = ocp.n_controls

    def of_controls(vu):
        return lagrangian(ocp, jnp.concatenate([vu, v[nc:]]), p, c, z)

    if ocp.hessian == "stages":
        block = _stagewise_hessian(ocp, v, p, c, z)
    else:
        outer = jax.jacfwd if ocp.hessian == "forward" else jax.jacrev
        block = outer(outer(of_controls))(v[:nc])
    block = 0.5 * (block + block.T)
    if v.shape[0] == nc:
        return block
    return jnp.zeros((v.shape[0], v.shape[0]), v.dtype).at[:nc, :nc].set(block)


def _stagewise_hessian(ocp: OCP, v: jax.Array, p: Params, c: jax.Array, z: jax.Array) -> jax.Array:
    """The controls' block (N nu, N nu) of ``lagrangian``'s Hessian by the second-order
    chain rule through the rollout's evaluations of the dynamics.

    The Lagrangian is l(xs, u), the cost and constraints of the states and controls, of a
    rollout whose only nonlinear steps are the 4 N evaluations f(x_j, u_j) (an RK4 step
    adds and scales them). So its Hessian in the controls is exactly
    ``S^T hess(l) S + sum_j S_j^T hess(lam_j^T f)(x_j, u_j) S_j``, with S and S_j the
    first-order tangents of (xs, u) and of (x_j, u_j) in the controls (one forward pass of
    N nu directions), lam_j the gradient of the Lagrangian in f's output at evaluation j
    (one reverse pass), and each curvature taken along those N nu directions only: no
    second-order pass through the rollout.
    """
    nc, nx, N = ocp.n_controls, ocp.nx, ocp.horizon
    tail, t = v[nc:], slacks(ocp, v)
    delta = jnp.zeros((4 * N, nx), v.dtype)

    def staged(vu, d):
        u = controls(ocp, jnp.concatenate([vu, tail]))
        xs, inputs = staged_rollout(ocp, p.x0, u, d)
        return xs, u, inputs

    def outer(xs, u):
        return c * _cost(ocp, xs, u, t, p) + jnp.dot(z, general_constraints(ocp, xs, u, t, p.hp))

    # One linearization of the rollout in (controls, delta) gives both: its tangents in the
    # controls, and through its transpose lam, the Lagrangian's gradient in f's outputs.
    (xs, u, inputs), lin = jax.linearize(staged, v[:nc], delta)
    no_controls, no_delta = jnp.zeros_like(v[:nc]), jnp.zeros_like(delta)
    gradient = jax.grad(outer, argnums=(0, 1))(xs, u)
    (lam,) = jax.linear_transpose(lambda d: lin(no_controls, d)[:2], delta)(gradient)
    dxs, du, dinputs = jax.vmap(lambda e: lin(e, no_delta), in_axes=1, out_axes=-1)(
        jnp.eye(nc, dtype=v.dtype)
    )

    def along(fn, *points_and_tangents):
        """Hessian (d, d) of fn(point + tangent @ e) in e (d,) at 0, tangents (..., d)."""
        pts, tans = points_and_tangents[::2], points_and_tangents[1::2]
        at = lambda e: fn(*(x + dx @ e for x, dx in zip(pts, tans, strict=True)))  # noqa: E731
        return jax.jacfwd(jax.grad(at))(jnp.zeros(tans[0].shape[-1:], v.dtype))

    def curvature(lj, x, dx, uk, duk):
        """Along the tangents: the curvature of lam_j^T f at one evaluation."""
        return along(lambda a, b: jnp.dot(lj, ocp.dynamics(a, b)), x, dx, uk, duk)

    hess = along(outer, xs, dxs, u, du)
    for k in range(N):
        # Stage k reads u_0..u_k only: its tangents in the later controls are zero.
        d, evals = (k + 1) * ocp.nu, slice(4 * k, 4 * k + 4)
        per_eval = jax.vmap(curvature, in_axes=(0, 0, 0, None, None))(
            lam[evals], inputs[evals], dinputs[evals, :, :d], u[k], du[k, :, :d]
        )
        hess = hess.at[:d, :d].add(jnp.sum(per_eval, axis=0))
    return hess


def constraints(ocp: OCP, v: jax.Array, p: Params) -> jax.Array:
    """General inequality values (m,) at the scaled vector v (n,)."""
    u = controls(ocp, v)
    return general_constraints(ocp, rollout(ocp, p.x0, u), u, slacks(ocp, v), p.hp)


def gauss_newton(ocp: OCP, v: jax.Array, p: Params):
    """Gauss-Newton model at v: (gradient (n,), Hessian (n, n), constraints g (m,), G (m, n)).

    The gradient is exact; the Hessian drops second derivatives of the dynamics, of h and
    of the soft rows (the slacks enter linearly: no curvature of their own). Only the
    controls are differentiated: the slacks' columns are constant (``slack_jacobian``).
    """
    nx, N = ocp.nx, ocp.horizon
    nc = ocp.n_controls
    _, half = scaling(ocp, v.dtype)
    jac_g = constant_jacobian(ocp)

    def outputs(vu):
        w = jnp.concatenate([vu, v[nc:]])
        u = controls(ocp, w)
        xs = rollout(ocp, p.x0, u)
        if jac_g is None:
            g = general_constraints(ocp, xs, u, slacks(ocp, w), p.hp)
        else:
            g = jnp.zeros((0,), w.dtype)
        return jnp.concatenate([xs[1:].reshape(-1), g])

    out, lin = jax.linearize(outputs, v[:nc])
    jac = jax.vmap(lin, in_axes=1, out_axes=1)(jnp.eye(nc, dtype=v.dtype))
    if v.shape[0] > nc:
        jac = jnp.concatenate([jac, jnp.asarray(slack_jacobian(ocp), v.dtype)], axis=1)
    n_x = N * nx
    xs_next = out[:n_x].reshape(N, nx)
    jx = jac[:n_x]
    u = controls(ocp, v)
    # State weights of x_1..x_N: stage weights k = 1..N-1, then the terminal ones.
    wx = jnp.concatenate([p.W[1:, :nx], p.W_N[None]], axis=0).reshape(-1)
    xr = jnp.concatenate([p.yref[1:, :nx], p.yref_N[None]], axis=0).reshape(-1)
    wu = p.W[:, nx:].reshape(-1) * half**2
    ex = xs_next.reshape(-1) - xr
    eu = (u - p.yref[:, nx:]).reshape(-1)
    n_soft = v.shape[0] - ocp.n_controls
    # The slacks: the penalty's constant slope, no curvature.
    grad_t = jnp.full((n_soft,), ocp.soft_penalty * 0.5 * ocp.soft_max, v.dtype)
    grad = jx.T @ (wx * ex) + jnp.concatenate([p.W[:, nx:].reshape(-1) * eu * half, grad_t])
    hess = (jx.T * wx) @ jx + jnp.diag(jnp.concatenate([wu, jnp.zeros((n_soft,), v.dtype)]))
    if jac_g is None:
        g, G = out[n_x:], jac[n_x:]
    else:
        G = jnp.asarray(jac_g, v.dtype)
        g = general_constraints(ocp, jnp.concatenate([p.x0[None], xs_next]), u)
    return grad, hess, g, G
