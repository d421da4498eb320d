"""A robot's MPC model: its optimal control problem and its cost-group table, as data.

An MPC actor needs, beyond the agent's observation length and action box, two things
about the robot it drives: the MPC problem (continuous dynamics f(x, u), sizes nx and nu,
optional constraints; ``marlmpc.mpc.OCP``) and which network outputs become which cost
weights and references (a ``marlmpc.policies.mpc_cost.CostParameterization``). An
:class:`MPCModel` holds both, so that a new robot needs no edit of ``DEFAULT_COSTS``:

    def point_mass_ocp(horizon: int, dt: float) -> OCP:
        return OCP(dynamics, nx=4, nu=2, dt=dt, horizon=horizon, u_lower=lo, u_upper=hi)

    model = MPCModel("point_mass", point_mass_ocp, {"position": CostGroup(...), ...})
    actor = make_mpc_actor(obs_dim, model, action_low, action_high, horizon=5, dt=0.1)

An environment hands its model to the learners through ``AgentSpec.custom_mpc``.
:func:`published_model` gives the paper's models (``AgentSpec.mpc_model`` /
``mpc_cost`` names) in the same form, and both go through :meth:`MPCModel.build`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from marlmpc.mpc.ocp import OCP
from marlmpc.policies.mpc_cost import DEFAULT_COSTS, CostGroup, CostParameterization

# The MPC problem of each published cost parameterization.
_MODEL_OF_COST = {"quadrotor": "quadrotor", "quadrotor_shared": "quadrotor", "rover": "rover"}


@dataclass(frozen=True, eq=False)
class MPCModel:
    """The MPC problem and cost table of one robot (hashed by identity, as ``OCP``).

    Attributes:
        name: what the robot is, in error messages (e.g. "unicycle").
        ocp: ``ocp(horizon, dt)`` -> the ``OCP`` over N = horizon stages of RK4 step dt
            (s). Its input box is replaced by the agent's action box when an actor is
            built (the MPC's u0 then maps onto the actions [-1, 1]); its other fields
            (dynamics, nx, nu, linear and nonlinear constraints) are kept.
        costs: {group: CostGroup} covering every component of y = [x (nx), u (nu)] once.
        gain_ocp: optional ``gain_ocp(horizon, dt)`` -> the same problem with one more,
            constant state that scales a model gain (nx + 1 states; the quadrotor's
            thrust), which an actor with gain adaptation estimates online
            (``marlmpc.policies.mpc_adaptation``); None: the model has none.
        gain_measured: with ``gain_ocp``, the state component whose one-step prediction
            error identifies the gain.
    """

    name: str
    ocp: Callable[[int, float], OCP]
    costs: CostParameterization
    gain_ocp: Callable[[int, float], OCP] | None = None
    gain_measured: int | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"MPCModel.name must be a non-empty string, got {self.name!r}")
        if not callable(self.ocp):
            raise TypeError(f"{self.name} MPC: ocp must be callable as ocp(horizon, dt)")
        if not isinstance(self.costs, dict) or not self.costs:
            raise TypeError(f"{self.name} MPC: costs must be a non-empty {{name: CostGroup}}")
        bad = sorted(k for k, g in self.costs.items() if not isinstance(g, CostGroup))
        if bad:
            raise TypeError(f"{self.name} MPC: cost groups {bad} are not CostGroup objects")
        if (self.gain_ocp is None) != (self.gain_measured is None):
            raise ValueError(f"{self.name} MPC: gain_ocp and gain_measured go together")
        # A copy: later changes of the caller's dict do not reach built actors' tables.
        object.__setattr__(self, "costs", dict(self.costs))

    def build(
        self, horizon: int, dt: float, action_low, action_high, gain_state: bool = False
    ) -> OCP:
        """The MPC problem over ``horizon`` stages of ``dt`` s whose input box is the
        agent's action box ``action_low``, ``action_high`` ((nu,) each, physical units);
        with ``gain_state`` the problem of ``gain_ocp``.

        Raises:
            TypeError: ``ocp`` does not return an ``OCP``.
            ValueError: the action bounds do not have shape (nu,), or the dynamics do
                not map a state (nx,) and controls (nu,) to a derivative (nx,); a gain
                state asked of a model without one.
        """
        if gain_state and self.gain_ocp is None:
            raise ValueError(f"{self.name} MPC has no model gain to adapt (MPCModel.gain_ocp)")
        make = self.gain_ocp if gain_state else self.ocp
        ocp = make(horizon, dt)
        if not isinstance(ocp, OCP):
            raise TypeError(
                f"{self.name} MPC: ocp({horizon}, {dt}) returned {type(ocp).__name__}, not an OCP"
            )
        low = np.asarray(action_low, np.float64)
        high = np.asarray(action_high, np.float64)
        if low.shape != (ocp.nu,) or high.shape != (ocp.nu,):
            raise ValueError(
                f"{self.name} MPC has {ocp.nu} controls, action bounds have {low.shape}"
            )
        check_dynamics(ocp, self.name)
        return dataclasses.replace(ocp, u_lower=low, u_upper=high)


def check_dynamics(ocp: OCP, name: str = "MPC") -> None:
    """Trace ``ocp.dynamics`` (and ``ocp.h``) once on an abstract float32 state (nx,) and
    controls (nu,), without computing anything, and raise if the result has the wrong
    shape: f must return xdot (nx,), h a vector (nh,).

    Raises:
        ValueError: the function fails on such inputs or returns another shape.
    """
    x = jax.ShapeDtypeStruct((ocp.nx,), jnp.float32)
    u = jax.ShapeDtypeStruct((ocp.nu,), jnp.float32)
    for label, fn, ok, want in (
        ("dynamics", ocp.dynamics, lambda s: s == (ocp.nx,), f"({ocp.nx},)"),
        ("h", ocp.h, lambda s: len(s) == 1, "(nh,)"),
    ):
        if fn is None:
            continue
        try:
            out = jax.eval_shape(fn, x, u)
        except Exception as err:  # any tracing error: name the function and its inputs
            raise ValueError(
                f"{name} {label} fails on a state ({ocp.nx},) and controls ({ocp.nu},): {err}"
            ) from err
        shape = getattr(out, "shape", None)
        if shape is None or not ok(tuple(shape)):
            got = tuple(shape) if shape is not None else type(out).__name__
            raise ValueError(
                f"{name} {label} returns {got} for a state ({ocp.nx},) and controls"
                f" ({ocp.nu},); it must return {want}"
            )


def published_model(cost: str, drone_mass: float = 0.0406) -> MPCModel:
    """The paper's MPC model of published cost parameterization ``cost`` (a key of
    ``DEFAULT_COSTS``): the quadrotor (``drone_mass`` in kg) or the X3 rover."""
    if cost not in DEFAULT_COSTS:
        raise ValueError(f"no MPC cost {cost!r}; known: {', '.join(DEFAULT_COSTS)}")
    # Imported here: the published models pull in the quadrotor and rover dynamics.
    from marlmpc.mpc.models import quadrotor_ocp, rover_ocp

    if _MODEL_OF_COST[cost] == "quadrotor":

        def ocp(horizon: int, dt: float) -> OCP:
            return quadrotor_ocp(horizon=horizon, dt=dt, mass=drone_mass)

        def gain_ocp(horizon: int, dt: float) -> OCP:
            return quadrotor_ocp(horizon=horizon, dt=dt, mass=drone_mass, thrust_gain_state=True)

        # The thrust gain shows in the vertical velocity, state 8 of [p, rpy, v, rates].
        return MPCModel("quadrotor", ocp, DEFAULT_COSTS[cost], gain_ocp, gain_measured=8)

    def rover(horizon: int, dt: float) -> OCP:
        return rover_ocp(horizon=horizon, dt=dt)

    return MPCModel(_MODEL_OF_COST[cost], rover, DEFAULT_COSTS[cost])
