"""The landing drone's soft state constraints (``marlmpc.envs.landing.constraints``: sink,
tilt and funnel rows) in the MPC layer against IPOPT on the same soft NLP (one slack a
stage), at the actor's solver settings, where the funnel binds."""

import casadi as cs
import numpy as np
import pytest
from mpc_oracle import (
    Oracle,
    quadrotor_f,
    random_problems,
    safe_quadrotor_actor,
    soft_solves_against_ipopt,
)

from marlmpc.envs.landing import constraints as landing
from marlmpc.envs.landing.config import LEVELS

ROWS = 6  # per stage: sink, 4 tilt, funnel
FUNNEL = 5


FORMS = [pytest.param(None, marks=pytest.mark.slow, id="full"), pytest.param(4, id="directions")]
"""Finite differences of every parameter (slow tier), or along 4 random directions a problem."""


@pytest.fixture(scope="module")
def drone():
    """(the constrained landing drone's actor, IPOPT on its soft NLP with CasADi rows)."""
    env, cons, actor = safe_quadrotor_actor("landing", "drone", n_worlds=2, level=6)
    assert actor.ocp.n_soft == ROWS
    oracle = Oracle(actor.ocp, quadrotor_f(), soft_cs=_rows_cs(env.cfg, cons))
    return actor, oracle, env.cfg


def _rows_cs(cfg, cons):
    """CasADi mirror of the drone's rows (saturated as the MPC sees them), for IPOPT."""
    cap = 0.9 * cons.soft_max
    v0 = landing.SINK_FRACTION * float(np.min(np.asarray(LEVELS.landing_max_descent_speed)))
    t0 = landing.TILT_FRACTION * cfg.landing_max_tilt
    r0 = landing.FUNNEL_FRACTION * float(np.min(np.asarray(LEVELS.landing_zone_radius)))
    zc, dt, gamma = cfg.contact_height, cfg.dt, landing.GAMMA

    def height(x):
        return cs.fmax(x[2] - zc, 0)

    def tilt(x):
        allowed = t0 + landing.TILT_GAIN * height(x)
        a = x[3:5] + landing.TILT_REACTION_S * x[9:11]
        return cs.vertcat(allowed - a, allowed + a)

    def funnel(x, p, k):
        offset = x[:2] - k * dt * p
        d = cs.sqrt(cs.sumsqr(offset) + 1e-8)
        return x[2] - zc - cs.fmin(landing.FUNNEL_SLOPE * (d - r0), landing.FUNNEL_HEIGHT)

    def rows(x, x_next, u, p, k):
        sink = -x_next[8] - (v0 + landing.SINK_GAIN * height(x_next))
        tilt_rows = (1 - gamma) * tilt(x) - tilt(x_next)
        funnel_row = (1 - gamma) * funnel(x, p, k) - funnel(x_next, p, k + 1)
        return cap * cs.tanh(cs.vertcat(sink, tilt_rows, funnel_row) / cap)

    return rows


def _off_centre_problems(count: int, seed: int, zc: float):
    """Drones 1-2 cm above contact, 5-7 cm off the pad centre, sinking, with references
    below the pad (the funnel binds), over a pad moving at up to 0.3 m/s; float64."""
    rng = np.random.default_rng(seed)
    x0, yref, W, yref_N, W_N = random_problems("quadrotor", rng, count)
    x0[:, 3:6] *= 0.05
    x0[:, 9:12] *= 0.1
    angle = rng.uniform(0, 2 * np.pi, count)
    radius = rng.uniform(0.05, 0.07, count)
    x0[:, 0], x0[:, 1] = radius * np.cos(angle), radius * np.sin(angle)
    x0[:, 2] = zc + rng.uniform(0.01, 0.02, count)
    x0[:, 6:8] *= 0.05
    x0[:, 8] = -rng.uniform(0.005, 0.02, count)
    yref[:, :, :2] = x0[:, None, :2]
    yref_N[:, :2] = x0[:, :2]
    yref[:, :, 2], yref_N[:, 2] = -0.05, -0.05
    W[:, :, 2], W_N[:, 2] = 30.0, 30.0
    pad_velocity = rng.uniform(-0.3, 0.3, (count, 2))
    return (x0, yref, W, yref_N, W_N), pad_velocity


def test_the_landing_constraints_match_ipopt_where_the_funnel_binds(drone):
    actor, oracle, cfg = drone
    problems, pad = _off_centre_problems(12, seed=2, zc=cfg.contact_height)
    binding, worst, compared = soft_solves_against_ipopt(actor, oracle, problems, pad, FUNNEL, ROWS)
    assert binding >= 6, f"the funnel binds in only {binding} of 12 problems"
    assert compared >= 6, f"only {compared} of 12 solves converged"
    assert worst <= 1e-4, f"u0 error {worst:.3g}"


@pytest.mark.parametrize("directions", FORMS)
def test_gradients_through_the_funnel_match_ipopt_finite_differences(drone, directions):
    from mpc_oracle import finite_difference_error, implicit_jacobian

    actor, oracle, cfg = drone
    problems, pad = _off_centre_problems(3, seed=5, zc=cfg.contact_height)
    J = implicit_jacobian(actor.ocp, problems, pad)
    binding = []

    def count_binding(g):
        funnel = g[FUNNEL::ROWS]
        binding.append(oracle.last_slacks.max() > 1e-6 or bool(np.any(np.abs(funnel) < 1e-6)))

    worst, compared, skipped = finite_difference_error(
        oracle, problems, J, count_binding, pad, directions=directions
    )
    assert sum(binding) >= 2, f"the funnel binds in {sum(binding)} of 3 problems"
    assert compared >= (150 if directions is None else 10) and skipped <= 0.1 * (compared + skipped)
    assert worst <= 1e-4, f"max |du0/dp - FD| = {worst:.3g}"
