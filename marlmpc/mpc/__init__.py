"""marlmpc.mpc: a batched, differentiable MPC layer (condensed SQP / interior point in JAX).

``OCP`` (the problem: dynamics function, sizes, input box, linear constraints), ``LSCost``,
``SolverSettings`` and ``solve`` need only JAX: the layer works for one's own dynamics
without crazyflow. ``quadrotor_ocp`` and ``rover_ocp`` (the paper's models,
``marlmpc.mpc.models``) load on first use; the quadrotor's coefficients come from crazyflow.
"""

from marlmpc.mpc.ocp import OCP, LSCost, Solution, SolverSettings
from marlmpc.mpc.solve import solve

_MODELS = ("quadrotor_ocp", "rover_ocp")

__all__ = ["OCP", "LSCost", "Solution", "SolverSettings", "solve", *_MODELS]


def __getattr__(name: str):
    if name in _MODELS:
        from marlmpc.mpc import models

        return getattr(models, name)
    raise AttributeError(f"module 'marlmpc.mpc' has no attribute {name!r}")
