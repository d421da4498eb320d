"""Learning test: the MPC actors raise their landing rate on landing level 1.

Settings are the quickstart's (preset ``landing_mpc_prior`` with
``marlmpc.mappo.commands.QUICKSTART``: 64 worlds x 64 steps, lr 5e-4, dt 0.1 s MPC with the
hand-set landing prior, exploration log-std -2), on the landing env of the published runs
(25 s episodes, touchdown within 0.10 m, relative speed < 0.1 m/s, sink < 0.08 m/s, tilt
< 0.05 rad). The landing rate is the training one (sampled actions): landed episodes over
episodes completed in a window of 10 iterations (10-18 episodes end per iteration, so a
window holds about 130).

Calibration (this 2-core CPU, 2026-12-15, seed 0, 80 iterations): the window of
iterations 1-10 landed 0.58; later windows 0.72 (iterations 11-20), 0.73 (16-25), 0.66,
0.62, 0.65, 0.74 (36-45), 0.70, 0.65, 0.66, 0.70, 0.70, 0.71, 0.74 (71-80); pooled over
20 iterations the rate sits at 0.66-0.69 after the first 20. PPO thus adds about 0.1 to
the prior's sampled rate, early. The test asserts an initial window below 0.70 (the
measured 0.58 is 2.6 standard errors below) and a later window at 0.70 or more within 80
iterations (reached in 7 of 15 windows here; a policy that stayed at 0.58 would reach it
in about 4 % of runs).
"""

import jax
import numpy as np
import pytest

from marlmpc.mappo.commands import QUICKSTART, QUICKSTART_PRESET
from marlmpc.mappo.presets import load_preset
from marlmpc.mappo.run import make_env
from marlmpc.mappo.trainer import MAPPO

WINDOW = 10  # iterations pooled into one landing rate
MAX_ITERATIONS = 80
INITIAL_MAX = 0.70  # landing rate of iterations 1-10 must stay below this
THRESHOLD = 0.70  # ... and some later window of 10 iterations must reach this


def _rate(landed: list[float], episodes: list[float]) -> float:
    return float(np.sum(landed) / max(np.sum(episodes), 1.0))


@pytest.mark.slow
def test_mpc_actors_raise_the_landing_rate():
    overrides = {k: v for k, v in QUICKSTART.items() if k not in ("name", "max_minutes")}
    config = load_preset(QUICKSTART_PRESET, overrides)
    algo = MAPPO(make_env(config), config)
    state = algo.init()
    landed, episodes, nonconverged = [], [], []
    best = 0.0
    for it in range(MAX_ITERATIONS):
        state, metrics = algo.iteration(state)
        m = jax.device_get(metrics)
        episodes.append(float(m["episodes"]))
        landed.append(float(m["success_rate"]) * float(m["episodes"]))
        nonconverged.append(float(m["mpc_nonconverged"]))
        if it + 1 == WINDOW:
            initial = _rate(landed, episodes)
            assert initial < INITIAL_MAX, (initial, landed, episodes)
        if it + 1 >= 2 * WINDOW:
            best = max(best, _rate(landed[-WINDOW:], episodes[-WINDOW:]))
            if best >= THRESHOLD:
                break
    assert best >= THRESHOLD, (best, landed, episodes)
    assert max(nonconverged) < 0.05, nonconverged
