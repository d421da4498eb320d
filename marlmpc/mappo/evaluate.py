"""Evaluating a trained TrainState: success rate over the first episode of every world."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from marlmpc.mappo.rollout import Carry, rollout
from marlmpc.mappo.trainer import MAPPO, TrainState


def evaluate(
    algo: MAPPO,
    state: TrainState,
    key: jax.Array,
    deterministic: bool = True,
    chunk: int = 64,
    max_steps: int = 5000,
) -> dict[str, float]:
    """Run fresh episodes at the state's curriculum level until every world finished one.

    Counts only each world's first episode (so short, failed episodes are not over-counted).

    Returns:
        {"episodes", "success_rate", "episode_return", "episode_length"} as floats.
    """
    env, learners = algo.env, algo.learners
    k_reset, key = jax.random.split(key)
    obs, env_state = env.reset(k_reset, state.curriculum.level)
    w = env.n_worlds
    carry = Carry(
        env_state=env_state,
        obs=obs,
        active={a: jnp.ones((w,), bool) for a in env.agents},
        warm={a: learners.actors[n].cold_start(w) for n, _, a in learners.members()},
    )
    scales = {n: (s.mean, s.std) for n, s in state.value_stats.items()}
    run = jax.jit(lambda p, sc, c, k: rollout(env, learners, p, sc, c, k, chunk, deterministic))
    seen = np.zeros(w, bool)
    success, ret, length = np.zeros(w), np.zeros(w), np.zeros(w)
    for _ in range(max(1, max_steps // chunk)):
        key, k = jax.random.split(key)
        carry, traj = run(state.params, scales, carry, k)
        done = np.asarray(traj.episode_done)
        for t in range(done.shape[0]):
            first = done[t] & ~seen
            success[first] = np.asarray(traj.success[t])[first]
            ret[first] = np.asarray(traj.episode_return[t])[first]
            length[first] = np.asarray(traj.episode_length[t])[first]
            seen |= done[t]
        if seen.all():
            break
    n = max(int(seen.sum()), 1)
    return {
        "episodes": float(seen.sum()),
        "success_rate": float(success[seen].sum() / n),
        "episode_return": float(ret[seen].sum() / n),
        "episode_length": float(length[seen].sum() / n),
    }
