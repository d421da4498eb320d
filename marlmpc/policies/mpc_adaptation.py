"""Online estimate of a model gain that the MPC carries as a trailing constant state.

A drone whose mass or rotors differ from the MPC model's accelerates differently under the
same command: heavier or weaker, it sinks faster than the MPC predicts, so predicted
states inside a descent envelope do not keep the true ones inside it. The adaptive
quadrotor model (``marlmpc.dynamics.quadrotor.so_rpy_adaptive_dynamics``) scales the
thrust by a 13th state theta (1: the model's drone). This module estimates theta from what
the actor already has, as an adaptive MPC on hardware does:

- one control step ago it observed x_prev and a command u acted over the step since;
- the model, started at [x_prev, theta], predicts the measured component (the vertical
  velocity) now; d(prediction)/d(theta) = s comes from one forward-mode pass;
- theta <- clip(theta + alpha (y - prediction) / s, low, high), alpha = dt / tau: a
  first-order filter of the one-step estimate with time constant tau (s).

The filter carries theta - 1 (zeros are a fresh episode's state, as a deployed program's
memory starts) and so starts at theta = 1 each episode; it updates only when the command
that acted is known (the actor's own, not the env's hold before its first command arrives). Motion-
capture noise on the measured component enters as noise / (s tau / dt); at tau = 0.5 s
and a 20 ms step the filter averages about 25 steps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import jax
import jax.numpy as jnp

from marlmpc.mpc.condense import rk4_step
from marlmpc.mpc.ocp import OCP


@dataclass(frozen=True)
class GainAdaptation:
    """How the actor estimates its model's trailing gain state.

    Attributes:
        tau_s: filter time constant in s (> 0).
        measured: index of the state component whose one-step prediction error identifies
            the gain (the quadrotor's vertical velocity, 8).
        low, high: bounds of the estimate (dimensionless).
    """

    tau_s: float
    measured: int
    low: float = 0.5
    high: float = 1.5

    def __post_init__(self):
        if not (math.isfinite(self.tau_s) and self.tau_s > 0):
            raise ValueError(f"the gain filter's time constant must be > 0 s, got {self.tau_s}")
        if not 0 < self.low < 1 < self.high:
            raise ValueError(f"gain bounds must bracket 1, got [{self.low}, {self.high}]")

    def init(self, batch: int, nx: int, nu: int) -> dict:
        """Filter state of fresh episodes, all zeros: the estimate's offset ``dtheta`` =
        theta - 1 (B,), the previous observed model state ``x_prev`` (B, nx), the command
        that acted since ``u_act`` (B, nu) and whether both are known ``known`` (B,)."""
        return {
            "dtheta": jnp.zeros((batch,), jnp.float32),
            "x_prev": jnp.zeros((batch, nx), jnp.float32),
            "u_act": jnp.zeros((batch, nu), jnp.float32),
            "known": jnp.zeros((batch,), bool),
        }

    def update(self, ocp: OCP, filt: dict, x_now: jax.Array) -> jax.Array:
        """theta (B,) after observing model states ``x_now`` (B, nx) one control step (one
        MPC step ``ocp.dt``) after ``filt["x_prev"]`` under ``filt["u_act"]``."""
        dtype = x_now.dtype
        x_prev = filt["x_prev"].astype(dtype)
        u = filt["u_act"].astype(dtype)
        theta = 1.0 + filt["dtheta"].astype(dtype)

        def predicted(th):
            x = jnp.concatenate([x_prev, th[:, None]], axis=-1)
            return jax.vmap(lambda xi, ui: rk4_step(ocp, xi, ui))(x, u)[:, self.measured]

        pred, slope = jax.jvp(predicted, (theta,), (jnp.ones_like(theta),))
        alpha = min(1.0, ocp.dt / self.tau_s)
        ok = filt["known"] & (jnp.abs(slope) > 1e-6)
        step = alpha * (x_now[:, self.measured] - pred) / jnp.where(ok, slope, 1.0)
        return jnp.clip(jnp.where(ok, theta + step, theta), self.low, self.high)
