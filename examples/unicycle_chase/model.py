"""The pursuers' robot: a unicycle with acceleration and turn-rate commands, its MPC model
and the cost table of its MPC actor.

State x = [px, py (m), theta (rad), v (m/s, forward)], controls u = [a (m/s^2), omega
(rad/s)]; linear drag bounds the speed at a_max / DRAG. The env simulates the same
dynamics (one RK4 step per env step), so the MPC's model is exact up to its own step.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from marlmpc.mpc import OCP
from marlmpc.policies.mpc_cost import CostGroup
from marlmpc.policies.mpc_model import MPCModel

NX, NU = 4, 2
ACTION_HIGH = (2.0, 3.0)  # a (m/s^2), omega (rad/s); the box is symmetric
ACTION_LOW = tuple(-h for h in ACTION_HIGH)
DRAG = 1.0  # 1/s: top speed 2 m/s


def unicycle(x: jax.Array, u: jax.Array) -> jax.Array:
    """xdot (4,) of state x (4,) under controls u (2,)."""
    _, _, theta, v = x
    a, omega = u
    return jnp.stack([v * jnp.cos(theta), v * jnp.sin(theta), omega, a - DRAG * v])


def rk4(x: jax.Array, u: jax.Array, dt: float) -> jax.Array:
    """One RK4 step of ``unicycle`` over dt s; x (..., 4), u (..., 2), batched over the
    leading axes."""
    f = jnp.vectorize(unicycle, signature="(4),(2)->(4)")
    k1 = f(x, u)
    k2 = f(x + 0.5 * dt * k1, u)
    k3 = f(x + 0.5 * dt * k2, u)
    k4 = f(x + dt * k3, u)
    return x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def unicycle_ocp(horizon: int, dt: float) -> OCP:
    """The MPC problem over ``horizon`` stages of ``dt`` s (the actor replaces the input box
    by the agent's action box, here the same one)."""
    return OCP(unicycle, NX, NU, dt, horizon, u_lower=ACTION_LOW, u_upper=ACTION_HIGH)


# y = [px, py, theta, v, a, omega]: one set of weights and references for every stage.
# The untrained actor (weight_init, log10) tracks its heading and speed references and
# holds its position only loosely: at rest a unicycle cannot move sideways, so a
# position reference beside it hardly moves the controls, a heading reference turns it.
COSTS = {
    "position": CostGroup(
        (0, 1), (-2.0, 2.0), "relative", (-1.0,), (1.0,), stages="shared", weight_init=(-1.0,)
    ),
    # Heading relative: theta is not wrapped, an absolute reference would be ambiguous.
    "heading": CostGroup(
        (2,), (-2.0, 2.0), "relative", (-1.5,), (1.5,), stages="shared", weight_init=(0.5,)
    ),
    "speed": CostGroup(
        (3,), (-2.0, 2.0), "absolute", (0.0,), (2.0,), stages="shared", weight_init=(0.0,)
    ),
    "controls": CostGroup((4, 5), (-2.0, 1.0), "box", stages="shared", weight_init=(-1.0,)),
}

UNICYCLE = MPCModel("unicycle", unicycle_ocp, COSTS)
"""What ``AgentSpec.custom_mpc`` of a pursuer holds: an MPC actor drives this model."""
