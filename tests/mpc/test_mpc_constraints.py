"""A nonlinear inequality constraint: the rover keeps out of a disk, against IPOPT."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from mpc_oracle import Oracle, finite_difference_error, implicit_jacobian, rover_f

from marlmpc.dynamics.mecanum import X3, wheel_matrix
from marlmpc.dynamics.rover import NU, NX, action_bounds, rover_dynamics
from marlmpc.mpc import OCP, LSCost, solve

CENTER = np.array([0.3, 0.0])
RADIUS = 0.25


FORMS = [pytest.param(None, marks=pytest.mark.slow, id="full"), pytest.param(4, id="directions")]
"""Finite differences of every parameter (slow tier), or along 4 random directions a problem."""


def _disk(x, u):
    return jnp.atleast_1d(RADIUS**2 - jnp.sum((x[:2] - jnp.asarray(CENTER, x.dtype)) ** 2))


def _disk_cs(x, u):
    return RADIUS**2 - (x[0] - CENTER[0]) ** 2 - (x[1] - CENTER[1]) ** 2


def _ocp():
    low, high = action_bounds()
    d = wheel_matrix(X3)
    lim = np.full(4, X3.omega_max)
    zeros = np.zeros((4, NX))
    return OCP(rover_dynamics(X3), NX, NU, 0.1, 5, low, high, zeros, d, -lim, lim, h=_disk)


def _problems(count: int, seed: int):
    """Start left of the disk, 0.05-0.15 m off its centre line, and drive fast to a goal
    behind it on the same side: the disk binds, and passing it on that side is the only
    local minimum (on the centre line, left and right would be two)."""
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
    return x0, yref, W, yref_N, W_N


def test_disk_avoidance_matches_ipopt():
    ocp = _ocp()
    oracle = Oracle(ocp, rover_f, h_cs=_disk_cs)
    count = 40
    problems = _problems(count, seed=3)
    with jax.enable_x64(True):
        sol = jax.jit(lambda x, c: solve(ocp, x, c))(
            jnp.asarray(problems[0]), LSCost(*[jnp.asarray(a) for a in problems[1:]])
        )
        u, x = np.asarray(sol.u), np.asarray(sol.x)
    binding = 0
    worst = 0.0
    for i in range(count):
        p = Oracle.pack(*[a[i] for a in problems])
        u_ref, ok, g, _ = oracle.solve(p)
        assert ok
        binding += int(np.any(np.abs(g[4::5]) < 1e-6))
        worst = max(worst, np.abs(u[i, 0] - u_ref[0]).max())
        assert oracle.violation(u[i], p) <= 1e-6
    dist = np.linalg.norm(x[:, :-1, :2] - CENTER, axis=-1)
    assert dist.min() >= RADIUS - 1e-6
    assert binding >= count // 3, f"disk binding in only {binding} of {count} problems"
    assert worst <= 1e-5, f"u0 error {worst:.3g}"
    assert np.asarray(sol.converged).mean() >= 0.9


@pytest.mark.parametrize("directions", FORMS)
def test_disk_avoidance_gradients_match_ipopt_finite_differences(directions):
    ocp = _ocp()
    oracle = Oracle(ocp, rover_f, h_cs=_disk_cs)
    count = 2
    problems = _problems(count, seed=5)

    J = implicit_jacobian(ocp, problems)
    assert np.all(np.isfinite(J))

    def disk_binds(g):
        assert np.any(np.abs(g[4::5]) < 1e-6), "the disk should bind"

    worst, compared, skipped = finite_difference_error(
        oracle, problems, J, disk_binds, directions=directions
    )
    assert skipped <= 0.1 * (compared + skipped)
    assert worst <= 1e-4, f"max |du0/dp - FD| = {worst:.3g}"
