"""Backward pass: implicit differentiation of the converged KKT conditions.

At the solution v* with multipliers z*, the active rows A (z > s) satisfy
``F(v, z_A; p) = [grad_v L(v, z; p); g_A(v; p)] = 0`` with the exact Lagrangian
``L = c J + z^T g``. For a cotangent w on v the adjoint system
``[H  G_A^T; G_A  -eps I] [a; b] = [w; 0]`` is solved in its primal form
``(H + G_A^T G_A / eps) a = w``, ``b = G_A a / eps`` (rows normalized, eps a small fixed
regularization: four wheel limits can be active in a 3-D control space), and
``p_bar = -d/dp (a^T grad_v L + b^T g_A)``.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from marlmpc.mpc import condense, interior_point, linalg
from marlmpc.mpc.ocp import OCP, SolverSettings


def _finite(x: jax.Array) -> jax.Array:
    return jnp.where(jnp.isfinite(x), x, 0.0)


def params_cotangent(
    ocp: OCP,
    settings: SolverSettings,
    params: condense.Params,
    v: jax.Array,
    s: jax.Array,
    z: jax.Array,
    scale: jax.Array,
    w: jax.Array,
) -> condense.Params:
    """Cotangent of the problem data (a Params of B problems) from w = dloss/dv (B, n)."""
    dtype = v.dtype
    n = v.shape[1]
    pivot_floor = interior_point._caps(dtype)[2]
    eps = settings.regularization(dtype)
    z_g = z[:, 2 * n :]

    hess = jax.vmap(functools.partial(condense.lagrangian_hessian, ocp))(v, params, scale, z_g)
    jac_g = jax.vmap(jax.jacfwd(lambda vi, pi: condense.constraints(ocp, vi, pi)))(v, params)
    norm = jnp.maximum(jnp.linalg.norm(jac_g, axis=2), 1e-12)  # (B, m)
    rows = interior_point._Rows(jac_g / norm[:, :, None], n)
    active = (z > s).astype(dtype)
    factor = linalg.cholesky(hess + rows.gram(active / eps), pivot_floor)
    a = linalg.cho_solve(factor, w)
    b_g = (active * rows.mul(a) / eps)[:, 2 * n :] / norm

    def phi(pi, vi, ai, bi, ci, zi):
        (_, con), (dobj, dcon) = jax.jvp(
            lambda x: condense.objective_and_constraints(ocp, x, pi), (vi,), (ai,)
        )
        return ci * dobj + jnp.dot(zi, dcon) + jnp.dot(bi, con)

    grads = jax.vmap(jax.grad(phi))(params, v, a, b_g, scale, z_g)
    return jax.tree.map(lambda t: -_finite(t), grads)
