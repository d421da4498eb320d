"""The linearized PPO update for MPC actors: exact at the rollout's parameters."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from toy_env import ToyEnv, toy_config

from marlmpc.mappo.rollout import rollout
from marlmpc.mappo.trainer import MAPPO
from marlmpc.mappo.update import Batch, joint_loss


def _algos():
    env = ToyEnv(n_worlds=8)
    small = {"mpc_iterations": 12, "hidden": [16, 16]}
    lin = MAPPO(env, toy_config("mpc", actor=small, ppo={"mpc_update": "linearized"}))
    res = MAPPO(env, toy_config("mpc", actor=small, ppo={"mpc_update": "resolve"}))
    return env, lin, res


@pytest.mark.integration
def test_linearized_loss_and_gradient_equal_the_resolved_ones_at_the_rollout_parameters():
    env, lin, res = _algos()
    ts = lin.init()
    scales = {n: (s.mean, s.std) for n, s in ts.value_stats.items()}
    _, traj = rollout(env, lin.learners, ts.params, scales, ts.carry, jax.random.key(3), 8)
    rng = np.random.default_rng(0)
    agents = env.agents
    noise = lambda: {a: jnp.asarray(rng.normal(size=(8, 8)), jnp.float32) for a in agents}  # noqa: E731
    batch = Batch.of(traj, noise(), noise(), traj.value)
    batch = jax.tree.map(lambda x: x.reshape((-1,) + x.shape[2:]), batch)
    grad = jax.value_and_grad(joint_loss, has_aux=True)
    (loss_l, diag_l), g_l = jax.jit(lambda p, b: grad(p, b, lin.learners, lin.config.ppo))(
        ts.params, batch
    )
    (loss_r, diag_r), g_r = jax.jit(lambda p, b: grad(p, b, res.learners, res.config.ppo))(
        ts.params, batch
    )
    # Ratio 1 at the old parameters on both paths: the stored log-probs are reproduced.
    assert abs(float(diag_l["approx_kl"])) < 1e-6 and abs(float(diag_r["approx_kl"])) < 1e-5
    assert float(loss_l) == pytest.approx(float(loss_r), rel=1e-4, abs=1e-5)
    for name in lin.learners.names:
        for a, b in zip(jax.tree.leaves(g_l[name]), jax.tree.leaves(g_r[name]), strict=True):
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=2e-3, atol=1e-5)
    # The MPC groups' actor gradients are not trivially zero.
    mpc = [n for n in lin.learners.names if lin.learners.linearizes(n)]
    assert mpc and float(jnp.abs(g_l[mpc[0]]["actor"]["net"]["layers"][0]["w"]).max()) > 1e-6


def test_progress_warns_once_when_the_linearization_error_stays_large(capsys):
    from marlmpc.cli.training import LIN_ERR_STREAK, LIN_ERR_WARN, ProgressBar
    from marlmpc.mappo.presets import load_preset

    row = {"world_steps_per_s": 1.0, "success_rate": 0.0, "level": 1.0, "episode_return": 0.0}
    big, small = {**row, "lin_err_rms": 2 * LIN_ERR_WARN}, {**row, "lin_err_rms": 0.0}
    with ProgressBar(load_preset("pursuit_evasion_mpc")) as bar:
        for step in range(LIN_ERR_STREAK - 1):  # spikes shorter than the streak: silent
            bar(step, big)
        bar(100, small)
        for step in range(LIN_ERR_STREAK - 1):
            bar(200 + step, big)
        assert "warning" not in capsys.readouterr().out
        for step in range(3):
            bar(300 + step, big)
    out = capsys.readouterr().out
    assert out.count("linearized MPC update has been off by") == 1, out


def test_linearized_iteration_on_agents_of_different_action_sizes():
    """Landing: the drone's MPC has 4 controls, the rover's 3; both linearize, and the
    iteration logs its linearization error. The drone adapts its thrust gain
    (``actor.mpc_thrust_adaptation_s``): only it carries an estimate, the rover's model
    having no gain."""
    from marlmpc.mappo.presets import load_preset
    from marlmpc.mappo.run import make_env

    config = load_preset(
        "landing_mpc",
        {
            "ppo": {"n_worlds": 4, "rollout_length": 4, "minibatches": 2,
                    "mpc_update": "linearized"},
            "actor": {"hidden": [16, 16], "mpc_iterations": 5, "mpc_thrust_adaptation_s": 0.5},
            "critic": {"hidden": [16, 16]},
        },
    )  # fmt: skip
    algo = MAPPO(make_env(config), config)
    assert all(algo.learners.linearizes(n) for n in algo.learners.names)
    state = algo.init()
    assert "gain" in state.carry.warm["drone"] and "gain" not in state.carry.warm["rover"]
    ts, m = algo.iteration(state)
    dtheta = np.asarray(ts.carry.warm["drone"]["gain"]["dtheta"])
    assert np.all(np.abs(dtheta) <= 0.5) and np.any(dtheta != 0)
    assert int(ts.iteration) == 1 and np.isfinite(float(m["loss"]))
    m = jax.device_get(m)  # the linearization error is logged
    for key in ("lin_err_rms", "lin_err_max", "lin_kl"):
        assert np.isfinite(float(m[key])) and float(m[key]) >= 0.0, key
    assert float(m["lin_err_max"]) >= float(m["lin_err_rms"])
