"""The MPC actor of MA-AC-MPC: MLP -> bounded MPC cost parameters -> MPC -> Gaussian mean.

The network's outputs pass through a sigmoid s in (0, 1) and are mapped to the MPC's
least-squares cost (``marlmpc.mpc.LSCost``) for the horizon N:

* stage-wise and terminal diagonal weights ``W = 10^(lo + s (hi - lo))``;
* state references: components marked *relative* (positions by default; headings) are the
  MPC's current state plus an offset ``offset * (2 s - 1)``; the others lie in
  ``[ref_low, ref_high]`` (``ref_low + s (ref_high - ref_low)``). With
  ``position_reference="absolute"`` positions are of the second kind, within +-offset of the
  origin of the frame the env gives the MPC state in (the landing env centres the drone's
  on the pad), so the untrained actor (s = 0.5) steers to that origin;
* control references span the input box ``[u_lower, u_upper]``.

The MPC's first control u0 (physical units) is normalized to [-1, 1] with the agent's
action bounds and is the mean of a Gaussian with a learned state-independent log-std.
The solver is warm-started from the previous solution of the same world (``warm``); a
fresh episode starts from the input references, as ``marlmpc.mpc.solve`` does.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from marlmpc.mpc import OCP, LSCost, SolverSettings, quadrotor_ocp, rover_ocp, solve
from marlmpc.policies.actors import ActorOutput
from marlmpc.policies.networks import mlp_apply, mlp_init

# Per MPC model: (offset scale of each state component, 0 = absolute reference; absolute
# reference low; absolute reference high). ``None`` entries in the scale take the
# position offset.
_REFERENCE_BOUNDS = {
    # [px, py, pz (m), roll, pitch, yaw (rad), vx, vy, vz (m/s), roll/pitch/yaw rates (rad/s)]
    "quadrotor": (
        (None, None, None, 0, 0, 0, 0, 0, 0, 0, 0, 0),
        (0, 0, 0, -0.5, -0.5, -0.5, -2, -2, -2, -2, -2, -2),
        (0, 0, 0, 0.5, 0.5, 0.5, 2, 2, 2, 2, 2, 2),
    ),
    # [x, y (m), theta (rad), vx, vy (m/s, body), omega (rad/s)]; heading offset +-0.5 rad
    "rover": (
        (None, None, 0.5, 0, 0, 0),
        (0, 0, 0, -1, -1, -5),
        (0, 0, 0, 1, 1, 5),
    ),
}
# Position and velocity components of each model's state (for the untrained actor's prior).
_POSITION = {"quadrotor": (0, 1, 2), "rover": (0, 1)}
_HORIZONTAL = {"quadrotor": (0, 1), "rover": (0, 1)}
_VELOCITY = {"quadrotor": (6, 7, 8), "rover": (3, 4, 5)}
# Named groups of cost components (indices into y = [x, u]) for the weight and reference
# priors of ``make_mpc_actor``.
COST_GROUPS = {
    "quadrotor": {
        "position_xy": (0, 1),
        "position_z": (2,),
        "attitude": (3, 4, 5),
        "velocity_xy": (6, 7),
        "velocity_z": (8,),
        "body_rates": (9, 10, 11),
        "controls": (12, 13, 14, 15),
    },
    "rover": {
        "position_xy": (0, 1),
        "heading": (2,),
        "velocity": (3, 4, 5),
        "controls": (6, 7, 8),
    },
}


@dataclass(frozen=True, eq=False)
class MPCActor:
    """Hierarchical actor: planner MLP on the observation, MPC on the agent's own model.

    Attributes:
        obs_dim: observation length.
        ocp: the agent's MPC problem (its input box equals the agent's action bounds).
        action_low, action_high: (act_dim,) physical values of actions -1 and +1.
        rel_scale: (nx,) offset half-width of relative state references, 0 = absolute.
        ref_low, ref_high: (nx,) bounds of absolute state references.
        weight_log10_range: (lo, hi) of the weights' base-10 logarithm.
        hidden: hidden widths of the planner MLP.
        log_std_init: initial log-std.
        settings: MPC solver settings.
        init_sigmoid: (n_params,) sigmoid values the untrained network outputs (through
            its output bias), or None for 0.5 everywhere.
        out_gain: scale of the output layer's initial weights; 0 makes the untrained actor
            exactly the ``init_sigmoid`` prior, independent of the observation.
    """

    obs_dim: int
    ocp: OCP
    action_low: np.ndarray
    action_high: np.ndarray
    rel_scale: np.ndarray
    ref_low: np.ndarray
    ref_high: np.ndarray
    weight_log10_range: tuple[float, float] = (-2.0, 2.0)
    hidden: tuple[int, ...] = (256, 256)
    log_std_init: float = -0.5
    settings: SolverSettings = SolverSettings()
    init_sigmoid: np.ndarray | None = None
    out_gain: float = 0.01

    @property
    def act_dim(self) -> int:
        return self.ocp.nu

    @property
    def n_params(self) -> int:
        """Network outputs: N stage references and weights of [x, u], terminal ones of x."""
        nx, nu, n = self.ocp.nx, self.ocp.nu, self.ocp.horizon
        return 2 * n * (nx + nu) + 2 * nx

    def init(self, key: jax.Array) -> dict:
        net = mlp_init(key, (self.obs_dim, *self.hidden, self.n_params), out_gain=self.out_gain)
        if self.init_sigmoid is not None:
            s = np.clip(self.init_sigmoid, 1e-3, 1 - 1e-3)
            last = {**net["layers"][-1], "b": jnp.asarray(np.log(s / (1 - s)), jnp.float32)}
            net = {"layers": (*net["layers"][:-1], last)}
        return {"net": net, "log_std": jnp.full((self.act_dim,), self.log_std_init, jnp.float32)}

    def cold_start(self, batch: int) -> dict:
        """Warm start of fresh episodes: no previous solution (``ok`` false)."""
        n, nu = self.ocp.horizon, self.ocp.nu
        return {"u": jnp.zeros((batch, n, nu), jnp.float32), "ok": jnp.zeros((batch,), bool)}

    def cost(self, raw: jax.Array, x0: jax.Array) -> LSCost:
        """Cost parameters from the network's raw outputs (B, n_params) at MPC states (B, nx)."""
        nx, nu, n = self.ocp.nx, self.ocp.nu, self.ocp.horizon
        ny = nx + nu
        s = jax.nn.sigmoid(raw)
        s_ref, s_w = s[:, : n * ny].reshape(-1, n, ny), s[:, n * ny : 2 * n * ny].reshape(-1, n, ny)
        s_ref_n, s_w_n = s[:, 2 * n * ny : 2 * n * ny + nx], s[:, 2 * n * ny + nx :]
        dt = raw.dtype
        rel = jnp.asarray(self.rel_scale, dt)
        lo, hi = jnp.asarray(self.ref_low, dt), jnp.asarray(self.ref_high, dt)
        is_rel = jnp.asarray(self.rel_scale > 0)

        def state_ref(sx, x):
            return jnp.where(is_rel, x + rel * (2.0 * sx - 1.0), lo + sx * (hi - lo))

        u_lo, u_hi = jnp.asarray(self.ocp.u_lower, dt), jnp.asarray(self.ocp.u_upper, dt)
        yref = jnp.concatenate(
            [state_ref(s_ref[..., :nx], x0[:, None, :]), u_lo + s_ref[..., nx:] * (u_hi - u_lo)],
            axis=-1,
        )
        w_lo, w_hi = self.weight_log10_range
        weight = lambda z: 10.0 ** (w_lo + z * (w_hi - w_lo))  # noqa: E731
        return LSCost(yref=yref, W=weight(s_w), yref_N=state_ref(s_ref_n, x0), W_N=weight(s_w_n))

    def __call__(self, params: dict, obs: jax.Array, mpc_x0: jax.Array, warm: dict) -> ActorOutput:
        """obs (B, obs_dim), mpc_x0 (B, nx), warm from ``cold_start`` or a previous call."""
        x0 = mpc_x0.astype(obs.dtype)
        cost = self.cost(mlp_apply(params["net"], obs), x0)
        nx = self.ocp.nx
        u_ref = jnp.clip(cost.yref[..., nx:], self.ocp.u_lower, self.ocp.u_upper)
        init = jnp.where(warm["ok"][:, None, None], warm["u"].astype(x0.dtype), u_ref)
        sol = solve(self.ocp, x0, cost, init=init, settings=self.settings)
        lo = jnp.asarray(self.action_low, x0.dtype)
        hi = jnp.asarray(self.action_high, x0.dtype)
        mean = jnp.clip(2.0 * (sol.u[:, 0, :] - lo) / (hi - lo) - 1.0, -1.0, 1.0)
        warm_next = {"u": jax.lax.stop_gradient(sol.u), "ok": jnp.ones_like(warm["ok"])}
        return ActorOutput(mean, params["log_std"], warm_next, sol.converged)


def make_mpc_actor(
    obs_dim: int,
    model: str,
    action_low,
    action_high,
    hidden: tuple[int, ...] = (256, 256),
    log_std_init: float = -0.5,
    horizon: int = 2,
    dt: float = 0.02,
    weight_log10_range: tuple[float, float] = (-2.0, 2.0),
    position_offset: float = 0.25,
    drone_mass: float = 0.0406,
    iterations: int | None = None,
    velocity_prior: float | None = 0.9,
    position_reference: str = "relative",
    position_prior: float | None = None,
    weight_prior: dict[str, float] | None = None,
    reference_prior: dict[str, float] | None = None,
) -> MPCActor:
    """MPC actor for the agent's model ("quadrotor" or "rover") and action bounds.

    ``velocity_prior``: if set, the untrained actor's weights on velocity states sit at this
    fraction s of the weight range (on the log scale) and its weights on controls at
    1 - s, with zero velocity references: the initial policy is then a velocity-damping
    (hover / stand-still) controller rather than one that merely holds the input
    references. None starts every output at s = 0.5.

    ``position_reference``: "relative" (position references are the current position plus
    an offset within +-``position_offset``) or "absolute" (within +-``position_offset`` of
    the MPC state frame's origin). ``position_prior``: if set, the untrained actor's
    weights on positions (stage and terminal) sit at this fraction of the weight range;
    with absolute references the initial policy then flies (drives) to the frame's origin.
    The output layer then starts at zero weights: with gain 0.01 its observation-dependent
    part moved the absolute position references by centimetres, and the untrained landing
    drone's deterministic landing rate fell from 59 % (constant outputs) to 5-25 %.

    ``weight_prior``: {group: s} for named groups of ``COST_GROUPS[model]`` (e.g.
    ``{"position_xy": 0.85, "velocity_xy": 0.65}``), applied after the two priors above to
    the stage and terminal weights of those components. ``reference_prior``: the same for
    the references' sigmoid values (s = 0.5 is the middle of a reference's range; with
    absolute positions and ``position_offset`` 0.5 m, ``{"position_z": 0.4}`` puts the height
    reference 0.1 m below the frame's origin). Either zeroes the output layer's initial
    weights, so the untrained actor is exactly the prior.
    """
    if model == "quadrotor":
        ocp = quadrotor_ocp(horizon=horizon, dt=dt, mass=drone_mass)
    elif model == "rover":
        ocp = rover_ocp(horizon=horizon, dt=dt)
    else:
        raise ValueError(f"no MPC model {model!r}; known: {', '.join(_REFERENCE_BOUNDS)}")
    low = np.asarray(action_low, np.float64)
    high = np.asarray(action_high, np.float64)
    if low.shape != (ocp.nu,) or high.shape != (ocp.nu,):
        raise ValueError(f"{model} MPC has {ocp.nu} controls, action bounds have {low.shape}")
    if not (np.allclose(low, ocp.u_lower) and np.allclose(high, ocp.u_upper)):
        # The MPC's input box is the agent's action range, so u0 maps into [-1, 1].
        ocp = dataclasses.replace(ocp, u_lower=low, u_upper=high)
    scale, ref_lo, ref_hi = (np.asarray(v, np.float64) for v in _REFERENCE_BOUNDS[model])
    pos = list(_POSITION[model])
    if position_reference == "relative":
        scale[pos] = position_offset
    elif position_reference == "absolute":
        scale[pos], ref_lo[pos], ref_hi[pos] = 0.0, -position_offset, position_offset
    else:
        raise ValueError(
            f"position_reference must be 'relative' or 'absolute', got {position_reference!r}"
        )
    settings = SolverSettings() if iterations is None else SolverSettings(iterations=iterations)
    priors = {"weight_prior": weight_prior or {}, "reference_prior": reference_prior or {}}
    groups = COST_GROUPS[model]
    for label, prior in priors.items():
        unknown = sorted(set(prior) - set(groups))
        if unknown:
            raise ValueError(
                f"unknown {model} {label} groups {unknown}; known: {', '.join(groups)}"
            )
        for name, frac in prior.items():
            if not 0.0 < frac < 1.0:
                raise ValueError(f"{label}[{name!r}] must lie in (0, 1), got {frac!r}")
    shaped = bool(weight_prior or reference_prior)
    init_s = None
    if velocity_prior is not None or position_prior is not None or shaped:
        nx, nu, n = ocp.nx, ocp.nu, ocp.horizon
        stage_w, terminal_w = np.full((n, nx + nu), 0.5), np.full(nx, 0.5)
        if velocity_prior is not None:
            stage_w[:, list(_VELOCITY[model])] = velocity_prior
            stage_w[:, nx:] = 1.0 - velocity_prior
            terminal_w[list(_VELOCITY[model])] = velocity_prior
        if position_prior is not None:
            xy = list(_HORIZONTAL[model])
            stage_w[:, xy] = position_prior
            terminal_w[xy] = position_prior
        stage_r, terminal_r = np.full((n, nx + nu), 0.5), np.full(nx, 0.5)
        for (stage, terminal), prior in (
            ((stage_w, terminal_w), priors["weight_prior"]),
            ((stage_r, terminal_r), priors["reference_prior"]),
        ):
            for name, frac in prior.items():
                comps = list(groups[name])
                stage[:, comps] = frac
                terminal[[c for c in comps if c < nx]] = frac
        init_s = np.concatenate([stage_r.reshape(-1), stage_w.reshape(-1), terminal_r, terminal_w])
    return MPCActor(
        obs_dim=obs_dim,
        ocp=ocp,
        action_low=low,
        action_high=high,
        rel_scale=scale,
        ref_low=ref_lo,
        ref_high=ref_hi,
        weight_log10_range=tuple(weight_log10_range),
        hidden=tuple(hidden),
        log_std_init=log_std_init,
        settings=settings,
        init_sigmoid=init_s,
        out_gain=0.0 if position_prior is not None or shaped else 0.01,
    )
