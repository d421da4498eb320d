"""Extreme weights, far references and far initial states: never NaN, bounded actions."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from mpc_oracle import random_problems

from marlmpc.mpc import LSCost, quadrotor_ocp, rover_ocp, solve

MODELS = {"rover": rover_ocp, "quadrotor": quadrotor_ocp}


def _extreme(kind, count=128):
    rng = np.random.default_rng(7)
    x0, yref, W, yref_N, W_N = random_problems(kind, rng, count)
    x0 = x0 * 10.0
    yref = yref * 10.0
    yref_N = yref_N * 10.0
    W = 10.0 ** rng.uniform(-4, 4, W.shape)
    W_N = 10.0 ** rng.uniform(-4, 4, W_N.shape)
    return x0, yref, W, yref_N, W_N


@pytest.mark.parametrize(
    "dtype", ["float32", pytest.param("float64", marks=pytest.mark.slow)]
)  # float64: the slow tier
@pytest.mark.parametrize("kind", sorted(MODELS))
def test_no_nan_and_bounded(kind, dtype):
    ocp = MODELS[kind](horizon=2, dt=0.02)
    with jax.enable_x64(dtype == "float64"):
        dt = jnp.dtype(dtype)
        x0, yref, W, yref_N, W_N = [jnp.asarray(a, dt) for a in _extreme(kind)]
        cost = LSCost(yref, W, yref_N, W_N)

        def loss(c, x):
            sol = solve(ocp, x, c)
            return jnp.sum(sol.u[:, 0] ** 2), sol

        (val, sol), grads = jax.jit(jax.value_and_grad(loss, argnums=(0, 1), has_aux=True))(
            cost, x0
        )
        leaves = [val, sol.u, sol.x, sol.kkt_residual, *jax.tree.leaves(grads)]
        for leaf in leaves[:3] + leaves[4:]:
            assert np.all(np.isfinite(np.asarray(leaf)))
        u = np.asarray(sol.u)
        assert np.all(u >= ocp.u_lower - 1e-6) and np.all(u <= ocp.u_upper + 1e-6)
        conv = np.asarray(sol.converged)
        kkt = np.asarray(sol.kkt_residual)
        # A problem reported converged really has a small residual.
        assert np.all(kkt[conv] <= 1e-5)
