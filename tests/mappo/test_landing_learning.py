"""Learning test: the MPC actors raise their landing rate on landing level 1.

Settings are the quickstart's (preset ``landing_mpc_prior`` with
``marlmpc.cli.training.QUICKSTART``: 64 worlds x 64 steps, lr 5e-4, dt 0.1 s MPC with the
hand-set landing prior, exploration log-std -2), on the landing env of the published runs
(25 s episodes, touchdown within 0.10 m, relative speed < 0.1 m/s, sink < 0.08 m/s, tilt
< 0.05 rad). The landing rate is the training one (sampled actions): landed episodes over
episodes completed in a window of 10 iterations (10-18 episodes end per iteration, so a
window holds about 130).

Calibration (this 2-core CPU, 80 iterations, windows of iterations 1-10,
11-20, ...; ``python studies/linearized_equivalence.py landing MODE SEED``). The preset's
linearized update, seed 0: 0.59, 0.63, 0.77, 0.58, 0.60, 0.72, 0.58, 0.60 (seeds 1, 2:
first window 0.70 / 0.42, later windows 0.63-0.82). The re-solving update, seeds 0-2: first
window 0.40-0.61, later 0.31-0.81. PPO thus adds about 0.1 to the prior's sampled rate,
early. The test asserts an initial window below 0.70 and a later window (sliding, from
iteration 20) at 0.70 or more within 80 iterations; a policy that stayed at 0.58 would
reach it in about 4 % of runs (a window holds about 130 episodes).
"""

import jax
import numpy as np
import pytest

from marlmpc.cli.training import QUICKSTART, QUICKSTART_PRESET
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
@pytest.mark.optimized  # 80 training iterations: compiled code dominates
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
