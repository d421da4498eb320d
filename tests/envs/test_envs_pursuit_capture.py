"""The pursuer law against hovering evaders, first episodes of 200 worlds at levels 1 and 10,
beside the authors' env (their code, 512 worlds): hovering evaders win 0.74 at level 1
(0.47 free at spawn) and 0.11 at level 10 (0.02 free); no episode times out."""

import jax
import jax.numpy as jnp
import pytest

from marlmpc.envs import make

N_EPISODES = 200
# level: (hover evader wins, of which free at spawn), published.
PUBLISHED = {1: (0.74, 0.47), 10: (0.11, 0.02)}


def first_outcomes(level: int, seed: int = 0) -> dict[str, float]:
    """Rates of the outcomes of every world's first episode with hovering evaders (zero
    normalized action: level, thrust m g)."""
    env = make("pursuit_evasion", n_worlds=N_EPISODES, level=level)
    actions = {agent: jnp.zeros((N_EPISODES, 4)) for agent in env.agents}

    def run(key):
        _, state = env.reset(key)
        no = jnp.zeros(N_EPISODES, bool)

        def body(carry, k):
            state, done, pursuer_win, evader_win, free = carry
            _, state, _, _, info = env.step(k, state, actions)
            first = info["episode_done"] & ~done
            pursuer_win = jnp.where(first, info["pursuer_win"], pursuer_win)
            evader_win = jnp.where(first, info["evader_win"], evader_win)
            free = jnp.where(first, info["free_win"], free)
            return (state, done | info["episode_done"], pursuer_win, evader_win, free), None

        keys = jax.random.split(key, env.cfg.episode_steps)
        (_, done, pw, ew, free), _ = jax.lax.scan(body, (state, no, no, no, no), keys)
        return done.mean(), pw.mean(), ew.mean(), free.mean()

    done, pw, ew, free = jax.jit(run)(jax.random.key(seed))
    return {
        "done": float(done),
        "pursuer_win": float(pw),
        "evader_win": float(ew),
        "free_win": float(free),
    }


@pytest.mark.parametrize("level", [1, pytest.param(10, marks=pytest.mark.slow)])
def test_hovering_evaders_win_as_often_as_in_the_published_env(level):
    # Measured (seeds 0, 1): level 1 0.715 / 0.76 (free 0.475), level 10 0.075 / 0.09.
    rates = first_outcomes(level)
    win, free = PUBLISHED[level]
    assert rates["done"] == 1.0  # every episode ends within its 20 s, none by timeout
    assert rates["evader_win"] + rates["pursuer_win"] == pytest.approx(1.0)
    # About 3 binomial standard deviations of 200 episodes.
    assert rates["evader_win"] == pytest.approx(win, abs=0.09 if level == 1 else 0.065), rates
    assert rates["free_win"] == pytest.approx(free, abs=0.1 if level == 1 else 0.03), rates
