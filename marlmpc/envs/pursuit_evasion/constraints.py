"""The evaders' state constraints ("safe"): keep off the teammate and inside the geofence.

What an MPC evader may carry (``AgentSpec.mpc_constraints``, chosen by
``actor.mpc_constraints: safe``): per stage, one braking-distance barrier towards the
teammate, predicted at constant velocity from the observation's teammate block, and six
towards the faces of the geofence box (``marlmpc.policies.mpc_constraints``). Half of the
level-10 MPC evaders' deaths were their own doing (measured: 74 of 189 in 500 episodes to
teammate collisions, 16 to the geofence or ground).

Parameters p (7,) from an evader's raw observation (``env.OBS_LAYOUT``): the teammate's
position (3, m), velocity (3, m/s) and alive flag (1). The own index is the agent one-hot
(its own bit, times alive); a dead teammate's block is zero and its row inactive.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from marlmpc.policies.mpc_constraints import (
    Geofence,
    Separation,
    StateConstraints,
    attitude_braking,
)

SEPARATION_MARGIN_M = 0.05
"""Kept beyond the largest evader-evader collision distance of the curriculum (0.3 m)."""
REACTION_S = 0.1
"""Reaction time of the braking barriers: about the so_rpy attitude response's rise time."""
GAMMA = 0.2
"""Barrier decay per 20 ms control step: an obstacle's barrier may fall by a fifth a step."""
PENALTY = 300.0
"""Exact-penalty slope of the rows. The learned cost weights can outweigh a small one: the
evaders fine-tuned at level 10 with 10 (4.26M world-steps), evaluated on the same 100
episodes (seed 1) with 10 / 100 / 300 / 1,000, lost 3 / 2 / 1 / 0 evaders to the ground
with 0 / 2 / 16 / 464 of ~16,900 solves not converged and the same 86-88 % wins."""


def evader_barriers(cfg, levels) -> tuple[Separation, Geofence]:
    """The teammate separation and the geofence of an evader of ``cfg`` (a
    ``PursuitEvasionConfig``) over the curriculum ``levels`` (their largest evader
    collision distance): the pieces the "safe" rows are made of."""
    dt = 1.0 / cfg.control_freq
    decel_xy = attitude_braking(cfg.evader_tilt_limit)
    thrust_margin = min(1.0 - cfg.evader_thrust_range[0], cfg.evader_thrust_range[1] - 1.0)
    decel_z = 0.5 * 9.81 * thrust_margin
    separation = Separation(
        distance=float(np.max(np.asarray(levels.evader_collision))) + SEPARATION_MARGIN_M,
        decel=decel_xy,
        reaction_s=REACTION_S,
        gamma=GAMMA,
        dt=dt,
    )
    fence = Geofence(
        low=tuple(cfg.geofence_low),
        high=tuple(cfg.geofence_high),
        decel_xy=decel_xy,
        decel_z=decel_z,
        reaction_s=REACTION_S,
        gamma=GAMMA,
    )
    return separation, fence


def evader_constraints(cfg, levels, layout: dict[str, slice]) -> StateConstraints:
    """The "safe" constraint set of an evader (``evader_barriers``), reading observations
    laid out as ``layout`` (``env.OBS_LAYOUT``)."""
    separation, fence = evader_barriers(cfg, levels)

    def rows(x, x_next, u, p, k):
        del u
        return jnp.concatenate([separation.row(x, x_next, p, k)[None], fence.rows(x, x_next)])

    second_bit = layout["agent_id"].start + 1
    block_0, block_1 = layout["evader_0"], layout["evader_1"]

    def params(obs: jax.Array) -> jax.Array:
        # Evader 1 has the second bit; a dead evader (both bits 0) takes block 1 as its mate.
        me_second = obs[:, second_bit : second_bit + 1] > 0.5
        return jnp.where(me_second, obs[:, block_0], obs[:, block_1])

    return StateConstraints("evader safety", rows, 7, params, penalty=PENALTY, dt=separation.dt)
