"""Learning tests: MAPPO with the MPC actor improves a policy within a CPU budget.

Calibration (2-core CPU shared with other jobs): on the toy task (three
rover-model robots reaching a goal, one shared and one own actor), the MPC actor's mean
episode return went from -0.3 (first iteration) to 7.5 after 20 iterations of 32 worlds x
40 steps (~25 s after ~90 s of compilation). The test asserts a rise above 4.0 within 30
iterations, about half of the measured gain. The landing task's learning test is
tests/test_landing_learning.py.
"""

import jax
import numpy as np
import pytest
from toy_env import ToyEnv, toy_config

from marlmpc.mappo.trainer import MAPPO

RETURN_THRESHOLD = 4.0


@pytest.mark.optimized  # 202 s with XLA's optimizations off, 150 s on (cold, one loaded core)
def test_mpc_actor_learns_the_toy_task():
    config = toy_config(
        "mpc",
        total_world_steps=32 * 40 * 30,
        ppo={"n_worlds": 32, "rollout_length": 40, "epochs": 4, "minibatches": 2, "lr": 1e-3},
        actor={"mpc_iterations": 12, "hidden": [64, 64]},
        critic={"hidden": [64, 64]},
    )
    algo = MAPPO(ToyEnv(n_worlds=32, max_steps=40), config)
    state = algo.init()
    returns, nonconverged = [], []
    for _ in range(30):
        state, metrics = algo.iteration(state)
        metrics = jax.device_get(metrics)
        returns.append(float(metrics["episode_return"]))
        nonconverged.append(float(metrics["mpc_nonconverged"]))
        if np.mean(returns[-3:]) >= RETURN_THRESHOLD and len(returns) >= 3:
            break
    assert returns[0] < 1.0, returns[:3]
    assert np.mean(returns[-3:]) >= RETURN_THRESHOLD, returns
    assert max(nonconverged) < 0.05
