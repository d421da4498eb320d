"""Untrained evaders on every curriculum level: win rates of hovering evaders and of evaders
acting with the initial exploration noise, free wins at spawn, and the median per-step team
reward under that noise, beside the authors' published env (``../shared/REFERENCE.md``).

    python studies/pursuit_baselines.py [--worlds 512] [--seed 0] [--levels 1 2 ...]
        [--no-randomize]

Every world plays its first episode to the end (1000 steps at most); "free" wins are evader
wins decided on the first step because the pursuers spawned inside their collision
distance.
"""

from __future__ import annotations

import argparse

import jax
import jax.numpy as jnp
import numpy as np

from marlmpc.envs import make
from marlmpc.envs.pursuit_evasion.env import INITIAL_LOG_STD

# Published env (their code on crazyflow 0.4.0, 512 worlds, seed 0), level 1..10.
PUBLISHED = {
    "hover": (0.74, 0.56, 0.43, 0.38, 0.35, 0.34, 0.25, 0.20, 0.12, 0.11),
    "free": (0.47, 0.16, 0.14, 0.13, 0.13, 0.13, 0.09, 0.05, 0.02, 0.02),
    "noise": (0.75, 0.51, 0.36, 0.35, 0.31, 0.32, 0.22, 0.18, 0.10, 0.09),
}
PUBLISHED_MEDIAN_REWARD = -0.042


def first_episodes(env, key: jax.Array, noise_std: np.ndarray | None) -> dict[str, np.ndarray]:
    """Outcomes of every world's first episode; per-step team rewards of steps without a
    death (worlds still in their first episode)."""
    n = env.n_worlds
    k_reset, key = jax.random.split(key)
    _, state = env.reset(k_reset)
    std = jnp.zeros(4) if noise_std is None else jnp.asarray(noise_std, jnp.float32)

    def one(carry, k):
        st = carry
        ka, ks = jax.random.split(k)
        noise = jax.random.normal(ka, (n, 2, 4)) * std
        actions = {a: noise[:, i] for i, a in enumerate(env.agents)}
        _, st2, rewards, _, info = env.step(ks, st, actions)
        alive_before = st.alive.sum(axis=1)
        died = info["alive"]["evader_0"].astype(int) + info["alive"]["evader_1"].astype(int)
        quiet = (alive_before == 4) & (died + info["pursuer_alive"].sum(axis=1) == 4)
        out = (
            info["episode_done"],
            info["evader_win"],
            info["free_win"],
            rewards["evader_0"],
            quiet & ~info["episode_done"],
        )
        return st2, out

    run = jax.jit(lambda s, k: jax.lax.scan(one, s, jax.random.split(k, 1000)))
    _, (done, win, free, reward, quiet) = run(state, key)
    done, win, free = np.asarray(done), np.asarray(win), np.asarray(free)
    first = np.argmax(done, axis=0)
    ended = done.any(axis=0)
    cols = np.arange(n)
    in_first = np.arange(done.shape[0])[:, None] <= first[None, :]
    quiet = np.asarray(quiet) & in_first
    return {
        "ended": ended,
        "win": win[first, cols] & ended,
        "free": free[first, cols] & ended,
        "quiet_rewards": np.asarray(reward)[quiet],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--worlds", type=int, default=512)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--levels", type=int, nargs="+", default=list(range(1, 11)))
    parser.add_argument(
        "--no-randomize", action="store_true", help="nominal masses, no disturbances"
    )
    args = parser.parse_args()
    std = np.exp(np.asarray(INITIAL_LOG_STD))
    print(
        "| level | hover wins (published) | free at spawn (published) |"
        " noise wins (published) | ended |"
    )
    print("|---|---|---|---|---|")
    medians = {}
    for level in args.levels:
        env = make(
            "pursuit_evasion", n_worlds=args.worlds, level=level, randomize=not args.no_randomize
        )
        key = jax.random.key(args.seed)
        hover = first_episodes(env, key, None)
        noisy = first_episodes(env, key, std)
        medians[level] = float(np.median(noisy["quiet_rewards"]))
        i = level - 1
        print(
            f"| {level} | {hover['win'].mean():.2f} ({PUBLISHED['hover'][i]:.2f}) |"
            f" {hover['free'].mean():.2f} ({PUBLISHED['free'][i]:.2f}) |"
            f" {noisy['win'].mean():.2f} ({PUBLISHED['noise'][i]:.2f}) |"
            f" {hover['ended'].mean():.2f} / {noisy['ended'].mean():.2f} |",
            flush=True,
        )
    for level, m in medians.items():
        note = f" (published {PUBLISHED_MEDIAN_REWARD})" if level == 1 else ""
        print(
            f"level {level}: median per-step team reward under the initial noise, steps"
            f" without a death: {m:.4f}{note}"
        )


if __name__ == "__main__":
    main()
