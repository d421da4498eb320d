"""The public ``solve``: batching, dtype and warm start around the interior point and its VJP."""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp

from marlmpc.mpc import chunking, condense, interior_point, sensitivity
from marlmpc.mpc.ocp import OCP, LSCost, Solution, SolverSettings


@functools.partial(jax.custom_vjp, nondiff_argnums=(0, 1))
def _solve_flat(ocp: OCP, settings: SolverSettings, params: condense.Params, v0: jax.Array):
    out, _ = _solve_fwd(ocp, settings, params, v0)
    return out


def _solve_fwd(ocp, settings, params, v0):
    it, scale = chunking.map_chunks(
        lambda v, p: interior_point.run(ocp, v, p, settings),
        (v0, params),
        v0.shape[0],
        settings.chunk,
    )
    v = jnp.clip(it.v, -1.0, 1.0)
    u = jax.vmap(lambda vi: condense.controls(ocp, vi))(v)
    if ocp.soft is None:
        violation = jnp.zeros(v.shape[:1], v.dtype)
    else:
        violation = jnp.max(jax.vmap(lambda vi: condense.slacks(ocp, vi))(v), axis=(1, 2))
    out = (u, it.kkt, it.done, it.iterations, violation)
    return out, (params, it.v, it.s, it.z, scale)


def _solve_bwd(ocp, settings, res, cotangents):
    params, v, s, z, scale = res
    u_bar = cotangents[0]
    _, half = condense.scaling(ocp, v.dtype)
    w = u_bar.reshape(v.shape[0], ocp.n_controls) * half
    # The slacks are not outputs: no cotangent of their own.
    w = jnp.concatenate([w, jnp.zeros((v.shape[0], v.shape[1] - ocp.n_controls), v.dtype)], 1)
    p_bar = sensitivity.params_cotangent(ocp, settings, params, v, s, z, scale, w)
    return p_bar, jnp.zeros_like(v)


_solve_flat.defvjp(_solve_fwd, _solve_bwd)


def _stagewise(a: jax.Array, batch: tuple[int, ...], N: int, ny: int, name: str) -> jax.Array:
    """Broadcast a stage quantity to batch + (N, ny); see ``solve`` for the accepted shapes."""
    nb = len(batch)
    if a.shape == batch + (N, ny):
        return a
    if a.shape == batch + (ny,):
        return jnp.broadcast_to(a[..., None, :], batch + (N, ny))
    if a.shape in ((N, ny), (ny,)):
        return jnp.broadcast_to(a if a.ndim == 2 else a[None], batch + (N, ny))
    raise ValueError(
        f"cost.{name} has shape {a.shape}; expected batch+(ny,), batch+(N, ny), (ny,) or (N, ny) "
        f"with batch={batch}, N={N}, ny={ny} (batch is x0.shape[:-1], {nb} axes)"
    )


def _terminal(a: jax.Array, batch: tuple[int, ...], nx: int, name: str) -> jax.Array:
    if a.shape == batch + (nx,) or a.shape == (nx,):
        return jnp.broadcast_to(a, batch + (nx,))
    raise ValueError(f"cost.{name} has shape {a.shape}; expected batch+({nx},) or ({nx},)")


def solve(
    ocp: OCP,
    x0: jax.Array,
    cost: LSCost,
    init: Solution | jax.Array | None = None,
    settings: SolverSettings | None = None,
    constraint_params: jax.Array | None = None,
) -> Solution:
    """Solve the OCP for every problem of a batch; differentiable in ``x0`` and ``cost``.

    Args:
        ocp: the problem (static).
        x0: (..., nx) initial states; its leading axes are the batch axes.
        cost: an LSCost whose yref/W are batch+(ny,), batch+(N, ny), (ny,) or (N, ny) and
            whose yref_N/W_N are batch+(nx,) or (nx,).
        init: warm start, a Solution or its controls (..., N, nu) (no gradient flows into it);
            None starts from the input references clipped into the box.
        settings: fixed iteration count and tolerances (None: the defaults).
        constraint_params: batch+(n_soft_params,) or (n_soft_params,) parameters of the
            OCP's soft constraints (required with them, refused without; no gradient).

    Returns:
        A Solution with u (..., N, nu) and x (..., N+1, nx) in the dtype of x0 and cost
        (float32 or float64); gradients flow through u and x; ``soft_violation`` the
        largest slack of each problem's soft constraints.
    """
    settings = SolverSettings() if settings is None else settings
    x0 = jnp.asarray(x0)
    dtype = jnp.result_type(x0, cost.yref, cost.W, cost.yref_N, cost.W_N)
    if not jnp.issubdtype(dtype, jnp.floating):
        dtype = jnp.float32
    nx, nu, N = ocp.nx, ocp.nu, ocp.horizon
    ny = nx + nu
    if x0.ndim < 1 or x0.shape[-1] != nx:
        raise ValueError(f"x0 must have shape (..., {nx}), got {x0.shape}")
    batch = x0.shape[:-1]
    x0 = x0.astype(dtype)
    cast = lambda a: jnp.asarray(a).astype(dtype)  # noqa: E731
    yref = _stagewise(cast(cost.yref), batch, N, ny, "yref")
    W = _stagewise(cast(cost.W), batch, N, ny, "W")
    yref_N = _terminal(cast(cost.yref_N), batch, nx, "yref_N")
    W_N = _terminal(cast(cost.W_N), batch, nx, "W_N")
    B = math.prod(batch)
    params = condense.Params(
        x0=x0.reshape(B, nx),
        yref=yref.reshape(B, N, ny),
        W=W.reshape(B, N, ny),
        yref_N=yref_N.reshape(B, nx),
        W_N=W_N.reshape(B, nx),
        hp=_constraint_params(ocp, constraint_params, batch, dtype),
    )
    center, half = condense.scaling(ocp, dtype)
    if init is None:
        u_init = params.yref[:, :, nx:].reshape(B, N * nu)
        v0 = jnp.clip((u_init - center) / half, -0.9, 0.9)
    else:
        u_init = init.u if isinstance(init, Solution) else jnp.asarray(init)
        if u_init.shape != batch + (N, nu):
            raise ValueError(f"init controls must have shape {batch + (N, nu)}, got {u_init.shape}")
        u_init = jax.lax.stop_gradient(u_init.astype(dtype)).reshape(B, N * nu)
        v0 = jnp.clip((u_init - center) / half, -0.99, 0.99)
    if ocp.soft is not None:
        v0 = jnp.concatenate([v0, condense.slack_init(ocp, B, dtype)], axis=1)
    u, kkt, done, iters, violation = _solve_flat(ocp, settings, params, v0)
    x = jax.vmap(lambda a, b: condense.rollout(ocp, a, b))(params.x0, u)
    return Solution(
        u=u.reshape(batch + (N, nu)),
        x=x.reshape(batch + (N + 1, nx)),
        converged=done.reshape(batch),
        kkt_residual=jax.lax.stop_gradient(kkt).reshape(batch),
        iterations=iters.reshape(batch),
        soft_violation=jax.lax.stop_gradient(violation).reshape(batch),
    )


def _constraint_params(ocp: OCP, hp, batch: tuple[int, ...], dtype) -> jax.Array | None:
    """The soft constraints' parameters as (B, n_soft_params), without gradient."""
    if ocp.soft is None:
        if hp is not None:
            raise ValueError("constraint_params given, but the OCP has no soft constraints")
        return None
    k = ocp.n_soft_params
    hp = jnp.zeros((k,), dtype) if hp is None and k == 0 else hp
    if hp is None:
        raise ValueError(f"the OCP's soft constraints need constraint_params (..., {k})")
    hp = jax.lax.stop_gradient(jnp.asarray(hp).astype(dtype))
    if hp.shape not in (batch + (k,), (k,)):
        raise ValueError(
            f"constraint_params must have shape {batch + (k,)} or ({k},), got {hp.shape}"
        )
    return jnp.broadcast_to(hp, batch + (k,)).reshape(math.prod(batch), k)
