"""The MPC solution against CasADi + IPOPT (tol 1e-10) on the identical RK4 NLP."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from mpc_oracle import Oracle, quadrotor_f, random_problems, rover_f

from marlmpc.mpc import LSCost, quadrotor_ocp, rover_ocp, solve

COUNT = 300
MODELS = {"rover": (rover_ocp, rover_f), "quadrotor": (quadrotor_ocp, quadrotor_f())}


@pytest.fixture(scope="module", params=sorted(MODELS))
def reference(request):
    kind = request.param
    make_ocp, f_cs = MODELS[kind]
    ocp = make_ocp(horizon=2, dt=0.02)
    oracle = Oracle(ocp, f_cs)
    problems = random_problems(kind, np.random.default_rng(0), COUNT)
    packed = [Oracle.pack(*[a[i] for a in problems]) for i in range(COUNT)]
    sols = [oracle.solve(p) for p in packed]
    assert all(s[1] for s in sols), "IPOPT failed on a reference problem"
    u_ref = np.stack([s[0] for s in sols])
    active = np.array([s[3].any() for s in sols])
    return kind, ocp, oracle, problems, packed, u_ref, active


def _solve(ocp, problems, dtype):
    x0, yref, W, yref_N, W_N = [jnp.asarray(a, dtype) for a in problems]
    return jax.jit(lambda x, c: solve(ocp, x, c))(x0, LSCost(yref, W, yref_N, W_N))


def test_reference_set_has_active_constraints(reference):
    *_, active = reference
    assert active.mean() >= 1 / 3


def test_float64_matches_ipopt(reference):
    _, ocp, oracle, problems, packed, u_ref, _ = reference
    with jax.enable_x64(True):
        sol = _solve(ocp, problems, jnp.float64)
        u = np.asarray(sol.u)
    assert np.abs(u[:, 0] - u_ref[:, 0]).max() <= 1e-5
    assert max(oracle.violation(u[i], packed[i]) for i in range(COUNT)) <= 1e-6
    assert np.asarray(sol.converged).mean() >= 0.95


def test_float32_matches_ipopt(reference):
    _, ocp, _, problems, _, u_ref, _ = reference
    sol = _solve(ocp, problems, jnp.float32)
    err = np.abs(np.asarray(sol.u)[:, 0] - u_ref[:, 0]).max(axis=1)
    assert np.all(np.isfinite(err))
    assert err.max() <= 1e-3, f"float32 u0 error {err.max():.3g}"
