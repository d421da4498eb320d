"""The mass sweep: masses reach the simulator, a heavier evader sinks at the nominal hover
thrust, and the MPC model of the actors keeps the nominal mass."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from marlmpc.dynamics import quadrotor
from marlmpc.envs import drone_world as dw
from marlmpc.envs import make
from marlmpc.eval.episodes import constant_controller
from marlmpc.eval.sweep import (
    PAPER_MASSES_G,
    mass_sweep,
    read_sweep,
    set_evader_masses,
    sweep_runner,
    write_sweep,
)
from marlmpc.mappo import checkpoint, run
from marlmpc.mappo.config import ActorConfig, TrainConfig, override
from marlmpc.mappo.learners import make_actor
from marlmpc.mappo.trainer import MAPPO


def test_paper_grid_is_eleven_masses_in_two_gram_steps():
    assert len(PAPER_MASSES_G) == 11
    assert PAPER_MASSES_G[0] == 30.6 and PAPER_MASSES_G[-1] == 50.6
    np.testing.assert_allclose(np.diff(PAPER_MASSES_G), 2.0)


def test_masses_reach_the_simulator_and_a_heavier_evader_sinks_at_hover_thrust():
    env = make("pursuit_evasion", n_worlds=2, level=10, randomize=False)
    obs, state = env.reset(jax.random.key(0))
    masses = jnp.asarray([[30.6, 50.6], [50.6, 40.6]]) * 1e-3
    _, heavy = set_evader_masses(env, obs, state, masses)
    np.testing.assert_allclose(dw.mass(heavy.sim)[:, :2], masses, rtol=1e-6)
    np.testing.assert_allclose(dw.mass(heavy.sim)[:, 2:], env.cfg.nominal_mass, rtol=1e-6)
    np.testing.assert_array_equal(dw.position(heavy.sim), dw.position(state.sim))

    # Zero normalized action: level attitude and the nominal hover thrust m g (the box centre).
    np.testing.assert_allclose(env.evader_command(jnp.zeros(4))[3], 0.0406 * dw.GRAVITY, rtol=1e-6)
    hover = constant_controller({a: (0.0, 0.0, 0.0, 0.0) for a in env.agents})
    run = sweep_runner(env, hover, steps=25, trace=lambda s: dw.position(s.sim))
    res = jax.device_get(run(None, jax.random.key(0), masses))
    dz = np.asarray(res.trace[-1, :, :2, 2] - res.trace[0, :, :2, 2])  # (world, evader), 0.5 s
    # World 0: 30.6 g rises, 50.6 g sinks; world 1: 50.6 g sinks, nominal 40.6 g holds.
    assert dz[0, 0] > 0.05 and dz[0, 1] < -0.05
    assert dz[1, 0] < -0.05 and abs(dz[1, 1]) < 0.02
    np.testing.assert_allclose(dz[0, 1], dz[1, 0], atol=1e-4)  # same mass, same sink


def test_mpc_actor_model_stays_nominal_whatever_the_simulated_mass():
    env = make("pursuit_evasion", n_worlds=1)
    actor = make_actor(ActorConfig(kind="mpc"), env.specs["evader_0"])
    nominal = quadrotor.so_rpy_params(ActorConfig().drone_mass)
    u = jnp.asarray([0.0, 0.0, 0.0, quadrotor.hover_thrust(nominal)])
    xdot = actor.ocp.dynamics(jnp.zeros(12).at[2].set(1.0), u)
    # The MPC model hovers at the nominal hover thrust: it was built for 40.6 g, and the
    # sweep passes masses only to the simulator (set_evader_masses), never to the actors.
    assert abs(float(xdot[8])) < 1e-5
    assert ActorConfig().drone_mass == quadrotor.NOMINAL_MASS_KG == 0.0406


def test_mass_sweep_of_a_run_fills_the_grid_and_writes_csv_and_json(tmp_path):
    config = override(
        TrainConfig(),
        {
            "name": "pe",
            "env": "pursuit_evasion",
            "total_world_steps": 64,
            "env_kwargs": {"episode_seconds": 1.0},  # 50-step episodes keep the test short
            "ppo": {"n_worlds": 4, "rollout_length": 8, "minibatches": 2},
            "actor": {"hidden": [16]},
            "critic": {"hidden": [16]},
        },
    )
    directory = run.prepare_run_dir(config, tmp_path)
    checkpoint.save(directory, MAPPO(run.make_env(config), config).init(), {"world_steps": 0})
    cells = []
    result = mass_sweep(
        directory, episodes=3, masses_g=(30.6, 50.6), progress=lambda *a: cells.append(a)
    )
    assert result["level"] == 10 and result["episodes"] == 3
    assert [c[:2] for c in cells] == [(1, 4), (2, 4), (3, 4), (4, 4)]
    win = np.asarray(result["win_rate"])
    total = win + np.asarray(result["pursuer_win_rate"]) + np.asarray(result["timeout_rate"])
    assert win.shape == (2, 2)
    np.testing.assert_allclose(total, 1.0)
    json_path, csv_path = write_sweep(result, tmp_path / "out")
    assert read_sweep(tmp_path / "out") == result
    lines = csv_path.read_text().splitlines()
    assert len(lines) == 5 and lines[1].startswith("30.6,30.6,3,")
    with pytest.raises(FileNotFoundError, match="run marlmpc sweep-mass first"):
        read_sweep(tmp_path / "none")
