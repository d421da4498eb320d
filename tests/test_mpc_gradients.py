"""Implicit gradients of u0 against central finite differences of the IPOPT solution."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from mpc_oracle import Oracle, quadrotor_f, random_problems, rover_f

from marlmpc.mpc import LSCost, quadrotor_ocp, rover_ocp, solve

COUNT = 50
MODELS = {"rover": (rover_ocp, rover_f), "quadrotor": (quadrotor_ocp, quadrotor_f())}


def _u0(ocp, x0, yref, W, yref_N, W_N):
    return solve(ocp, x0, LSCost(yref, W, yref_N, W_N)).u[..., 0, :]


@pytest.mark.slow
@pytest.mark.parametrize("kind", sorted(MODELS))
def test_gradients_match_ipopt_finite_differences(kind):
    make_ocp, f_cs = MODELS[kind]
    ocp = make_ocp(horizon=2, dt=0.02)
    oracle = Oracle(ocp, f_cs)
    problems = random_problems(kind, np.random.default_rng(1), COUNT)
    with jax.enable_x64(True):
        args = [jnp.asarray(a, jnp.float64) for a in problems]
        jac_fn = jax.jit(jax.vmap(jax.jacrev(lambda *a: _u0(ocp, *a), argnums=(0, 1, 2, 3, 4))))
        jac = jac_fn(*args)
        # Same order as Oracle.pack: x0, yref, W, yref_N, W_N.
        J = np.concatenate([np.asarray(j).reshape(COUNT, ocp.nu, -1) for j in jac], axis=2)
    assert np.all(np.isfinite(J))
    worst, compared, skipped = 0.0, 0, 0
    for i in range(COUNT):
        p = Oracle.pack(*[a[i] for a in problems])
        u_base, _, _, act = oracle.solve(p)
        for j in range(p.size):
            h = 1e-5 * max(1.0, abs(p[j]))
            pp, pm = p.copy(), p.copy()
            pp[j] += h
            pm[j] -= h
            up, _, _, act_p = oracle.solve(pp, u_base)
            um, _, _, act_m = oracle.solve(pm, u_base)
            forward, backward = (up[0] - u_base[0]) / h, (u_base[0] - um[0]) / h
            # A kink (active-set change inside the step) shows as one-sided slopes that differ.
            changed = not (np.array_equal(act, act_p) and np.array_equal(act, act_m))
            if changed or np.abs(forward - backward).max() > 1e-4:
                skipped += 1
                continue
            compared += 1
            worst = max(worst, np.abs(0.5 * (forward + backward) - J[i, :, j]).max())
    assert skipped <= 0.1 * (compared + skipped)
    assert worst <= 1e-4, f"max |du0/dp - FD| = {worst:.3g}"
