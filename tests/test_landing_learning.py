"""Learning test: the MPC actors raise their landing rate on landing level 1.

Settings are the quickstart's (preset ``landing_mpc_prior`` with
``marlmpc.mappo.commands.QUICKSTART``: 64 worlds x 64 steps, lr 5e-4, dt 0.1 s MPC with the
hand-set landing prior, exploration log-std -2). The landing rate is
the training one (sampled actions): landed episodes over episodes completed in a window of
iterations.

Calibration (this 2-core CPU, 2026-12-13, seed 0, ~3.5 s per iteration after ~70 s of
compilation): the rate of iterations 1-10 was 0.32 (the untrained prior lands 100 % with
deterministic actions, 27 % with noise std 0.135 on every action, measured separately);
windows of 10 iterations then reached 0.40 (iteration 33), 0.50 (38), 0.60 (52) and 0.72
(62), with the log-std almost unchanged (std 0.135 -> 0.128 in a 59-iteration run), so the
rise comes from the MPC cost parameters. The test asserts an initial rate below 0.45 and a
window at 0.5 or more within 80 iterations, and stops at the first such window (iteration
38 here: ~3.5 min with compilation; seeds 1 and 2 reached 0.5 at iterations 44 and 36).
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
INITIAL_MAX = 0.45  # landing rate of iterations 1-10 must stay below this
THRESHOLD = 0.5  # ... and some later window of 10 iterations must reach this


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
