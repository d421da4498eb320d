"""Untrained agents at the published initial exploration noise, against the authors' env.

Normalized actions ~ N(0, exp(log_std)) with each agent's published initial log-std: the
per-step reward scales that decide whether early learning sees dying or living as better.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from marlmpc.envs import make
from marlmpc.envs.landing.env import DRONE_LOG_STD, ROVER_LOG_STD
from marlmpc.envs.pursuit_evasion.env import INITIAL_LOG_STD

PUBLISHED_PE_MEDIAN = -0.042
"""Median per-step team reward at level 1 under the initial noise, steps without a death
(the authors' env, 512 worlds; this project's env measured -0.045 over full episodes)."""
PUBLISHED_PE_TERMS = {
    "proximity": 0.033,
    "control_smoothness": -0.042,
    "thrust_smoothness": -0.018,
    "velocity": -0.003,
}
PUBLISHED_LANDING_SMOOTHNESS = 0.11
"""Mean per-step drone smoothness cost (thrust + rpy) at the initial noise, published runs."""


def noisy_rollout(env, key, steps, log_std):
    """(rewards, quiet, terms) per step of ``steps`` steps with Gaussian actions of std
    exp(log_std[agent]); ``quiet``: the world's drones all lived before and after the step
    and no episode ended (pursuit-evasion) or every step (other envs)."""
    n = env.n_worlds
    std = {a: jnp.exp(jnp.asarray(log_std[a], jnp.float32)) for a in env.agents}

    def one(state, k):
        ka, ks = jax.random.split(k)
        keys = jax.random.split(ka, len(env.agents))
        acts = {
            a: jax.random.normal(kk, (n, env.act_dim[a])) * std[a]
            for a, kk in zip(env.agents, keys, strict=True)
        }
        _, nxt, rewards, _, info = env.step(ks, state, acts)
        if hasattr(state, "alive"):
            after = info["pursuer_alive"].all(1)
            for a in env.agents:
                after &= info["alive"][a]
            quiet = state.alive.all(1) & after & ~info["episode_done"]
        else:
            quiet = jnp.ones((n,), bool)
        return nxt, (rewards[env.agents[0]], quiet, info["reward_terms"])

    @jax.jit
    def run(key):
        k_reset, k_run = jax.random.split(key)
        _, state = env.reset(k_reset)
        return jax.lax.scan(one, state, jax.random.split(k_run, steps))[1]

    return jax.tree.map(np.asarray, run(key))


def test_pursuit_evasion_median_team_reward_matches_the_published_env():
    # 128 worlds x 100 steps, every step without a death (first and later episodes):
    # seeds 0-5 gave medians -0.043 to -0.045 (512 worlds, full first episodes: -0.045).
    env = make("pursuit_evasion", n_worlds=128, level=1)
    reward, quiet, terms = noisy_rollout(
        env, jax.random.key(0), 100, {a: INITIAL_LOG_STD for a in env.agents}
    )
    assert quiet.sum() > 5000
    median = float(np.median(reward[quiet]))
    assert median == pytest.approx(PUBLISHED_PE_MEDIAN, abs=0.03)
    assert median == pytest.approx(-0.044, abs=0.005)  # this env's own value, for drift
    # The terms that make it up (published medians): proximity, rpy and thrust smoothness.
    for name, value in PUBLISHED_PE_TERMS.items():
        got = float(np.median(terms[name][quiet]))
        assert got == pytest.approx(value, abs=max(0.4 * abs(value), 0.003)), name


def test_landing_drone_smoothness_cost_matches_the_published_scale():
    # 128 worlds x 200 steps; 256 worlds x 300 steps gave mean 0.107, median 0.085.
    env = make("landing", n_worlds=128, level=1)
    log_std = {"drone": DRONE_LOG_STD, "rover": ROVER_LOG_STD}
    _, _, terms = noisy_rollout(env, jax.random.key(0), 200, log_std)
    cost = -(terms["thrust_smoothness"] + terms["rpy_smoothness"])
    assert np.all(cost >= 0.0)
    mean = float(cost.mean())
    assert PUBLISHED_LANDING_SMOOTHNESS / 2 < mean < 2 * PUBLISHED_LANDING_SMOOTHNESS, mean
    # Independent Monte Carlo of the same quantity: commands c(a) = box-mapped, clipped
    # Gaussian actions, cost 3 dT^2 + 5 |d rpy|^2 between independent draws.
    rng = np.random.default_rng(0)
    low, high = (np.asarray(b) for b in env.cfg.drone_action_box())
    a = np.clip(rng.normal(size=(2, 200_000, 4)) * np.exp(DRONE_LOG_STD), -1.0, 1.0)
    c = low + (a + 1.0) / 2.0 * (high - low)
    d = c[0] - c[1]
    expected = float(np.mean(3.0 * d[:, 3] ** 2 + 5.0 * np.sum(d[:, :3] ** 2, axis=1)))
    assert mean == pytest.approx(expected, rel=0.1), (mean, expected)
