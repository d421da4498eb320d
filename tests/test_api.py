"""The library's front door (``marlmpc.make``, ``load_policy``, ``evaluate``, ``train``)."""

import subprocess
import sys

import jax
import numpy as np
import pytest

import marlmpc
from marlmpc.eval.episodes import learned_controller


def test_import_is_cheap():
    code = (
        "import sys, marlmpc;"
        " print(any(m.split('.')[0] in ('jax', 'crazyflow') for m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


@pytest.fixture(scope="module")
def policy():
    return marlmpc.load_policy("landing_mlp_256x2")


def test_load_policy_acts_as_the_evaluation_does(policy):
    assert policy.agents == ("drone", "rover") and policy.level == 6
    env = policy.make_env(n_worlds=3)
    obs, state = env.reset(jax.random.key(0))
    actions, memory = policy.act(obs, env.mpc_state(state))
    want, _ = learned_controller(env, policy.run.learners).act(
        policy.run.params, obs, state, policy.init_memory(3)
    )
    for a in policy.agents:
        np.testing.assert_allclose(np.asarray(actions[a]), np.asarray(want[a]), atol=1e-6)
    # one world without the batch axis; sampled actions differ from the means
    one, _ = policy.act({a: o[0] for a, o in obs.items()})
    np.testing.assert_allclose(np.asarray(one["drone"]), np.asarray(actions["drone"][0]), atol=1e-6)
    drawn, _ = policy.act(obs, key=jax.random.key(1))
    assert not np.allclose(np.asarray(drawn["drone"]), np.asarray(actions["drone"]))
    with pytest.raises(KeyError, match="lacks agents"):
        policy.act({"drone": obs["drone"]})


def test_errors_name_the_problem():
    with pytest.raises(FileNotFoundError, match="shipped: .*landing_mpc"):
        marlmpc.load_policy("no_such_policy")
    with pytest.raises(KeyError, match="unknown environment"):
        marlmpc.make("no_such_env")
    with pytest.raises(KeyError, match="unknown preset"):
        marlmpc.train("no_such_preset")
    with pytest.raises(AttributeError, match="no attribute"):
        marlmpc.nothing  # noqa: B018


def test_evaluate_reports_the_table():
    report = marlmpc.evaluate("landing_mlp_256x2", episodes=4, level=1, seed=0)
    t = report["table"]
    assert report["episodes"] == 4 and report["level"] == 1
    assert t["landed"] + t["crashed"] + t["timeout"] + t["out_of_bounds"] == 4
    assert t["landing_rate"] >= 0.5  # the level-6 MLP lands level 1's trials


@pytest.mark.slow
def test_train_a_preset_with_overrides(tmp_path):
    small = {"n_worlds": 8, "rollout_length": 16, "epochs": 1, "minibatches": 1}
    result = marlmpc.train(
        "landing_mlp", runs=tmp_path, name="tiny", total_world_steps=256, ppo=small
    )
    assert int(result.state.iteration) == 2 and (tmp_path / "tiny" / "checkpoint.npz").exists()
    assert marlmpc.load_policy(tmp_path / "tiny").level == 1
    with pytest.raises(FileExistsError, match="already exists"):
        marlmpc.train("landing_mlp", runs=tmp_path, name="tiny")
