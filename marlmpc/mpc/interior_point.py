"""Batched primal-dual interior-point method on the condensed NLP (forward solve).

Each of at most ``settings.iterations`` iterations relinearizes the dynamics and
constraints at the current controls (a Gauss-Newton SQP step whose QP gets a single
Mehrotra predictor-corrector step), so the barrier and the linearization converge together.
Problems whose KKT residual is below the tolerance are frozen: letting them run on drives
z/s to ~1e14 and breaks the factorization (REFERENCE.md, MPC spike). Every array carries
an explicit batch axis B.

Constraint layout (M = 2n + m rows, all ``g(v) + s = 0, s >= 0``): v - 1 (n), -1 - v (n),
then the m general rows of ``condense.general_constraints``; v holds the controls and the
soft constraints' slacks (``condense``), so the slacks' bounds are box rows.

With nonlinear constraints (``ocp.h`` or ``ocp.soft``; decided at trace time, so problems
without them compile to the plain Gauss-Newton method) three things change: the Hessian
gets the positive part of the curvature Gauss-Newton drops, close to a solution the step
uses the exact Lagrangian Hessian where that is positive definite, and the slacks of h rows
(and soft rows) are linearized and floored so that the linearization error of h cannot
freeze the iterate.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from marlmpc.mpc import condense, linalg
from marlmpc.mpc.ocp import OCP, SolverSettings


@struct.dataclass
class Iterate:
    """Interior-point iterate of B problems.

    Attributes:
        v: (B, n) scaled controls.
        s: (B, M) slacks, > 0.
        z: (B, M) multipliers of the scaled objective, > 0.
        done: (B,) bool, frozen because converged.
        iterations: (B,) int32, iterations taken while not frozen.
        kkt: (B,) KKT residual at v.
    """

    v: jax.Array
    s: jax.Array
    z: jax.Array
    done: jax.Array
    iterations: jax.Array
    kkt: jax.Array


def _caps(dtype) -> tuple[float, float, float, float, float]:
    """(sigma cap of box rows, of general rows, pivot floor, s/z floor, slack floor kappa).

    The barrier target of row i never drops below kappa z_i, so active slacks stay near
    kappa: driving them to zero makes z/s overflow the factorization, and in float32 the
    primal residual v - 1 + s is rounded to ~1e-7, which must stay small next to s. General rows are
    not axis-aligned, so their stiffness swamps the free-direction curvature in the
    Cholesky factor sooner, most of all in float32: they get a lower cap.
    """
    if jnp.dtype(dtype) == jnp.float64:
        return 1e10, 1e10, 1e-13, 1e-30, 1e-13
    return 1e7, 1e7, 1e-6, 1e-20, 2e-6


# KKT residual below which a problem with h takes exact-Hessian Newton steps (where they are
# positive definite): far from a solution they can wander off, near one they converge fast.
_LOCAL_KKT = 1e-3


class _Rows:
    """Products with the stacked constraint Jacobian [I; -I; G] of B problems."""

    def __init__(self, G: jax.Array, n: int):
        self.G, self.n = G, n

    def mul(self, d: jax.Array) -> jax.Array:  # (B, n) -> (B, M)
        gd = (
            jnp.einsum("mn,bn->bm", self.G, d)
            if self.G.ndim == 2
            else jnp.einsum("bmn,bn->bm", self.G, d)
        )
        return jnp.concatenate([d, -d, gd], axis=1)

    def tmul(self, w: jax.Array) -> jax.Array:  # (B, M) -> (B, n)
        n = self.n
        wg = w[:, 2 * n :]
        gw = (
            jnp.einsum("mn,bm->bn", self.G, wg)
            if self.G.ndim == 2
            else jnp.einsum("bmn,bm->bn", self.G, wg)
        )
        return w[:, :n] - w[:, n : 2 * n] + gw

    def gram(self, sigma: jax.Array) -> jax.Array:  # (B, M) -> (B, n, n): [I;-I;G]^T diag G..
        n = self.n
        box = sigma[:, :n] + sigma[:, n : 2 * n]
        sg = sigma[:, 2 * n :]
        if self.G.ndim == 2:
            gram = jnp.einsum("mi,bm,mj->bij", self.G, sg, self.G)
        else:
            gram = jnp.einsum("bmi,bm,bmj->bij", self.G, sg, self.G)
        return gram + box[:, :, None] * jnp.eye(n, dtype=sigma.dtype)


def model(ocp: OCP, v: jax.Array, params: condense.Params, scale: jax.Array):
    """Scaled Gauss-Newton model of B problems: q (B, n), H (B, n, n), g (B, M), rows."""
    q, H, g_all, G = _scaled(_model_arrays(ocp, v, params), scale)
    return q, H, g_all, _Rows(G, v.shape[1])


def _model_arrays(ocp: OCP, v: jax.Array, params: condense.Params):
    """Unscaled model arrays of B problems: q (B, n), H (B, n, n), g (B, M), and the general
    rows' Jacobian G, (B, m, n) or (m, n) where it is the same for every problem."""
    q, H, g, G = jax.vmap(lambda vi, pi: condense.gauss_newton(ocp, vi, pi))(v, params)
    if condense.constant_jacobian(ocp) is not None:
        G = G[0]
    return q, H, jnp.concatenate([v - 1.0, -1.0 - v, g], axis=1), G


def _scaled(arrays, scale: jax.Array):
    """(q, H, g, G) of ``_model_arrays`` with the objective scaled by ``scale`` (B,)."""
    q, H, g, G = arrays
    return scale[:, None] * q, scale[:, None, None] * H, g, G


def lagrangian_hessians(
    ocp: OCP, v: jax.Array, params: condense.Params, scale: jax.Array, z_g: jax.Array, H: jax.Array
) -> tuple[jax.Array, jax.Array]:
    """(H + [E - H]_+, E), each (B, n, n), with E the exact Hessian of the scaled Lagrangian
    L = c J + z_g^T g: the Gauss-Newton Hessian H plus the positive part of the curvature
    it drops (dynamics and constraints, weighted by the multipliers z_g), and E itself.

    Gauss-Newton alone can underestimate the curvature of L severalfold on large-residual
    problems (rover, N = 5, dt = 0.1: three times), and its full steps then diverge near the
    solution; the convexified one is at least E (so the local iteration contracts) and at
    least H (so it is positive semidefinite and no worse conditioned).
    """

    exact = jax.vmap(functools.partial(condense.lagrangian_hessian, ocp))(v, params, scale, z_g)
    lam, vec = jnp.linalg.eigh(exact - H)
    return H + jnp.einsum("bij,bj,bkj->bik", vec, jnp.maximum(lam, 0.0), vec), exact


def kkt_residual(q, rows: _Rows, g, s, z) -> jax.Array:
    """max(stationarity, primal residual, complementarity) of the scaled problem, (B,).

    Absolute, not relative to |q|: the scaled Hessian's largest entry is one, so the
    stationarity residual bounds the control error times the smallest curvature.
    """
    r_d = q + rows.tmul(z)
    stat = jnp.max(jnp.abs(r_d), axis=1)
    prim = jnp.max(jnp.abs(g + s), axis=1)
    # min(s, z), not s z: with small multipliers a small product still leaves the slack
    # of a bound that should be active far from zero.
    comp = jnp.max(jnp.minimum(s, z), axis=1)
    return jnp.maximum(stat, jnp.maximum(prim, comp))


def _max_step(x: jax.Array, dx: jax.Array) -> jax.Array:
    """Largest a in [0, 1] with x + a dx >= 0, per problem (B,)."""
    ratio = jnp.where(dx < 0, -x / jnp.where(dx < 0, dx, -1.0), jnp.inf)
    return jnp.minimum(1.0, jnp.min(ratio, axis=1))


def nonlinear_rows(ocp: OCP) -> np.ndarray | None:
    """(M,) bool mask of the rows of h and of the soft constraints in the constraint
    layout, or None without either."""
    if ocp.h is None and ocp.soft is None:
        return None
    nh = (
        0 if ocp.h is None else jax.eval_shape(ocp.h, jnp.zeros(ocp.nx), jnp.zeros(ocp.nu)).shape[0]
    )
    per_stage = condense.n_general(ocp) // ocp.horizon
    stage = np.arange(per_stage) >= per_stage - nh - ocp.n_soft
    return np.concatenate([np.zeros(2 * ocp.n_vars, bool), np.tile(stage, ocp.horizon)])


def newton_step(q, H, g, rows: _Rows, s, z, dtype, nonlinear: np.ndarray | None = None, exact=None):
    """One Mehrotra predictor-corrector step (dv, ds, dz, step length) of the QP model.

    ``exact`` (B, n, n), if given, replaces H in every problem where it keeps the reduced
    system positive definite. ``nonlinear`` marks the rows of h: there the linearization
    leaves a primal residual g + s of the order of the squared step, which can exceed an
    active slack by far. Their complementarity is linearized with the effective slack
    z / sigma (sigma capped), so the step stays the exact Newton step of the capped system
    instead of overshooting by the uncapped z / s.
    """
    cap_box, cap_gen, pivot_floor, _, mu_min = _caps(dtype)  # mu_min: kappa
    n2 = 2 * q.shape[1]
    sigma_cap = jnp.where(jnp.arange(s.shape[1]) < n2, cap_box, cap_gen)
    r_d = q + rows.tmul(z)
    r_p = g + s
    sigma = jnp.clip(z / s, 0.0, sigma_cap)
    K = H + rows.gram(sigma)
    if exact is not None:
        K_exact = exact + rows.gram(sigma)
        pd = jnp.all(jnp.isfinite(jnp.linalg.cholesky(K_exact)), axis=(1, 2))
        K = jnp.where(pd[:, None, None], K_exact, K)
    factor = linalg.cholesky(K, pivot_floor)
    if nonlinear is None:
        inv_s = 1.0 / s
    else:
        inv_s = jnp.where(nonlinear, jnp.minimum(1.0 / s, sigma_cap / z), 1.0 / s)

    def direction(r_c):
        rhs = -r_d - rows.tmul((z * r_p - r_c) * inv_s)
        dv = linalg.cho_solve(factor, rhs)
        g_dv = rows.mul(dv)
        ds = -r_p - g_dv
        # The same (capped) sigma as in the factorization keeps dz consistent with dv.
        dz = (z * r_p - r_c) * inv_s + sigma * g_dv
        return dv, ds, dz

    dv, ds, dz = direction(s * z)
    alpha = jnp.minimum(_max_step(s, ds), _max_step(z, dz))[:, None]
    mu = jnp.mean(s * z, axis=1, keepdims=True)
    mu_aff = jnp.mean((s + alpha * ds) * (z + alpha * dz), axis=1, keepdims=True)
    centering = (
        jnp.clip(mu_aff / jnp.maximum(mu, 1e-300 if dtype == jnp.float64 else 1e-30), 0.0, 1.0) ** 3
    )
    # Per-row barrier floor kappa z_i: active slacks settle near kappa instead of zero.
    dv, ds, dz = direction(s * z + ds * dz - jnp.maximum(centering * mu, mu_min * z))
    alpha = 0.99 * jnp.minimum(_max_step(s, ds), _max_step(z, dz))
    return dv, ds, dz, alpha


def start(ocp: OCP, v0: jax.Array, params: condense.Params) -> tuple[Iterate, jax.Array, tuple]:
    """The first iterate at the starting controls v0 (B, n), the objective scale (B,) and
    the scaled model there (q, H, g, G), which the first iteration steps from.

    One model evaluation gives all three: the scale makes the largest Gauss-Newton Hessian
    entry one; slacks start at max(-g, 0.1), multipliers at one.
    """
    arrays = _model_arrays(ocp, v0, params)
    _, H, g, _ = arrays
    top = jnp.max(jnp.abs(jnp.diagonal(H, axis1=1, axis2=2)), axis=1)
    scale = jax.lax.stop_gradient(1.0 / jnp.clip(top, 1e-8, 1e8))
    s = jnp.maximum(-g, 0.1)
    B = v0.shape[0]
    z = jnp.ones_like(s)
    if ocp.soft is not None:
        # A slack's lower bound carries the penalty's whole slope wherever its rows hold
        # (the usual case), so its multiplier starts there rather than at one: on the
        # quadrotor's approach problems (benchmarks/mpc_soft.py's evader rows) this raised
        # the converged solves of a closed-loop approach from 18 % to 53 %.
        n, nc = v0.shape[1], ocp.n_controls
        slope = scale * (0.5 * ocp.soft_penalty * ocp.soft_max)
        index = jnp.arange(s.shape[1])
        lower_t = (index >= n + nc) & (index < 2 * n)
        z = jnp.where(lower_t[None, :], jnp.maximum(slope[:, None], 1.0), z)
    it = Iterate(
        v=v0,
        s=s,
        z=z,
        done=jnp.zeros((B,), bool),
        iterations=jnp.zeros((B,), jnp.int32),
        kkt=jnp.full((B,), jnp.inf, v0.dtype),
    )
    return it, scale, _scaled(arrays, scale)


def run(ocp: OCP, v0: jax.Array, params: condense.Params, settings: SolverSettings):
    """Solve B problems from v0 (B, n): returns the final Iterate and the objective scale.

    Problems iterate independently; the batch only decides when the loop stops. Once at
    most ``settings.tail`` problems still iterate, they go on as a batch of that size (the
    converged ones no longer cost a model evaluation each), so every problem gets the same
    iterates as in one loop over the whole batch. The model at the current iterate is
    carried from one iteration to the next: k iterations evaluate it k + 1 times (the start,
    then once at each new iterate, whose KKT residual the next step or the end reads).
    """
    dtype = v0.dtype
    tol = settings.tolerance(dtype)
    step_tol = settings.step_tolerance(dtype)
    floor = _caps(dtype)[3]
    it0, scale, m0 = start(ocp, v0, params)
    nonlinear = nonlinear_rows(ocp)
    # The slack of an h row must not collapse below kappa: its linearization error can
    # exceed it, and the fraction-to-boundary rule would then freeze the iterate.
    s_floor = floor if nonlinear is None else jnp.where(nonlinear, _caps(dtype)[4], floor)

    def step(it: Iterate, m: tuple, params: condense.Params, scale: jax.Array):
        """The next iterate and the scaled model there, from ``it`` and its model ``m``."""
        q, H, g, G = m
        rows = _Rows(G, it.v.shape[1])
        kkt = kkt_residual(q, rows, g, it.s, it.z)
        exact = None
        if nonlinear is not None and settings.exact_curvature:
            z_g = it.z[:, 2 * it.v.shape[1] :]
            H, exact = lagrangian_hessians(ocp, it.v, params, scale, z_g, H)
            exact = jnp.where((kkt <= _LOCAL_KKT)[:, None, None], exact, H)
        dv, ds, dz, alpha = newton_step(q, H, g, rows, it.s, it.z, dtype, nonlinear, exact)
        # Small residuals alone are not enough: on flat, weakly active problems the
        # iterate can still be far off; the Newton step estimates that distance.
        done = it.done | ((kkt <= tol) & (jnp.max(jnp.abs(dv), axis=1) <= step_tol))
        a = jnp.where(done, 0.0, alpha)[:, None]
        new = Iterate(
            v=it.v + a * dv,
            s=jnp.maximum(it.s + a * ds, s_floor),
            z=jnp.maximum(it.z + a * dz, floor),
            done=done,
            iterations=it.iterations + (~done).astype(jnp.int32),
            kkt=kkt,
        )
        finite = jnp.all(jnp.isfinite(new.v), 1) & jnp.all(jnp.isfinite(new.s * new.z), 1)
        keep = lambda old, upd: jnp.where(  # noqa: E731
            (finite & ~done).reshape((-1,) + (1,) * (old.ndim - 1)), upd, old
        )
        nxt = Iterate(
            v=keep(it.v, new.v),
            s=keep(it.s, new.s),
            z=keep(it.z, new.z),
            done=done | ~finite,
            iterations=new.iterations,
            kkt=jnp.where(finite, kkt, jnp.inf),
        )
        return nxt, _scaled(_model_arrays(ocp, nxt.v, params), scale)

    def loop(it: Iterate, m: tuple, k, params, scale, more: int):
        """Iterate until the bound, or until at most ``more`` problems still iterate."""

        def cond(carry):
            it, _, k = carry
            return (k < settings.iterations) & (jnp.sum(~it.done) > more)

        def body(carry):
            it, m, k = carry
            return (*step(it, m, params, scale), k + 1)

        return jax.lax.while_loop(cond, body, (it, m, k))

    B = v0.shape[0]
    tail = settings.tail
    if tail is None or tail >= B:
        it, m, _ = loop(it0, m0, jnp.asarray(0, jnp.int32), params, scale, 0)
    else:
        it, m, k = loop(it0, m0, jnp.asarray(0, jnp.int32), params, scale, tail)
        # The (at most tail) problems still iterating first, then converged ones (frozen).
        idx = jnp.argsort(it.done, stable=True)[:tail]
        pick = lambda tree: jax.tree.map(lambda a: a[idx], tree)  # noqa: E731
        # A Jacobian shared by every problem (2-D) stays whole.
        pick_m = lambda m: (*pick(m[:3]), m[3] if m[3].ndim == 2 else m[3][idx])  # noqa: E731
        sub, sub_m, _ = loop(pick(it), pick_m(m), k, pick(params), scale[idx], 0)
        it = jax.tree.map(lambda a, b: a.at[idx].set(b), it, sub)
        put = lambda a, b: a.at[idx].set(b)  # noqa: E731
        m = (*map(put, m[:3], sub_m[:3]), m[3] if m[3].ndim == 2 else put(m[3], sub_m[3]))
    q, _, g, G = m
    kkt = kkt_residual(q, _Rows(G, it.v.shape[1]), g, it.s, it.z)
    kkt = jnp.where(jnp.isfinite(kkt), kkt, jnp.inf)
    return it.replace(kkt=kkt, done=it.done & (kkt <= tol)), scale
