"""The paper's MPC rover model (eq. x3_mpc_dynamics) on crafted states."""

import jax.numpy as jnp
import numpy as np

from marlmpc.dynamics import rover


def test_kinematics_and_lag():
    f = rover.rover_dynamics()
    x = jnp.array([1.0, 2.0, np.pi / 2, 0.5, 0.2, 1.0])
    u = jnp.array([1.0, 0.0, -1.0])
    xdot = f(x, u)
    # Heading 90 deg: body forward is world +y, body left is world -x.
    np.testing.assert_allclose(xdot[:3], [-0.2, 0.5, 1.0], atol=1e-6)
    np.testing.assert_allclose(xdot[3:], (u - x[3:]) / 0.1, atol=1e-5)
    low, high = rover.action_bounds()
    np.testing.assert_allclose(high, [1.0, 1.0, 5.0])
    np.testing.assert_allclose(low, -high)
