"""The so_rpy MPC model against crazyflow's own implementation and coefficients."""

import crazyflow  # noqa: F401
import jax.numpy as jnp
import numpy as np
import pytest
from crazyflow.dynamics.core import load_params
from crazyflow.dynamics.so_rpy.dynamics import dynamics_euler

from marlmpc.dynamics import quadrotor as q


def test_coefficients_come_from_crazyflow():
    p = q.so_rpy_params(0.05)
    ref = load_params("so_rpy", "cf2x_T350")
    assert p.mass == 0.05
    np.testing.assert_allclose(p.rpy_coef, ref["rpy_coef"])
    np.testing.assert_allclose(p.cmd_rpy_coef, ref["cmd_rpy_coef"])
    np.testing.assert_allclose(p.cmd_f_coef, ref["cmd_f_coef"])
    assert p.thrust_max_total == pytest.approx(4 * float(ref["thrust_max"]))


def test_matches_crazyflow_dynamics_euler():
    rng = np.random.default_rng(0)
    p = q.so_rpy_params()
    ref = load_params("so_rpy", "cf2x_T350")
    f = q.so_rpy_dynamics(p)
    for _ in range(5):
        x = rng.normal(size=12) * 0.5
        u = np.concatenate([rng.normal(size=3) * 0.3, [0.4]])
        out = dynamics_euler(
            jnp.asarray(x[0:3]),
            jnp.asarray(x[3:6]),
            jnp.asarray(x[6:9]),
            jnp.asarray(x[9:12]),
            jnp.asarray(u),
            mass=p.mass,
            gravity_vec=ref["gravity_vec"],
            acc_coef=ref["acc_coef"],
            cmd_f_coef=ref["cmd_f_coef"],
            rpy_coef=ref["rpy_coef"],
            rpy_rates_coef=ref["rpy_rates_coef"],
            cmd_rpy_coef=ref["cmd_rpy_coef"],
        )
        np.testing.assert_allclose(
            f(jnp.asarray(x), jnp.asarray(u)), np.concatenate(out), rtol=1e-5, atol=1e-5
        )


def test_hover_is_an_equilibrium_and_bounds():
    p = q.so_rpy_params()
    u = jnp.array([0.0, 0.0, 0.0, q.hover_thrust(p)])
    np.testing.assert_allclose(q.so_rpy_dynamics(p)(jnp.zeros(12), u), 0.0, atol=1e-5)
    low, high = q.action_bounds()
    assert low.shape == high.shape == (4,)
    np.testing.assert_allclose(high[:3], [np.pi / 6, np.pi / 6, np.pi])
    assert low[3] < q.hover_thrust(p) < high[3] <= p.thrust_max_total
    with pytest.raises(ValueError, match="mass must be positive"):
        q.so_rpy_params(0.0)
