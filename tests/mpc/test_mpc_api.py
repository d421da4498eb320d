"""Shapes, batching, warm start, pytrees and clear errors of the public MPC API."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from marlmpc.dynamics.mecanum import X3, wheel_matrix
from marlmpc.mpc import OCP, LSCost, Solution, SolverSettings, quadrotor_ocp, rover_ocp, solve


def _cost(batch=(), stagewise=False, N=2, nx=6, nu=3):
    shape = batch + ((N,) if stagewise else ()) + (nx + nu,)
    yref = jnp.zeros(shape).at[..., nx].set(0.5)
    return LSCost(
        yref=yref, W=jnp.ones(shape), yref_N=jnp.zeros(batch + (nx,)), W_N=jnp.ones(batch + (nx,))
    )


def test_rover_ocp_fields():
    ocp = rover_ocp(horizon=2, dt=0.02)
    assert ocp is rover_ocp(horizon=2, dt=0.02)  # cached: compiled once
    np.testing.assert_allclose(ocp.D, wheel_matrix(X3))
    np.testing.assert_allclose(ocp.ug, 34.9)
    np.testing.assert_allclose(ocp.u_upper, [1.0, 1.0, 5.0])
    assert not np.any(ocp.C)


def test_shapes_and_broadcasting():
    ocp = rover_ocp()
    x0 = jnp.zeros((4, 5, 6))
    sol = solve(ocp, x0, _cost())
    assert sol.u.shape == (4, 5, 2, 3) and sol.x.shape == (4, 5, 3, 6)
    assert sol.converged.shape == (4, 5) and sol.iterations.shape == (4, 5)
    staged = solve(ocp, x0, _cost(batch=(4, 5), stagewise=True))
    np.testing.assert_allclose(staged.u, sol.u, atol=1e-5)
    # Tracking u_ref = 0.5 on vx with unit weights from rest: vx_cmd between 0 and 0.5.
    assert np.all((sol.u[..., 0, 0] > 0.0) & (sol.u[..., 0, 0] < 0.5))
    assert bool(jnp.all(sol.converged))
    np.testing.assert_allclose(sol.x[..., 0, :], x0)


def test_warm_start_and_pytree():
    ocp = quadrotor_ocp()
    x0 = jnp.zeros((3, 12))
    cost = LSCost(
        yref=jnp.zeros(16).at[15].set(0.4),
        W=jnp.ones(16),
        yref_N=jnp.ones(12) * 0.1,
        W_N=jnp.ones(12),
    )
    f = jax.jit(lambda x, c, init: solve(ocp, x, c, init=init))
    cold = solve(ocp, x0, cost)
    warm = f(x0, cost, cold)
    warm_u = f(x0, cost, cold.u)
    assert isinstance(warm, Solution) and len(jax.tree.leaves(warm)) == 6  # with soft_violation
    np.testing.assert_allclose(warm.u, cold.u, atol=1e-4)
    np.testing.assert_allclose(warm_u.u, cold.u, atol=1e-4)
    assert int(jnp.max(warm.iterations)) <= int(jnp.max(cold.iterations))


def test_the_tail_batch_gives_every_problem_the_same_iterates():
    """Stragglers continuing as a small batch (SolverSettings.tail) change no problem's
    iterates, only which converged problems keep being evaluated."""
    ocp = quadrotor_ocp(horizon=2, dt=0.02)
    rng = np.random.default_rng(1)
    x0 = jnp.asarray(rng.uniform(-0.5, 0.5, (48, 12)), jnp.float32)
    yref = rng.uniform(-1, 1, (48, 2, 16))
    yref[..., 12:] = rng.uniform(ocp.u_lower, ocp.u_upper, (48, 2, 4))
    cost = LSCost(
        yref=jnp.asarray(yref, jnp.float32),
        W=jnp.asarray(10.0 ** rng.uniform(-2, 2, (48, 2, 16)), jnp.float32),
        yref_N=jnp.zeros(12),
        W_N=jnp.ones(12),
    )
    run = lambda tail: jax.jit(  # noqa: E731
        lambda x, c: solve(ocp, x, c, settings=SolverSettings(tail=tail))
    )(x0, cost)
    whole, tail = run(None), run(8)
    its = np.asarray(whole.iterations)
    # The tail batch ran: at some iteration 1 to 8 problems were still iterating.
    assert any(0 < np.sum(its > k) <= 8 for k in range(its.max()))
    np.testing.assert_array_equal(tail.iterations, whole.iterations)
    np.testing.assert_array_equal(tail.converged, whole.converged)
    np.testing.assert_allclose(tail.u, whole.u, atol=1e-6)


def test_chunked_solve_equals_one_batch():
    """Chunks (the last one padded) give the same solutions and gradients as one batch."""
    ocp = rover_ocp()
    rng = np.random.default_rng(0)
    x0 = jnp.asarray(rng.uniform(-0.5, 0.5, (70, 6)), jnp.float32)
    cost = LSCost(
        yref=jnp.asarray(rng.uniform(-1, 1, (70, 2, 9)), jnp.float32),
        W=jnp.asarray(10.0 ** rng.uniform(-2, 2, (70, 2, 9)), jnp.float32),
        yref_N=jnp.zeros(6),
        W_N=jnp.ones(6),
    )

    def run(chunk):
        st = SolverSettings(chunk=chunk)

        def loss(c, x):
            sol = solve(ocp, x, c, settings=st)
            return jnp.sum(sol.u[:, 0] ** 2), sol

        # One program per setting gives the solution and the gradients (one compilation).
        (_, sol), grads = jax.jit(jax.value_and_grad(loss, (0, 1), has_aux=True))(cost, x0)
        return sol, grads

    (one, g_one), (parts, g_parts) = run(None), run(32)
    np.testing.assert_array_equal(parts.iterations, one.iterations)
    np.testing.assert_allclose(parts.u, one.u, atol=1e-4)  # float32 rounding differs
    for a, b in zip(jax.tree.leaves(g_parts), jax.tree.leaves(g_one), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-5)


def test_gradient_flows_to_all_fields():
    ocp = rover_ocp()
    cost = _cost(batch=(2,), stagewise=True)
    x0 = jnp.ones((2, 6)) * 0.1
    g_cost, g_x0 = jax.grad(lambda c, x: jnp.sum(solve(ocp, x, c).u[..., 0, :]), argnums=(0, 1))(
        cost, x0
    )
    for leaf in (g_cost.yref, g_cost.W, g_x0):
        assert leaf.shape in ((2, 2, 9), (2, 6)) and bool(jnp.any(leaf != 0))


def test_bad_input_raises():
    ocp = rover_ocp()
    with pytest.raises(ValueError, match="x0 must have shape"):
        solve(ocp, jnp.zeros(5), _cost())
    with pytest.raises(ValueError, match="cost.yref has shape"):
        solve(ocp, jnp.zeros(6), _cost(nu=2))
    with pytest.raises(ValueError, match="init controls"):
        solve(ocp, jnp.zeros(6), _cost(), init=jnp.zeros((3, 3)))
    with pytest.raises(ValueError, match="input bounds"):
        OCP(ocp.dynamics, 6, 3, 0.02, 2, np.ones(3), -np.ones(3))
    with pytest.raises(ValueError, match="dt must be positive"):
        OCP(ocp.dynamics, 6, 3, 0.0, 2, -np.ones(3), np.ones(3))
    with pytest.raises(ValueError, match="hessian must be one of"):
        OCP(ocp.dynamics, 6, 3, 0.02, 2, -np.ones(3), np.ones(3), hessian="newton")


def _disk_h(x, u):
    """(1,) feasible where <= 0: outside a disk of radius 0.25 m at (0.3, 0)."""
    return jnp.atleast_1d(0.0625 - (x[0] - 0.3) ** 2 - x[1] ** 2)


def _barrier_soft(x, x_next, u, p, k):
    """(1,) a parametrized barrier of the predicted positions, both ends of a stage."""
    h = lambda s: jnp.sum((s[:2] - p[:2]) ** 2) - p[2] ** 2  # noqa: E731
    return jnp.atleast_1d(0.5 * h(x) - h(x_next) + 0.1 * jnp.sum(u**2))


def _rover_constrained():
    return dataclasses.replace(
        rover_ocp(), horizon=3, dt=0.1, h=_disk_h, soft=_barrier_soft, n_soft_params=3
    )


def _adaptive_quadrotor():
    return quadrotor_ocp(thrust_gain_state=True)


@pytest.mark.parametrize("make", [_adaptive_quadrotor, _rover_constrained])
def test_hessian_modes_agree(make):
    """OCP.hessian changes how the exact Lagrangian Hessian is differentiated, not its value:
    forward over forward, reverse over reverse and by stages, for the quadrotor with its gain
    state and for the rover with the curvature of an h row and of soft rows that read both
    ends of a stage and the controls, weighted by multipliers."""
    from marlmpc.mpc import condense
    from marlmpc.mpc.ocp import HESSIAN_MODES

    base = make()
    rng = np.random.default_rng(3)
    nx, nu, N = base.nx, base.nu, base.horizon
    with jax.enable_x64(True):
        params = condense.Params(
            x0=jnp.asarray(rng.normal(size=nx) * 0.3),
            yref=jnp.asarray(rng.normal(size=(N, nx + nu))),
            W=jnp.asarray(10.0 ** rng.uniform(-1, 1, (N, nx + nu))),
            yref_N=jnp.asarray(rng.normal(size=nx)),
            W_N=jnp.asarray(10.0 ** rng.uniform(-1, 1, nx)),
            hp=jnp.asarray(rng.uniform(0.1, 0.3, 3)) if base.soft is not None else None,
        )
        v = jnp.asarray(rng.uniform(-0.8, 0.8, base.n_vars))
        z = jnp.asarray(rng.uniform(0.0, 1.0, condense.n_general(base)))
        hessian = jax.jit(condense.lagrangian_hessian, static_argnums=0)
        hessians = [
            hessian(dataclasses.replace(base, hessian=mode), v, params, jnp.asarray(0.7), z)
            for mode in HESSIAN_MODES
        ]
        # The curvature Gauss-Newton drops is far above the tolerance: the modes agree on it.
        gn = condense.gauss_newton(base, v, params)[1] * 0.7
        curvature = float(jnp.max(jnp.abs(hessians[0] - gn)))
    assert len(HESSIAN_MODES) == 3 and hessians[0].dtype == jnp.float64
    assert curvature > 1e-6
    for other in hessians[1:]:
        np.testing.assert_allclose(hessians[0], other, rtol=1e-10, atol=1e-11)
