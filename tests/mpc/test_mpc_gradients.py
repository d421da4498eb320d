"""Implicit gradients of u0 against central finite differences of the IPOPT solution."""

import numpy as np
import pytest
from mpc_oracle import (
    Oracle,
    finite_difference_error,
    implicit_jacobian,
    quadrotor_f,
    random_problems,
    rover_f,
)

from marlmpc.mpc import quadrotor_ocp, rover_ocp

COUNT = 20
MODELS = {"rover": (rover_ocp, rover_f), "quadrotor": (quadrotor_ocp, quadrotor_f())}
FORMS = [pytest.param(None, marks=pytest.mark.slow, id="full"), pytest.param(4, id="directions")]
"""Finite differences of every parameter (slow tier), or along 4 random directions a problem."""


@pytest.mark.parametrize("directions", FORMS)
@pytest.mark.parametrize("kind", sorted(MODELS))
def test_gradients_match_ipopt_finite_differences(kind, directions):
    make_ocp, f_cs = MODELS[kind]
    ocp = make_ocp(horizon=2, dt=0.02)
    oracle = Oracle(ocp, f_cs)
    problems = random_problems(kind, np.random.default_rng(1), COUNT)
    J = implicit_jacobian(ocp, problems)
    assert np.all(np.isfinite(J))
    worst, compared, skipped = finite_difference_error(oracle, problems, J, directions=directions)
    assert skipped <= 0.1 * (compared + skipped)
    assert worst <= 1e-4, f"max |du0/dp - FD| = {worst:.3g}"
