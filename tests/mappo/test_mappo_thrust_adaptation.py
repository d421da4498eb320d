"""Thrust adaptation in the MAPPO pipeline (``actor.mpc_thrust_adaptation_s``): a run none
of whose MPC models has a thrust gain refuses it. The landing pipeline with it on runs in
``test_mappo_linearized.py``."""

import pytest
from toy_env import ToyEnv, toy_config

from marlmpc.mappo.learners import Learners


def test_a_run_without_a_thrust_gain_refuses_the_setting():
    cfg = toy_config("mpc", actor={"mpc_thrust_adaptation_s": 0.5})  # rover models only
    with pytest.raises(ValueError, match="no agent's MPC model has a thrust gain"):
        Learners.build(ToyEnv(n_worlds=4), cfg.actor, cfg.critic)
