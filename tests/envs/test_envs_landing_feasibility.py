"""Feasibility: the scripted controller lands on the rover (200 episodes as 200 worlds) under
the published success criteria (zone radius and sink tolerance of the level, relative speed
< 0.1 m/s, tilt < 0.05 rad) and the published 0.1 rad tilt box."""

import jax
import numpy as np
import pytest

from marlmpc.envs import make
from marlmpc.envs.landing.config import LEVELS
from marlmpc.envs.landing.scripted import ScriptedLanding, first_episode_outcomes


@pytest.fixture(scope="module")
def env():
    return make("landing", n_worlds=200)


def check(out, level):
    # Each world's first episode ended in exactly one way, landings inside the level's zone.
    ways = out["landed"].astype(int) + out["crashed"] + out["out_of_bounds"] + out["timed_out"]
    assert np.all(ways == 1)
    assert np.nanmax(out["landing_error"]) < float(LEVELS.landing_zone_radius[level - 1])


def test_scripted_controller_lands_on_the_still_rover_at_level_1(env):
    out = jax.tree.map(np.asarray, first_episode_outcomes(env, jax.random.key(0), level=1))
    assert out["landed"].mean() >= 0.95, {k: out[k].mean() for k in ("landed", "crashed")}
    check(out, 1)


@pytest.mark.slow
def test_scripted_controller_lands_on_the_circling_rover_at_level_6(env):
    # Level 6: rover spawn +-2 m with initial velocities up to 1 m/s, drone spawn +-4.5 m,
    # mass sigma 5 g, OU disturbances, sink < 0.05 m/s inside 5 cm of the pad centre.
    # Measured 0.995 (seeds 1 and 2; level 1: 1.0, largest landing error 0.03 m).
    ctrl = ScriptedLanding(rover_path="circle")
    out = jax.tree.map(np.asarray, first_episode_outcomes(env, jax.random.key(1), ctrl, level=6))
    assert out["landed"].mean() >= 0.9, {k: out[k].mean() for k in ("landed", "crashed")}
    check(out, 6)
