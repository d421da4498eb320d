"""Soft constraints with parameters (``OCP.soft``): a discrete-time barrier keeps the rover
off a disk whose centre and radius each problem gives; an unreachable bound stays
feasible with the least penalized violation. Both against IPOPT on the same soft NLP
(explicit slacks), gradients included."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from mpc_oracle import Oracle, finite_difference_error, implicit_jacobian, rover_f

from marlmpc.dynamics.mecanum import X3, wheel_matrix
from marlmpc.dynamics.rover import NU, NX, action_bounds, rover_dynamics
from marlmpc.mpc import OCP, LSCost, solve

GAMMA = 0.5  # barrier decay per step: h(x_{k+1}) >= (1 - GAMMA) h(x_k)


FORMS = [pytest.param(None, marks=pytest.mark.slow, id="full"), pytest.param(4, id="directions")]
"""Finite differences of every parameter (slow tier), or along 4 random directions a problem."""


def _barrier(x, p):
    return jnp.sum((x[:2] - p[:2]) ** 2) - p[2] ** 2


def _cbf(x, x_next, u, p, k):
    """(1,) feasible where <= 0: the disk's barrier decays at most by GAMMA a step."""
    return jnp.atleast_1d((1 - GAMMA) * _barrier(x, p) - _barrier(x_next, p))


def _cbf_cs(x, x_next, u, p, k):
    h = lambda s: (s[0] - p[0]) ** 2 + (s[1] - p[1]) ** 2 - p[2] ** 2  # noqa: E731
    return (1 - GAMMA) * h(x) - h(x_next)


def _ocp(soft=_cbf, n_params=3, penalty=100.0, soft_max=0.1):
    low, high = action_bounds()
    d = wheel_matrix(X3)
    lim = np.full(4, X3.omega_max)
    zeros = np.zeros((4, NX))
    return OCP(
        rover_dynamics(X3), NX, NU, 0.1, 5, low, high, zeros, d, -lim, lim,
        soft=soft, n_soft_params=n_params, soft_penalty=penalty, soft_max=soft_max,
    )  # fmt: skip


def _problems(count: int, seed: int):
    """Drive fast toward a goal behind a disk 0.05-0.15 m off the line of travel (the
    barrier binds); each problem's own disk centre and radius."""
    rng = np.random.default_rng(seed)
    x0 = np.zeros((count, NX))
    x0[:, 0] = rng.uniform(-0.25, -0.1, count)
    x0[:, 1] = rng.uniform(0.05, 0.15, count) * rng.choice([-1.0, 1.0], count)
    x0[:, 3] = rng.uniform(0.3, 0.9, count)
    ny = NX + NU
    yref = np.zeros((count, 5, ny))
    yref[:, :, 0] = 0.8
    yref[:, :, 1] = x0[:, None, 1]
    W = np.full((count, 5, ny), 1e-2)
    W[:, :, :2] = 10.0 ** rng.uniform(0, 2, (count, 5, 2))
    yref_N = np.zeros((count, NX))
    yref_N[:, 0] = 0.8
    yref_N[:, 1] = x0[:, 1]
    W_N = np.full((count, NX), 1.0)
    hp = np.stack(
        [rng.uniform(0.25, 0.35, count), np.zeros(count), rng.uniform(0.2, 0.3, count)], 1
    )
    return (x0, yref, W, yref_N, W_N), hp


def _solve64(ocp, problems, hp):
    with jax.enable_x64(True):
        run = jax.jit(lambda x, c, p: solve(ocp, x, c, constraint_params=p))
        sol = run(jnp.asarray(problems[0]), LSCost(*map(jnp.asarray, problems[1:])), hp)
        return jax.tree.map(np.asarray, sol)


def test_a_parametric_barrier_matches_ipopt():
    ocp = _ocp()
    oracle = Oracle(ocp, rover_f, soft_cs=_cbf_cs)
    problems, hp = _problems(30, seed=3)
    sol = _solve64(ocp, problems, hp)
    binding, worst, slack_error = 0, 0.0, 0.0
    for i in range(len(hp)):
        u_ref, ok, g, _ = oracle.solve(Oracle.pack(*[a[i] for a in problems], hp[i]))
        assert ok
        barrier_rows = g[4::5]  # per stage: 4 wheel limits, then the soft row
        binding += int(np.any(np.abs(barrier_rows) < 1e-6))
        worst = max(worst, np.abs(sol.u[i, 0] - u_ref[0]).max())
        slack_error = max(slack_error, abs(sol.soft_violation[i] - oracle.last_slacks.max()))
    assert binding >= 10, f"the barrier binds in only {binding} of 30 problems"
    assert worst <= 1e-5, f"u0 error {worst:.3g}"
    assert slack_error <= 1e-6, f"slack error {slack_error:.3g}"
    assert sol.converged.mean() >= 0.9
    # Where the barrier can be held (all but a few problems here: IPOPT's slacks are zero
    # too), the penalty above its multipliers holds it exactly, every predicted step.
    held = sol.soft_violation <= 1e-6
    assert held.mean() >= 0.9
    h = np.sum((sol.x[:, :, :2] - hp[:, None, :2]) ** 2, -1) - hp[:, None, 2] ** 2
    assert np.all(h[held, 1:] >= (1 - GAMMA) * h[held, :-1] - 1e-6)


def _unreachable(x, x_next, u, p, k):
    """(1,) x_{k+1} at or left of a bound that starts at p[0] and moves 0.1 m left a stage:
    from rest, 1 m to the left in one step is too far."""
    return jnp.atleast_1d(x_next[0] - p[0] + 0.1 * k)


def test_an_unreachable_bound_is_violated_by_the_least_penalized_amount():
    ocp = _ocp(_unreachable, 1, penalty=100.0, soft_max=2.0)
    oracle = Oracle(ocp, rover_f, soft_cs=lambda x, xn, u, p, k: xn[0] - p[0] + 0.1 * k)
    problems, _ = _problems(6, seed=7)
    hp = problems[0][:, :1] - 1.0
    sol = _solve64(ocp, problems, hp)
    assert np.all(sol.converged)
    for i in range(6):
        u_ref, ok, _, _ = oracle.solve(Oracle.pack(*[a[i] for a in problems], hp[i]))
        assert ok
        # The forward command decides the violation; the others are tracked with weights
        # of 1e-2 and left almost free by it (a flat valley: compared loosely).
        assert np.abs(sol.u[i, :, 0] - u_ref[:, 0]).max() <= 1e-5
        assert sol.soft_violation[i] == pytest.approx(oracle.last_slacks.max(), abs=1e-6)
    assert np.all(sol.soft_violation > 0.5)


@pytest.mark.parametrize("directions", FORMS)
def test_gradients_through_an_active_barrier_match_ipopt_finite_differences(directions):
    ocp = _ocp()
    oracle = Oracle(ocp, rover_f, soft_cs=_cbf_cs)
    problems, hp = _problems(6, seed=5)
    J = implicit_jacobian(ocp, problems, hp)

    def barrier_binds(g):
        assert np.any(np.abs(g[4::5]) < 1e-6), "the barrier should bind"

    worst, compared, skipped = finite_difference_error(
        oracle, problems, J, barrier_binds, hp, directions=directions
    )
    assert skipped <= 0.1 * (compared + skipped)
    assert worst <= 1e-4, f"max |du0/dp - FD| = {worst:.3g}"


def test_an_ill_posed_soft_constraint_is_refused_naming_the_problem():
    with pytest.raises(ValueError, match="must return a vector"):
        _ocp(lambda x, xn, u, p, k: jnp.sum(x), 0)
    with pytest.raises(
        ValueError, match=r"soft\(x \(6,\), x_next \(6,\), u \(3,\), p \(2,\), k\) failed"
    ):
        _ocp(lambda x, xn, u, p, k: x[:3] + p, 2)
    with pytest.raises(ValueError, match="soft_penalty must be positive"):
        _ocp(penalty=0.0)
    with pytest.raises(ValueError, match="n_soft_params is set but"):
        low, high = action_bounds()
        OCP(rover_dynamics(X3), NX, NU, 0.1, 5, low, high, n_soft_params=3)
    ocp = _ocp()
    x0 = jnp.zeros((2, NX))
    cost = LSCost(jnp.zeros(NX + NU), jnp.ones(NX + NU), jnp.zeros(NX), jnp.ones(NX))
    with pytest.raises(ValueError, match=r"need constraint_params \(\.\.\., 3\)"):
        solve(ocp, x0, cost)
    with pytest.raises(ValueError, match=r"constraint_params must have shape \(2, 3\) or \(3,\)"):
        solve(ocp, x0, cost, constraint_params=jnp.zeros((2, 2)))
    with pytest.raises(ValueError, match="has no soft constraints"):
        plain = OCP(rover_dynamics(X3), NX, NU, 0.1, 5, *action_bounds())
        solve(plain, x0, cost, constraint_params=jnp.zeros(3))


def test_the_gauss_newton_model_differentiates_every_row_kind_exactly():
    """Linear (wheel-limit), h and two soft rows a stage: the model's constraint Jacobian,
    from the controls' directions and the slacks' constant columns, is the generic one."""
    import dataclasses

    from marlmpc.mpc import condense

    two = lambda x, x_next, u, p, k: jnp.concatenate([_cbf(x, x_next, u, p, k), x_next[:1] - 1.0])  # noqa: E731
    disk = lambda x, u: jnp.atleast_1d(0.04 - jnp.sum((x[:2] - 0.3) ** 2))  # noqa: E731
    ocp = dataclasses.replace(_ocp(soft=two), h=disk)
    problems, hp = _problems(3, seed=2)
    with jax.enable_x64(True):
        params = condense.Params(*map(jnp.asarray, problems), hp=jnp.asarray(hp))
        v = jnp.asarray(np.random.default_rng(0).uniform(-0.9, 0.9, (3, ocp.n_vars)))
        _, _, g, G = jax.vmap(lambda vi, pi: condense.gauss_newton(ocp, vi, pi))(v, params)
        generic = jax.vmap(jax.jacfwd(lambda vi, pi: condense.constraints(ocp, vi, pi)))
        np.testing.assert_allclose(G, generic(v, params), atol=1e-12)
        np.testing.assert_allclose(
            g, jax.vmap(lambda vi, pi: condense.constraints(ocp, vi, pi))(v, params), atol=1e-12
        )
    assert G.shape[2] == ocp.n_controls + ocp.horizon
