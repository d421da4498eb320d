"""The MPC actor of MA-AC-MPC: MLP -> bounded MPC cost parameters -> MPC -> Gaussian mean.

The network's outputs become the MPC's least-squares cost (``marlmpc.mpc.LSCost``) through
the model's :class:`~marlmpc.policies.mpc_cost.CostParameterization` (weights, references,
stage-wise or shared, initial values; the published ones are
``marlmpc.policies.mpc_cost.DEFAULT_COSTS``). A robot of one's own is an
:class:`~marlmpc.policies.mpc_model.MPCModel` (its MPC problem and cost table), passed to
:func:`make_mpc_actor` in place of a published name.

The MPC's first control u0 (physical units) is normalized to [-1, 1] with the agent's
action bounds and is the mean of a Gaussian with a learned state-independent log-std.
The solver is warm-started from the previous solution of the same world (``warm``); a
fresh episode starts from the input references, as ``marlmpc.mpc.solve`` does.

Delay compensation (``delay_steps`` k > 0, off in the published presets): when a command
acts k control steps after the state it was computed from was measured, the MPC must plan
from the state at the time its command acts. The actor keeps the last k commands it sent
(``record``, in its carried ``warm``) and starts the MPC from the observed state propagated
through them, oldest first, by its own RK4 model (as deployed MPCs compensate a known
input delay). Commands not yet sent in the episode are skipped. With k = 0 the actor is
exactly the published one.

Thrust adaptation (``adaptation``, a :class:`~marlmpc.policies.mpc_adaptation.
GainAdaptation`; off in the published presets): the MPC plans on the model with the
thrust gain as a 13th state, which the actor estimates online from its one-step
prediction error of the vertical velocity (``marlmpc.policies.mpc_adaptation``) and carries
in ``warm["gain"]``. Fresh episodes start at the model's gain; the network sees nothing
new, so a trained actor's parameters serve unchanged.

State constraints (``constraints``, a :class:`~marlmpc.policies.mpc_constraints.
StateConstraints`; none in the published presets) add soft rows on the predicted states to
the MPC, with parameters read off the agent's raw observation (``context``: callers that
standardize the observation for the network pass the raw one beside it). The largest slack
of each solve is ``ActorOutput.violation``.

A solve flagged not converged (``ActorOutput.converged`` false, counted in MAPPO's
``mpc_nonconverged`` metrics) still yields a defined, bounded action: the solver's last
iterate, which stays inside the input box (interior point), normalized and clipped to
[-1, 1]; the Gaussian mean is that value.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from marlmpc.mpc.condense import rk4_step
from marlmpc.mpc.ocp import OCP, LSCost, SolverSettings
from marlmpc.mpc.solve import solve
from marlmpc.policies.actors import ActorOutput
from marlmpc.policies.mpc_adaptation import GainAdaptation
from marlmpc.policies.mpc_constraints import StateConstraints
from marlmpc.policies.mpc_cost import DEFAULT_COSTS, CostLayout, build_layout, with_overrides
from marlmpc.policies.mpc_model import MPCModel, published_model
from marlmpc.policies.networks import mlp_apply, mlp_init


@struct.dataclass
class Linearization:
    """First-order model of an MPC actor's mean around one call (B samples).

    Attributes:
        raw: (B, n_params) raw network outputs of that call.
        mean: (B, act_dim) the Gaussian mean it gave (normalized first MPC control).
        jac: (B, act_dim, n_params) d mean / d raw at that call's MPC solution.
    """

    raw: jax.Array
    mean: jax.Array
    jac: jax.Array


# Output-layer gain of the untrained actor without a prior: small, so that every cost
# parameter starts near the middle of its range (the quadrotor then hovers). At the output
# spread of the authors' PyTorch initialization the untrained evader's commands started
# saturated (roll at the box in 55-100 % of states, zero gradient there) and a run from
# that start did not raise its win rate in 20 iterations (docs/fidelity.md).
DEFAULT_OUT_GAIN = 0.01
# Named groups of cost components (indices into y = [x, u]) per MPC model.
COST_GROUPS = {
    model: {name: g.components for name, g in DEFAULT_COSTS[model].items()}
    for model in ("quadrotor", "rover")
}


@dataclass(frozen=True, eq=False)
class MPCActor:
    """Hierarchical actor: planner MLP on the observation, MPC on the agent's own model.

    Attributes:
        obs_dim: observation length.
        ocp: the agent's MPC problem (its input box equals the agent's action bounds).
        action_low, action_high: (act_dim,) physical values of actions -1 and +1.
        layout: where each cost entry comes from in the network's outputs.
        hidden: hidden widths of the planner MLP.
        log_std_init: (act_dim,) initial log-std.
        settings: MPC solver settings.
        out_gain: scale of the output layer's initial weights (0 when the layout sets a
            prior, so that the untrained actor is exactly that prior).
        delay_steps: k, control steps between a measurement and the action of the command
            computed from it (0: no delay compensation).
        constraints: soft state constraints of the MPC (their rows are ``ocp.soft``), or
            None.
        adaptation: the online estimate of the model's gain state (``ocp`` is then the
            model with that state last), or None.
    """

    obs_dim: int
    ocp: OCP
    action_low: np.ndarray
    action_high: np.ndarray
    layout: CostLayout
    hidden: tuple[int, ...] = (256, 256)
    log_std_init: tuple[float, ...] = (-0.5,)
    settings: SolverSettings = SolverSettings()
    out_gain: float = DEFAULT_OUT_GAIN
    delay_steps: int = 0
    constraints: StateConstraints | None = None
    adaptation: GainAdaptation | None = None

    def __post_init__(self):
        if self.delay_steps < 0:
            raise ValueError(f"delay_steps must be >= 0, got {self.delay_steps}")

    @property
    def state_dim(self) -> int:
        """Length of the observed MPC state ``mpc_x0`` (the model's states less a gain
        state the actor estimates)."""
        return self.ocp.nx - (self.adaptation is not None)

    @property
    def act_dim(self) -> int:
        return self.ocp.nu

    @property
    def n_params(self) -> int:
        """Number of network outputs (cost parameters)."""
        return self.layout.n_params

    def init(self, key: jax.Array) -> dict:
        net = mlp_init(key, (self.obs_dim, *self.hidden, self.n_params), out_gain=self.out_gain)
        if self.layout.init_sigmoid is not None:
            s = np.clip(self.layout.init_sigmoid, 1e-3, 1 - 1e-3)
            last = {**net["layers"][-1], "b": jnp.asarray(np.log(s / (1 - s)), jnp.float32)}
            net = {"layers": (*net["layers"][:-1], last)}
        log_std = jnp.broadcast_to(jnp.asarray(self.log_std_init, jnp.float32), (self.act_dim,))
        return {"net": net, "log_std": log_std}

    def cold_start(self, batch: int) -> dict:
        """Carried state of fresh episodes: no previous solution (``ok`` false); with delay
        compensation also the last k commands sent ``sent`` (batch, k, nu), physical units,
        oldest first, of which the newest ``n_sent`` (batch,) are this episode's; with
        thrust adaptation its filter state ``gain`` (``GainAdaptation.init``)."""
        n, nu = self.ocp.horizon, self.ocp.nu
        warm = {"u": jnp.zeros((batch, n, nu), jnp.float32), "ok": jnp.zeros((batch,), bool)}
        if self.delay_steps:
            warm["sent"] = jnp.zeros((batch, self.delay_steps, nu), jnp.float32)
            warm["n_sent"] = jnp.zeros((batch,), jnp.int32)
        if self.adaptation is not None:
            warm["gain"] = self.adaptation.init(batch, self.state_dim, nu)
        return warm

    def record(self, warm: dict, action: jax.Array) -> dict:
        """``warm`` after the command of normalized ``action`` (B, act_dim) was sent (the
        env's clip to [-1, 1] and its linear map onto the action box).

        With thrust adaptation the filter also keeps the command that acts over the coming
        step: the one sent k steps ago (this one when k = 0), known once the episode has
        sent it."""
        if not self.delay_steps and self.adaptation is None:
            return warm
        lo = jnp.asarray(self.action_low, jnp.float32)
        hi = jnp.asarray(self.action_high, jnp.float32)
        u = lo + 0.5 * (jnp.clip(action, -1.0, 1.0).astype(jnp.float32) + 1.0) * (hi - lo)
        out = dict(warm)
        k = self.delay_steps
        if k:
            out["sent"] = jnp.concatenate([warm["sent"][:, 1:], u[:, None, :]], axis=1)
            out["n_sent"] = jnp.minimum(warm["n_sent"] + 1, k)
        if self.adaptation is not None:
            acting = warm["sent"][:, 0, :] if k else u
            known = warm["n_sent"] == k if k else jnp.ones(u.shape[:1], bool)
            out["gain"] = {**warm["gain"], "u_act": acting, "known": known}
        return out

    def predicted_state(self, mpc_x0: jax.Array, warm: dict) -> jax.Array:
        """(B, nx) state when the next command acts: ``mpc_x0`` (B, nx) propagated through
        the commands already sent (``mpc_x0`` itself when ``delay_steps`` is 0). nx is the
        MPC model's: with thrust adaptation ``mpc_x0`` ends with the gain estimate."""
        if not self.delay_steps:
            return mpc_x0
        k = self.delay_steps
        step = jax.vmap(lambda x, u: rk4_step(self.ocp, x, u))
        x = mpc_x0
        for j in range(k):
            u = warm["sent"][:, j, :].astype(x.dtype)
            x = jnp.where((j >= k - warm["n_sent"])[:, None], step(x, u), x)
        return x

    def cost(self, raw: jax.Array, x0: jax.Array) -> LSCost:
        """Cost parameters from the network's raw outputs (B, n_params) at MPC states (B, nx).

        A gain state (thrust adaptation) is not costed: weight 0, reference its x0."""
        if self.adaptation is not None:
            return _with_gain_state(self._cost(raw, x0[..., :-1]), x0[..., -1])
        return self._cost(raw, x0)

    def _cost(self, raw: jax.Array, x0: jax.Array) -> LSCost:
        nx, L = self.state_dim, self.layout
        dt = raw.dtype
        s = jax.nn.sigmoid(raw)
        const = lambda a: jnp.asarray(a, dt)  # noqa: E731
        rel = jnp.asarray(L.relative)
        lo, hi = const(L.ref_low), const(L.ref_high)
        w_lo, w_hi = const(L.w_low), const(L.w_high)
        x0u = jnp.concatenate([x0, jnp.zeros(x0.shape[:-1] + (self.ocp.nu,), dt)], -1)

        def reference(sr, base, sl):
            value = lo[sl] + sr * (hi[sl] - lo[sl])
            return jnp.where(rel[sl], base + value, value)

        def weight(sw, sl):
            return 10.0 ** (w_lo[sl] + sw * (w_hi[sl] - w_lo[sl]))

        full, states = slice(None), slice(0, nx)
        yref = reference(s[:, L.ref_index], x0u[:, None, :], full)
        yref_N = reference(s[:, L.ref_index_N], x0, states)
        return LSCost(
            yref=yref,
            W=weight(s[:, L.w_index], full),
            yref_N=yref_N,
            W_N=weight(s[:, L.w_index_N], states),
        )

    def outputs(self, params: dict, obs: jax.Array) -> jax.Array:
        """Raw network outputs (B, n_params) of observations (B, obs_dim)."""
        return mlp_apply(params["net"], obs)

    def constraint_params(self, context: jax.Array) -> jax.Array | None:
        """(B, n_params) parameters of the state constraints from raw observations
        ``context`` (B, obs_dim); None without constraints."""
        if self.constraints is None:
            return None
        return jax.lax.stop_gradient(self.constraints.params(context))

    def mean_of(
        self, raw: jax.Array, mpc_x0: jax.Array, warm: dict, hp: jax.Array | None = None
    ) -> tuple[jax.Array, dict, jax.Array, jax.Array | None]:
        """(mean (B, act_dim), next warm start, converged (B,), violation (B,) or None) of
        raw outputs (B, n_params) at MPC states (B, nx), with constraint parameters ``hp``
        (B, n_params) when the actor has constraints: solve the MPC and normalize its first
        control."""
        x_seen = mpc_x0.astype(raw.dtype)
        gain = None
        if self.adaptation is not None:
            theta = jax.lax.stop_gradient(self.adaptation.update(self.ocp, warm["gain"], x_seen))
            dtheta = (theta - 1.0).astype(jnp.float32)
            gain = {**warm["gain"], "dtheta": dtheta, "x_prev": mpc_x0.astype(jnp.float32)}
            x_seen = jnp.concatenate([x_seen, theta[:, None]], axis=-1)
        x0 = self.predicted_state(x_seen, warm)
        cost = self.cost(raw, x0)
        nx = self.ocp.nx
        u_ref = jnp.clip(cost.yref[..., nx:], self.ocp.u_lower, self.ocp.u_upper)
        init = jnp.where(warm["ok"][:, None, None], warm["u"].astype(x0.dtype), u_ref)
        sol = solve(self.ocp, x0, cost, init=init, settings=self.settings, constraint_params=hp)
        lo = jnp.asarray(self.action_low, x0.dtype)
        hi = jnp.asarray(self.action_high, x0.dtype)
        mean = jnp.clip(2.0 * (sol.u[:, 0, :] - lo) / (hi - lo) - 1.0, -1.0, 1.0)
        warm_next = {**warm, "u": jax.lax.stop_gradient(sol.u), "ok": jnp.ones_like(warm["ok"])}
        if gain is not None:
            warm_next["gain"] = gain
        violation = None if self.constraints is None else sol.soft_violation
        return mean, warm_next, sol.converged, violation

    def __call__(
        self,
        params: dict,
        obs: jax.Array,
        mpc_x0: jax.Array,
        warm: dict,
        context: jax.Array | None = None,
    ) -> ActorOutput:
        """obs (B, obs_dim) as the network sees it, mpc_x0 (B, nx), warm from ``cold_start``
        or a previous call; ``context`` (B, obs_dim) the raw observation the constraints
        read (None: ``obs`` itself)."""
        hp = self.constraint_params(obs if context is None else context)
        mean, warm_next, converged, viol = self.mean_of(self.outputs(params, obs), mpc_x0, warm, hp)
        return ActorOutput(mean, params["log_std"], warm_next, converged, viol)

    def act_with_sensitivity(
        self,
        params: dict,
        obs: jax.Array,
        mpc_x0: jax.Array,
        warm: dict,
        context: jax.Array | None = None,
    ) -> tuple[ActorOutput, Linearization]:
        """As ``__call__``, plus the first-order model of the mean in the raw outputs.

        The sensitivity J = d mean / d raw (B, act_dim, n_params) comes from the MPC layer's
        implicit gradients at this call's own solution: one backward pass per action
        component (the forward solve is not repeated).
        """
        raw = jax.lax.stop_gradient(self.outputs(params, obs))
        hp = self.constraint_params(obs if context is None else context)

        def mean_fn(r):
            mean, warm_next, converged, viol = self.mean_of(r, mpc_x0, warm, hp)
            return mean, (warm_next, converged, viol)

        mean, vjp, (warm_next, converged, viol) = jax.vjp(mean_fn, raw, has_aux=True)
        basis = jnp.eye(self.act_dim, dtype=mean.dtype)
        rows = jax.vmap(lambda e: vjp(jnp.broadcast_to(e, mean.shape))[0])(basis)
        lin = Linearization(raw=raw, mean=mean, jac=jnp.moveaxis(rows, 0, 1))
        return ActorOutput(mean, params["log_std"], warm_next, converged, viol), lin

    def linearized(self, params: dict, obs: jax.Array, lin: Linearization) -> ActorOutput:
        """The first-order actor: mean = clip(mean_old + J (raw(obs) - raw_old), -1, 1).

        Exact (value and gradient) at the parameters that produced ``lin``; no MPC solve.
        """
        delta = self.outputs(params, obs) - lin.raw
        mean = jnp.clip(lin.mean + jnp.einsum("bap,bp->ba", lin.jac, delta), -1.0, 1.0)
        ones = jnp.ones(mean.shape[:1], bool)
        return ActorOutput(mean, params["log_std"], (), ones)


def make_mpc_actor(
    obs_dim: int,
    cost: str | MPCModel,
    action_low,
    action_high,
    hidden: tuple[int, ...] = (256, 256),
    log_std_init: float | tuple[float, ...] = -0.5,
    horizon: int = 2,
    dt: float = 0.02,
    drone_mass: float = 0.0406,
    iterations: int | None = None,
    cost_overrides: dict[str, dict[str, Any]] | None = None,
    delay_steps: int = 0,
    constraints: StateConstraints | None = None,
    thrust_adaptation_s: float = 0.0,
    hessian: str | None = None,
) -> MPCActor:
    """MPC actor of a robot's MPC model and cost table, with the agent's action box.

    Args:
        obs_dim: length of the agent's observation.
        cost: a key of ``DEFAULT_COSTS`` ("quadrotor", "quadrotor_shared", "rover"), which
            also picks the published MPC model, or an ``MPCModel``: one's own robot (its
            ``ocp(horizon, dt)`` and cost-group table).
        action_low, action_high: (nu,) physical action bounds; the MPC's input box.
        log_std_init: one initial log-std for every action, or one per action.
        horizon: N, MPC stages; dt: RK4 step of the MPC model in s.
        drone_mass: mass in kg of the published quadrotor model (other models ignore it).
        iterations: interior-point iterations (None: the solver's default).
        cost_overrides: {group: {field: value}} changes of ``CostGroup`` fields (see
            ``marlmpc.policies.mpc_cost.with_overrides``); groups the model lacks are
            skipped.
        delay_steps: latency k in control steps to compensate (``MPCActor.delay_steps``).
        constraints: soft state constraints on the MPC's predicted states (their
            ``params`` read the agent's raw observation of length ``obs_dim``), or None.
        thrust_adaptation_s: time constant (s) of the online thrust-gain estimate
            (``MPCActor.adaptation``; the model must have a gain state,
            ``MPCModel.gain_ocp``); 0: none.
        hessian: how the MPC differentiates its exact Lagrangian Hessian (``OCP.hessian``:
            "forward", "reverse" or "stages"; None: as the model's OCP says, for the
            published models the fastest way for each); the same Hessian every way, at
            different costs.

    Raises:
        ValueError: an unknown cost name; action bounds that are not (nu,); dynamics that do
            not return (nx,); cost groups that do not cover [x, u] once each (or name a
            component outside it) or mix kinds a reference cannot take.
    """
    model = cost if isinstance(cost, MPCModel) else published_model(cost, drone_mass)
    if not (np.isfinite(thrust_adaptation_s) and thrust_adaptation_s >= 0):
        raise ValueError(f"thrust_adaptation_s must be >= 0 s, got {thrust_adaptation_s}")
    adaptation = None
    if thrust_adaptation_s > 0:
        adaptation = GainAdaptation(float(thrust_adaptation_s), model.gain_measured)
    # The MPC's input box is the agent's action range, so u0 maps into [-1, 1].
    ocp = model.build(horizon, dt, action_low, action_high, gain_state=adaptation is not None)
    if hessian is not None:
        ocp = dataclasses.replace(ocp, hessian=hessian)
    low, high = ocp.u_lower, ocp.u_upper
    groups = with_overrides(model.costs, cost_overrides, f"{model.name} MPC cost")
    layout = build_layout(groups, ocp.nx - (adaptation is not None), ocp.nu, ocp.horizon, low, high)
    log_std = tuple(float(v) for v in np.broadcast_to(np.asarray(log_std_init, float), (ocp.nu,)))
    settings = SolverSettings() if iterations is None else SolverSettings(iterations=iterations)
    if constraints is not None:
        constraints.check_params(obs_dim)
        if ocp.soft is not None:
            raise ValueError(
                f"{model.name} MPC already has soft constraints; {constraints.name} would"
                " replace them"
            )
        if constraints.dt is not None and not np.isclose(constraints.dt, dt):
            raise ValueError(
                f"{constraints.name} constraints assume an MPC step of {constraints.dt} s,"
                f" the actor's is {dt} s (actor.mpc_dt)"
            )
        if delay_steps:
            constraints = dataclasses.replace(constraints, stage_offset=int(delay_steps))
        ocp = dataclasses.replace(
            ocp,
            soft=constraints.saturated_rows,
            n_soft_params=constraints.n_params,
            soft_penalty=constraints.penalty,
            soft_max=constraints.soft_max,
        )
        settings = dataclasses.replace(settings, exact_curvature=constraints.exact_curvature)
    return MPCActor(
        obs_dim=obs_dim,
        ocp=ocp,
        action_low=low,
        action_high=high,
        layout=layout,
        hidden=tuple(hidden),
        log_std_init=log_std,
        settings=settings,
        out_gain=0.0 if layout.init_sigmoid is not None else DEFAULT_OUT_GAIN,
        delay_steps=int(delay_steps),
        constraints=constraints,
        adaptation=adaptation,
    )


def _with_gain_state(cost: LSCost, theta: jax.Array) -> LSCost:
    """``cost`` of the model without its gain state, extended by that state (last of x, so
    inserted before the controls): weight 0, reference ``theta`` (B,)."""
    nx = cost.yref_N.shape[-1]

    def insert(a, value):
        value = jnp.broadcast_to(value, a.shape[:-1] + (1,)).astype(a.dtype)
        return jnp.concatenate([a[..., :nx], value, a[..., nx:]], axis=-1)

    ref = theta.reshape(theta.shape + (1,) * (cost.yref.ndim - theta.ndim))
    return LSCost(
        yref=insert(cost.yref, ref),
        W=insert(cost.W, 0.0),
        yref_N=insert(cost.yref_N, theta[:, None]),
        W_N=insert(cost.W_N, 0.0),
    )
