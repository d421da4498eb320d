"""The pursuer law against hovering evaders: 200 episodes at level 1 and at level 10."""

import jax
import jax.numpy as jnp
import pytest

from marlmpc.envs import make

N_EPISODES = 200


def first_outcomes(level: int, seed: int = 0) -> dict[str, float]:
    """Run 200 worlds for one 20 s episode each with hovering evaders; rates of the outcomes
    of every world's first episode."""
    env = make("pursuit_evasion", n_worlds=N_EPISODES, level=level)
    hover = jnp.zeros((N_EPISODES, 4)).at[:, 3].set(env.hover_action)
    actions = {agent: hover for agent in env.agents}

    def run(key):
        _, state = env.reset(key)
        no = jnp.zeros(N_EPISODES, bool)

        def body(carry, k):
            state, done, pursuer_win, evader_win = carry
            _, state, _, _, info = env.step(k, state, actions)
            first = info["episode_done"] & ~done
            pursuer_win = jnp.where(first, info["pursuer_win"], pursuer_win)
            evader_win = jnp.where(first, info["evader_win"], evader_win)
            return (state, done | info["episode_done"], pursuer_win, evader_win), None

        keys = jax.random.split(key, env.cfg.episode_steps)
        (_, done, pw, ew), _ = jax.lax.scan(body, (state, no, no, no), keys)
        return done.mean(), pw.mean(), ew.mean()

    done, pw, ew = jax.jit(run)(jax.random.key(seed))
    return {"done": float(done), "pursuer_win": float(pw), "evader_win": float(ew)}


@pytest.mark.slow
@pytest.mark.parametrize("level, required", [(1, 0.95), (10, 0.90)])
def test_pursuers_capture_hovering_evaders(level, required):
    rates = first_outcomes(level)
    assert rates["done"] == 1.0  # every episode ends within its 20 s
    assert rates["pursuer_win"] >= required, rates
