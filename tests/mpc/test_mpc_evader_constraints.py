"""The evaders' soft state constraints (``marlmpc.envs.pursuit_evasion.constraints``) in
the MPC layer against IPOPT on the same soft NLP (one slack a stage), at the actor's solver
settings (Gauss-Newton curvature)."""

import casadi as cs
import numpy as np
import pytest
from mpc_oracle import (
    Oracle,
    quadrotor_f,
    random_problems,
    safe_quadrotor_actor,
    soft_solves_against_ipopt,
)

from marlmpc.envs.pursuit_evasion.constraints import evader_barriers
from marlmpc.policies.mpc_constraints import Separation

FORMS = [pytest.param(None, marks=pytest.mark.slow, id="full"), pytest.param(4, id="directions")]
"""Finite differences of every parameter (slow tier), or along 4 random directions a problem."""


@pytest.fixture(scope="module")
def evader():
    """(the constrained evader actor, IPOPT on its soft NLP with the CasADi mirror rows)."""
    env, cons, actor = safe_quadrotor_actor("pursuit_evasion", "evader_0", n_worlds=4, level=10)
    sep, fence = evader_barriers(env.cfg, env.levels)
    oracle = Oracle(actor.ocp, quadrotor_f(), soft_cs=_evader_rows_cs(cons, sep, fence))
    return actor, oracle


def _evader_rows_cs(cons, sep: Separation, fence):
    """CasADi mirror of the evader rows (saturated as the MPC sees them), for IPOPT."""
    cap = 0.9 * cons.soft_max

    def brake(gap, closing, decel, tau):
        return gap - closing * tau - cs.fmax(closing, 0) ** 2 / (2 * decel)

    def h_sep(x, p, k):
        other = p[:3] + k * sep.dt * p[3:6]
        r = x[:3] - other
        dist = cs.sqrt(cs.sumsqr(r) + 1e-6)
        closing = -cs.dot(r, x[6:9] - p[3:6]) / dist
        return brake(dist - sep.distance, closing, sep.decel, sep.reaction_s)

    def h_fence(x):
        lo = np.asarray(fence.low) + fence.margin
        hi = np.asarray(fence.high) - fence.margin
        decel = [fence.decel_xy, fence.decel_xy, fence.decel_z]
        out = [brake(x[i] - lo[i], -x[6 + i], decel[i], fence.reaction_s) for i in range(3)]
        out += [brake(hi[i] - x[i], x[6 + i], decel[i], fence.reaction_s) for i in range(3)]
        return cs.vertcat(*out)

    def rows(x, x_next, u, p, k):
        sep_row = (1 - sep.gamma) * h_sep(x, p, k) - h_sep(x_next, p, k + 1)
        fence_rows = (1 - fence.gamma) * h_fence(x) - h_fence(x_next)
        return cap * cs.tanh(cs.vertcat(sep_row, fence_rows) / cap)

    return rows


def _approach_problems(count: int, seed: int):
    """Evaders at 1 m height flying at 1-2 m/s towards a teammate 0.6-0.9 m ahead, with
    a reference beyond it (the separation binds), float64."""
    rng = np.random.default_rng(seed)
    x0, yref, W, yref_N, W_N = random_problems("quadrotor", rng, count)
    x0[:, :3] = [0.0, 0.0, 1.0]
    x0[:, 3:6] *= 0.2
    x0[:, 6:9] = 0.0
    x0[:, 6] = rng.uniform(1.0, 2.0, count)
    yref[:, :, 0], yref_N[:, 0] = 2.0, 2.0
    yref[:, :, 2], yref_N[:, 2] = 1.0, 1.0
    mate = np.zeros((count, 7))
    mate[:, 0] = rng.uniform(0.6, 0.9, count)
    mate[:, 1] = rng.uniform(-0.1, 0.1, count)
    mate[:, 2] = 1.0
    mate[:, 6] = 1.0
    return (x0, yref, W, yref_N, W_N), mate


def test_the_evader_constraints_match_ipopt_on_the_same_soft_problem(evader):
    actor, oracle = evader
    problems, mate = _approach_problems(12, seed=4)
    binding, worst, compared = soft_solves_against_ipopt(actor, oracle, problems, mate, 0, 7)
    assert binding >= 6, f"the separation binds in only {binding} of 12 problems"
    assert compared >= 6, f"only {compared} of 12 solves converged"
    assert worst <= 1e-4, f"u0 error {worst:.3g}"


@pytest.mark.parametrize("directions", FORMS)
def test_gradients_through_the_evader_constraints_match_ipopt_finite_differences(
    evader, directions
):
    from mpc_oracle import finite_difference_error, implicit_jacobian

    actor, oracle = evader
    problems, mate = _approach_problems(4, seed=6)
    J = implicit_jacobian(actor.ocp, problems, mate)
    binding = []

    def count_binding(g):
        binding.append(oracle.last_slacks.max() > 1e-6 or bool(np.any(np.abs(g[0::7]) < 1e-6)))

    worst, compared, skipped = finite_difference_error(
        oracle, problems, J, count_binding, mate, directions=directions
    )
    assert sum(binding) >= 2, f"the separation binds in {sum(binding)} of 4 problems"
    assert compared >= (200 if directions is None else 14) and skipped <= 0.1 * (compared + skipped)
    assert worst <= 1e-4, f"max |du0/dp - FD| = {worst:.3g}"
