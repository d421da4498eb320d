"""State constraints of an MPC actor, as data: soft rows on its predicted states whose
parameters come from the agent's observation.

A :class:`StateConstraints` pairs the rows ``rows(x_k, x_{k+1}, u_k, p, k) -> (ns,)``
(feasible where <= 0; ``marlmpc.mpc.OCP.soft``) with ``params(obs) -> p``, which reads the
parameters p (a teammate's position and velocity, a pad's pose) off the agent's raw
observation. The environment, which knows its observation layout and its geometry, offers
named sets in ``AgentSpec.mpc_constraints``; a preset picks one (``actor.mpc_constraints``).
The MPC layer solves them soft, with one exact-penalty slack a stage, so every problem stays
feasible and a violation is measured (``Solution.soft_violation``) instead of failing.

Why barriers and not distances: the paper's MPC plans 2 steps of 20 ms, and a drone's
position hardly moves with the command within 40 ms (attitude, then acceleration, then
velocity, then position), so a bound on the predicted distance binds only once a collision
can no longer be avoided. The rows here are the discrete-time control-barrier condition

    h(x_{k+1}) >= (1 - gamma) h(x_k),   0 < gamma <= 1,

on a braking-distance barrier h = gap - v_c tau - v_c_+^2 / (2 a): the gap to the unsafe
set minus the distance the drone covers at its closing speed v_c during a reaction time tau
and while braking at deceleration a. h depends on the velocity, which the commands move
within a step, and h >= 0 means the drone can still stop before the set. The condition
lets h fall at most by the fraction gamma per control step, so the drone approaches an
obstacle ever slower and never crosses h = 0; from h < 0 it asks for a recovery at the same
rate. Where the condition cannot be met (the slack is positive) the exact penalty makes the
MPC brake as hard as its box allows.

Every problem stays feasible: the MPC sees each row r through ``saturate`` (0.9 soft_max
tanh(r / (0.9 soft_max))), which keeps its sign, so the feasible set is the same, and maps
any violation below the largest slack. Without it a drone closing at 3 m/s on its teammate
violated the separation row by more than the slack can take and no solve converged.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

Rows = Callable[[jax.Array, jax.Array, jax.Array, jax.Array, jax.Array], jax.Array]


@dataclass(frozen=True, eq=False)
class StateConstraints:
    """Soft constraints on an MPC actor's predicted states (hashed by identity).

    Attributes:
        name: what they keep the agent from (in errors and logs).
        rows: ``rows(x_k (nx,), x_{k+1} (nx,), u_k (nu,), p (n_params,), k) -> (ns,)``,
            feasible where <= 0, on every stage k < N (``marlmpc.mpc.OCP.soft``).
        n_params: length of p.
        params: ``params(obs (B, obs_dim)) -> (B, n_params)``: p from the agent's raw
            (unnormalized) observation, physical units.
        penalty: exact-penalty weight per unit of slack (``OCP.soft_penalty``). Large
            penalties stall the interior point: at the quadrotor's objective scale (~50)
            a penalty of 100 with ``soft_max`` 0.1 is a slope of ~250 on each slack, and a
            solve with one inactive row did not converge in 30 iterations (penalties up to
            30 did, in 9-18).
        soft_max: largest slack (``OCP.soft_max``), constraint units.
        dt: the MPC step in s the rows assume (a neighbour moves over the stages), or None
            where they do not depend on it; an actor with another ``mpc_dt`` is refused.
        exact_curvature: the solver setting ``SolverSettings.exact_curvature`` for these
            rows. False keeps the Gauss-Newton Hessian: at the paper's 2 x 20 ms horizon
            the evader constraints then cost 1.6x an unconstrained solve instead of 15x,
            to the same controls within 4e-5 (``benchmarks/mpc_soft.py``).
        stage_offset: control steps from the observation the parameters come from to the
            MPC's stage 0; the rows see stage k as k + stage_offset, so that a neighbour
            predicted from its observed position is where it will be. An actor that
            compensates a delay of d steps starts its MPC d steps after the observation
            and sets it to d (``make_mpc_actor``).
    """

    name: str
    rows: Rows
    n_params: int
    params: Callable[[jax.Array], jax.Array]
    penalty: float = 10.0
    soft_max: float = 0.5
    dt: float | None = None
    exact_curvature: bool = False
    stage_offset: int = 0

    def __post_init__(self) -> None:
        if not callable(self.rows) or not callable(self.params):
            raise TypeError(f"{self.name} constraints: rows and params must be callable")
        if self.n_params < 0:
            raise ValueError(f"{self.name} constraints: n_params must be >= 0")
        if self.stage_offset < 0:
            raise ValueError(f"{self.name} constraints: stage_offset must be >= 0")

    def saturated_rows(self, x, x_next, u, p, k) -> jax.Array:
        """The rows as the MPC sees them: ``saturate(rows(..., k + stage_offset), soft_max)``."""
        return saturate(self.rows(x, x_next, u, p, k + self.stage_offset), self.soft_max)

    def check_params(self, obs_dim: int) -> None:
        """Trace ``params`` on an abstract (2, obs_dim) observation; raise naming the
        problem if it fails or does not return (2, n_params)."""
        probe = jax.ShapeDtypeStruct((2, obs_dim), jnp.float32)
        try:
            out = jax.eval_shape(self.params, probe)
        except Exception as err:  # the env's function, traced on the documented shape
            raise ValueError(
                f"{self.name} constraints: params fails on an observation (B, {obs_dim}): {err}"
            ) from err
        if getattr(out, "shape", None) != (2, self.n_params):
            got = getattr(out, "shape", type(out).__name__)
            raise ValueError(
                f"{self.name} constraints: params returns {got} for (2, {obs_dim}) observations;"
                f" it must return (2, {self.n_params})"
            )


def saturate(rows: jax.Array, soft_max: float) -> jax.Array:
    """0.9 soft_max tanh(rows / (0.9 soft_max)): the same sign (feasible set), any
    violation below the largest slack ``soft_max``."""
    cap = 0.9 * soft_max
    return cap * jnp.tanh(rows / cap)


def braking_barrier(gap, closing_speed, decel: float, reaction_s: float):
    """h = gap - v_c tau - max(v_c, 0)^2 / (2 a) (m): the gap (m) left once a drone closing
    at ``closing_speed`` v_c (m/s) has reacted for ``reaction_s`` tau (s) and braked at
    ``decel`` a (m/s^2). Its first derivative is continuous (the Gauss-Newton model needs no
    more)."""
    v_plus = jnp.maximum(closing_speed, 0.0)
    return gap - closing_speed * reaction_s - v_plus**2 / (2.0 * decel)


def barrier_condition(h_now, h_next, gamma: float):
    """Row of the discrete-time barrier condition h_next >= (1 - gamma) h_now, <= 0 where
    it holds."""
    return (1.0 - gamma) * h_now - h_next


@dataclass(frozen=True)
class Geofence:
    """An axis-aligned box the drone must stay in, and how it brakes.

    Attributes:
        low, high: (3,) corners in m (world frame), shrunk by ``margin`` in the rows.
        margin: m kept from each face.
        decel_xy, decel_z: braking deceleration towards the walls and floor/ceiling, m/s^2.
        reaction_s: reaction time tau, s.
        gamma: barrier decay per control step.
    """

    low: tuple[float, float, float]
    high: tuple[float, float, float]
    margin: float = 0.05
    decel_xy: float = 1.0
    decel_z: float = 2.5
    reaction_s: float = 0.1
    gamma: float = 0.2

    def barriers(self, x: jax.Array) -> jax.Array:
        """(6,) braking barriers of the faces -x, +x, -y, +y, floor, ceiling of a quadrotor
        state x (12,) = [p, rpy, v, rates]."""
        p, v = x[:3], x[6:9]
        lo = jnp.asarray(self.low, x.dtype) + self.margin
        hi = jnp.asarray(self.high, x.dtype) - self.margin
        gaps = jnp.concatenate([p - lo, hi - p])
        closing = jnp.concatenate([-v, v])
        decel = jnp.asarray([self.decel_xy, self.decel_xy, self.decel_z] * 2, x.dtype)
        return braking_barrier(gaps, closing, decel, self.reaction_s)

    def rows(self, x: jax.Array, x_next: jax.Array) -> jax.Array:
        """(6,) barrier rows between x_k and x_{k+1}."""
        return barrier_condition(self.barriers(x), self.barriers(x_next), self.gamma)


@dataclass(frozen=True)
class Separation:
    """Keep a drone apart from a neighbour predicted at constant velocity.

    The neighbour's parameters are p = [position (3, m), velocity (3, m/s), present (1)];
    with present = 0 (a dead teammate) the row is inactive (-1).

    Attributes:
        distance: m the centres must stay apart.
        decel: braking deceleration along the line between them, m/s^2.
        reaction_s: reaction time tau, s.
        gamma: barrier decay per control step.
        dt: the MPC's step, s (the neighbour moves p[3:6] dt a stage).
    """

    distance: float
    decel: float = 1.0
    reaction_s: float = 0.1
    gamma: float = 0.2
    dt: float = 0.02

    def barrier(self, x: jax.Array, p: jax.Array, k) -> jax.Array:
        """Braking barrier (scalar, m) of a quadrotor state x (12,) at stage k."""
        other = p[:3] + (k * self.dt) * p[3:6]
        r = x[:3] - other
        dist = jnp.sqrt(jnp.sum(r**2) + 1e-6)
        closing = -jnp.dot(r, x[6:9] - p[3:6]) / dist
        return braking_barrier(dist - self.distance, closing, self.decel, self.reaction_s)

    def row(self, x: jax.Array, x_next: jax.Array, p: jax.Array, k) -> jax.Array:
        """Barrier row (scalar) between x_k and x_{k+1}; -1 without a neighbour."""
        cond = barrier_condition(self.barrier(x, p, k), self.barrier(x_next, p, k + 1), self.gamma)
        return jnp.where(p[6] > 0.5, cond, -jnp.ones_like(cond))


def attitude_braking(tilt_limit_rad: float, gravity: float = 9.81, fraction: float = 0.5) -> float:
    """Horizontal deceleration (m/s^2) a quadrotor can count on at a tilt limit: a
    ``fraction`` of g tan(tilt), the rest left for the attitude to swing over and for the
    task."""
    return float(fraction * gravity * np.tan(tilt_limit_rad))
