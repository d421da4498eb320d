"""Feasibility: the scripted controller lands on the rover (200 episodes as 200 worlds)."""

import jax
import numpy as np
import pytest

from marlmpc.envs import make
from marlmpc.envs.landing.scripted import ScriptedLanding, first_episode_outcomes


@pytest.fixture(scope="module")
def env():
    return make("rover_landing", n_worlds=200)


@pytest.mark.slow
def test_scripted_controller_lands_on_the_still_rover_at_level_1(env):
    out = jax.tree.map(np.asarray, first_episode_outcomes(env, jax.random.key(0), level=1))
    assert out["landed"].mean() >= 0.95, {k: out[k].mean() for k in ("landed", "crashed")}
    assert np.nanmax(out["landing_error"]) <= env.cfg.landing_zone_radius
    # Each world's first episode ended in exactly one way.
    ways = out["landed"].astype(int) + out["crashed"] + out["out_of_bounds"] + out["timed_out"]
    assert np.all(ways == 1)


@pytest.mark.slow
def test_scripted_controller_lands_on_the_circling_rover_at_level_6(env):
    ctrl = ScriptedLanding(rover_path="circle")
    out = jax.tree.map(np.asarray, first_episode_outcomes(env, jax.random.key(1), ctrl, level=6))
    # Measured 0.985 (200 worlds, attitude loop at 50 Hz); the issue asks only to quote it.
    assert out["landed"].mean() >= 0.9, {k: out[k].mean() for k in ("landed", "crashed")}
