"""The landing drone's state constraints ("safe"): no hard, tilted or off-centre touchdowns.

What the drone's MPC may carry (``AgentSpec.mpc_constraints``, chosen by
``actor.mpc_constraints: safe``; the rover offers none under that name): per stage, a
sink-rate envelope and a tilt envelope that both tighten with the height above the pad,
down to the landing criteria at contact (``marlmpc.envs.landing.events``: sink slower than
the level's ``landing_max_descent_speed``, |roll|, |pitch| below ``landing_max_tilt``), and
a funnel over the pad that lets the drone reach contact only near the pad centre (the
criterion d_xy below the level's ``landing_zone_radius``).
These rows target the shipped MPC's most common crashes at level 6 (measured: "too fast
down" and "outside the zone").

The drone's MPC state is relative to the pad centre at the time of the observation
(``env.mpc_state``); the funnel predicts the pad at the rover's observed world velocity
(p, 2 components of the drone's observation), the other rows need no parameters. Their
form:

- sink: -v_z(x_{k+1}) <= v_0 + k_v max(z(x_{k+1}) - z_c, 0), with v_0 a fraction of the
  tightest level's touchdown limit and z_c the contact height. The thrust moves v_z within
  one 20 ms step, so a bound on the predicted state can be held;
- tilt: the braking-barrier condition (``marlmpc.policies.mpc_constraints``) on
  h = t(z) - s angle - tau s rate for roll and pitch and s = +-1, with the envelope
  t(z) = t_0 + k_t max(z - z_c, 0): the attitude answers its command one integration
  later, so the rate enters the barrier and the condition lets h fall only by a fraction
  gamma a step;
- funnel: the barrier condition on h = z - z_c - min(k_f (d - r_0), z_f), with d the
  horizontal distance to the pad centre predicted at stage k (the pad moved by k dt v_r):
  within r_0 of the centre h > 0 down to contact and the descent is free; between r_0 and
  r_0 + z_f / k_f the drone may come no lower than k_f (d - r_0) above contact; farther
  out no lower than z_f. A drone off-centre above the pad holds its height (the condition
  lets h fall by gamma a step, so it nears the funnel's wall ever slower) until its
  horizontal error is below r_0 + height / k_f. Only the last z_f of height are gated, so
  the approach from afar is unchanged.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from marlmpc.policies.mpc_constraints import StateConstraints, barrier_condition

SINK_FRACTION = 0.2
"""v_0: this fraction of the tightest level's touchdown sink-rate limit (0.01 m/s).

The margin below the limit is for what the MPC's model does not know: in the transfer
world (``marlmpc.envs.landing.transfer``), with the drone's mass and thrust errors, latency
and estimated state, the true sink in the last 0.1 s before a hard touchdown ran up to
0.08 m/s past the envelope while no solve's predicted states violated it (traces of the
eight hard touchdowns of the 0.3 / 1.5 row below). Measured zero-shot on
the parameters of ``pretrained/landing_mpc_safe`` (64 transfer trials, level 6, seed 1,
``studies/landing_envelope.py``; none of the solves violated the rows): v_0 = 0.8 of the
limit with k_v = 1.5 landed 48 (14 too fast down), 0.3 with 1.5 landed 53 (8), 0.3 with
0.75 56 (5), 0.2 with 1.0 55 (5), 0 with 1.0 58 (3); without the rows it landed 47 (15 too
fast down). With 0.2 and 1.0 on those parameters (200 trials, seed 1): 199 of 200
nominal, none too fast; 162 of 200 in the transfer world, 15 too fast (unconstrained 151,
35). With the MPC's thrust adaptation as well, 198 and 194 of 200, none too fast: the rows
bound the predictions of a model with the drone's estimated thrust gain; with the funnel
too (``pretrained/landing_mpc_safe``), 199 and 196.
"""
SINK_GAIN = 1.0
"""k_v (1/s): allowed sink rate per m above contact (0.51 m/s at 0.5 m)."""
TILT_FRACTION = 0.8
"""t_0: this fraction of ``landing_max_tilt``."""
TILT_GAIN = 0.5
"""k_t (rad/m): allowed tilt per m above contact."""
TILT_REACTION_S = 0.05
"""tau, s."""
GAMMA = 0.3
"""Barrier decay per 20 ms control step of the tilt and funnel rows."""
FUNNEL_FRACTION = 0.8
"""r_0: this fraction of the tightest level's landing-zone radius (0.04 m of 0.05 m)."""
FUNNEL_SLOPE = 1.0
"""k_f: height above contact per m of horizontal distance beyond r_0 (m/m)."""
FUNNEL_HEIGHT = 0.05
"""z_f: the funnel's height above contact, m (off the pad the drone stays this high)."""
ROVER_VELOCITY = slice(20, 22)
"""The rover's world-frame (v_x, v_y) in the drone's observation (``DRONE_OBS_LAYOUT``)."""


def drone_constraints(cfg, levels) -> StateConstraints:
    """The "safe" constraint set of the landing drone of ``cfg`` (a ``LandingConfig``) over
    the curriculum ``levels`` (their tightest sink-rate limit)."""
    v0 = SINK_FRACTION * float(np.min(np.asarray(levels.landing_max_descent_speed)))
    t0 = TILT_FRACTION * cfg.landing_max_tilt
    zc = cfg.contact_height
    r0 = FUNNEL_FRACTION * float(np.min(np.asarray(levels.landing_zone_radius)))
    dt = float(cfg.dt)

    def height(x):
        return jnp.maximum(x[2] - zc, 0.0)

    def tilt_barriers(x):
        angles, rates = x[3:5], x[9:11]
        allowed = t0 + TILT_GAIN * height(x)
        return jnp.concatenate(
            [allowed - angles - TILT_REACTION_S * rates, allowed + angles + TILT_REACTION_S * rates]
        )

    def funnel_barrier(x, rover_vel, k):
        offset = x[:2] - (k * dt) * rover_vel
        d = jnp.sqrt(jnp.sum(offset**2) + 1e-8)
        return x[2] - zc - jnp.minimum(FUNNEL_SLOPE * (d - r0), FUNNEL_HEIGHT)

    def rows(x, x_next, u, p, k):
        del u
        sink = -x_next[8] - (v0 + SINK_GAIN * height(x_next))
        tilt = barrier_condition(tilt_barriers(x), tilt_barriers(x_next), GAMMA)
        funnel = barrier_condition(funnel_barrier(x, p, k), funnel_barrier(x_next, p, k + 1), GAMMA)
        return jnp.concatenate([sink[None], tilt, funnel[None]])

    def params(obs: jax.Array) -> jax.Array:
        return obs[:, ROVER_VELOCITY]

    return StateConstraints("touchdown", rows, 2, params, soft_max=0.5, dt=dt)
