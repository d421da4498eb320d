"""Whole training runs on the toy env: determinism, resume, NaN guard, presets, curriculum."""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from toy_env import ToyEnv, toy_config

from marlmpc.mappo import checkpoint, run
from marlmpc.mappo.config import TrainConfig, override
from marlmpc.mappo.presets import load_preset, preset_names
from marlmpc.mappo.trainer import MAPPO

TIMING = ("iteration_s", "world_steps_per_s")


def _rows(run_dir):
    return [{k: v for k, v in r.items() if k not in TIMING} for r in run.read_metrics(run_dir)]


@pytest.fixture(scope="module")
def algo():
    """One compiled MAPPO shared by the run tests (compiling dominates their time)."""
    return MAPPO(ToyEnv(n_worlds=8), toy_config(checkpoint_every=2))


def _train(tmp_path, name, algo, seed=0, **kw):
    config = dataclasses.replace(algo.config, name=name, seed=seed)
    run_dir = run.prepare_run_dir(config, tmp_path)
    return run_dir, run.run_training(config, run_dir, algo=algo, **kw)


def test_same_seed_same_metrics_and_resume_is_exact(tmp_path, algo):
    full_dir, full = _train(tmp_path, "full", algo)
    again_dir, _ = _train(tmp_path, "again", algo)
    assert full.stopped == "done" and len(_rows(full_dir)) == algo.config.iterations == 4
    assert _rows(full_dir) == _rows(again_dir)
    other_dir, _ = _train(tmp_path, "other", algo, seed=1)
    assert _rows(other_dir) != _rows(full_dir)

    # Stop after 2 iterations (as an interrupted run would), then resume from the checkpoint.
    part_dir, part = _train(tmp_path, "part", algo, max_iterations=2)
    assert int(part.state.iteration) == 2
    resumed_config = run.load_run_config(part_dir)
    assert resumed_config == dataclasses.replace(algo.config, name="part")
    res = run.run_training(resumed_config, part_dir, resume=True, algo=algo)
    assert int(res.state.iteration) == 4
    assert _rows(part_dir) == [dict(r) for r in _rows(full_dir)]
    leaves = lambda s: jax.tree.leaves(s.params)  # noqa: E731
    for x, y in zip(leaves(res.state), leaves(full.state), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_run_dir_is_never_overwritten_without_force(tmp_path):
    config = toy_config(name="keep")
    run.prepare_run_dir(config, tmp_path)
    (tmp_path / "keep" / "marker").write_text("x")
    with pytest.raises(FileExistsError, match="--force"):
        run.prepare_run_dir(config, tmp_path)
    run.prepare_run_dir(config, tmp_path, force=True)
    assert not (tmp_path / "keep" / "marker").exists()


def test_nan_loss_stops_and_keeps_the_last_good_checkpoint(tmp_path, algo, monkeypatch):
    config = dataclasses.replace(algo.config, name="nan", checkpoint_every=100)
    run_dir = run.prepare_run_dir(config, tmp_path)
    real = algo.iteration

    def poisoned(ts):
        new, metrics = real(ts)
        bad = jnp.nan if int(ts.iteration) >= 2 else metrics["loss"]
        return new, {**metrics, "loss": bad}

    monkeypatch.setattr(algo, "iteration", poisoned)
    with pytest.raises(run.TrainingDiverged, match="loss became NaN/inf in iteration 3"):
        run.run_training(config, run_dir, algo=algo)
    meta = run.checkpoint.load(run_dir, algo.init())[1]
    assert meta["iteration"] == 2 and len(run.read_metrics(run_dir)) == 2


def test_keyboard_interrupt_saves_a_checkpoint(tmp_path, algo):
    config = dataclasses.replace(algo.config, name="ctrl_c", checkpoint_every=100)
    run_dir = run.prepare_run_dir(config, tmp_path)
    seen = []

    def progress(step, row):
        seen.append(step)
        if len(seen) == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run.run_training(config, run_dir, algo=algo, progress_fn=progress)
    assert run.checkpoint.load(run_dir, algo.init())[1]["iteration"] == 3


def test_metrics_are_finite_and_named(tmp_path, algo):
    run_dir, res = _train(tmp_path, "metrics", algo)
    row = run.read_metrics(run_dir)[-1]
    for key in (
        "success_rate", "level", "episode_length", "episode_return", "policy_loss", "value_loss",
        "entropy", "mpc_nonconverged", "world_steps_per_s", "loss", "grad_norm",
    ):  # fmt: skip
        assert key in row and math.isfinite(row[key]), key
    assert row["world_steps"] == 4 * 8 * 16
    assert (run_dir / "tb").is_dir() and (run_dir / "config.yaml").exists()


def test_curriculum_advances_only_at_block_ends():
    """Every episode succeeds; an iteration is 8 worlds x 16 steps = 128 world-steps, a block
    256: the level rises after every second iteration, never in between."""
    env = ToyEnv(n_worlds=8, goal_radius=1.3)  # spawn within 1.2 m: success at the first step
    algo = MAPPO(env, toy_config(curriculum_block_world_steps=256))
    ts = algo.init()
    levels = []
    for _ in range(4):
        ts, m = algo.iteration(ts)
        assert float(m["success_rate"]) == 1.0
        levels.append(int(ts.curriculum.level))
    assert levels == [1, 2, 2, 3] and int(ts.carry.env_state.level) == 3
    assert float(m["last_block_success_rate"]) == 1.0 and int(ts.curriculum.steps) == 0


def test_presets_load_and_bad_names_fail_clearly():
    names = preset_names()
    for expected in (
        "pursuit_evasion_mpc", "pursuit_evasion_mlp_256x2", "pursuit_evasion_mlp_512x2",
        "pursuit_evasion_mlp_512x3", "landing_mpc", "landing_mlp",
    ):  # fmt: skip
        assert expected in names
    cfg = load_preset("pursuit_evasion_mlp_512x3")
    assert cfg.actor.hidden == (512, 512, 512) and cfg.env == "pursuit_evasion"
    assert cfg.name == "pursuit_evasion_mlp_512x3" and cfg.ppo.lr_end == 1e-5
    assert load_preset("landing_mpc").actor.kind == "mpc"
    assert load_preset("landing_mpc", {"ppo": {"lr": 1e-4}}).ppo.lr == 1e-4
    with pytest.raises(KeyError, match="unknown preset 'landing_mcp'.*landing_mpc"):
        load_preset("landing_mcp")
    with pytest.raises(KeyError, match=r"override\.ppo: unknown field 'learning_rate'"):
        load_preset("landing_mpc", {"ppo": {"learning_rate": 1e-4}})
    with pytest.raises(TypeError, match="ppo.epochs: expected int"):
        override(TrainConfig(), {"ppo": {"epochs": "four"}})


def test_bad_settings_fail_clearly():
    env = ToyEnv(n_worlds=8)
    with pytest.raises(ValueError, match="must split into ppo.minibatches = 3"):
        MAPPO(env, toy_config(ppo={"minibatches": 3}))
    with pytest.raises(ValueError, match="env has 8 worlds but ppo.n_worlds = 16"):
        MAPPO(env, toy_config(ppo={"n_worlds": 16}))
    with pytest.raises(ValueError, match=r"actor\.kind: 'rnn' is not one of 'mlp', 'mpc'"):
        MAPPO(env, toy_config(actor={"kind": "rnn"}))
    with pytest.raises(ValueError, match="level 9 outside"):
        MAPPO(env, toy_config(level=9))


def test_iteration_returns_a_state_of_the_same_types(algo):
    """Same shapes, dtypes and weak types in and out, so iterations never recompile."""
    state = algo.init()
    new, _ = algo.iteration(state)
    types = lambda s: [jax.typeof(x) for x in jax.tree.leaves(s)]  # noqa: E731
    assert types(new) == types(state)


def test_stop_at_a_level_or_a_world_step_count_keeps_the_lr_schedule(tmp_path):
    """Every episode succeeds and a block is two iterations: level 3 is reached after the
    fourth of 8 iterations; stop_world_steps stops after three."""
    env = ToyEnv(n_worlds=8, goal_radius=1.3)
    config = toy_config(curriculum_block_world_steps=256, total_world_steps=8 * 16 * 8)
    algo = MAPPO(env, config)
    for changes, iterations, why in [
        ({"stop_level": 3}, 4, "reached level 3"),
        ({"stop_world_steps": 3 * 128}, 3, "reached 384 world-steps"),
    ]:
        stop = override(config, {"name": why.replace(" ", "_"), **changes})
        run_dir = run.prepare_run_dir(stop, tmp_path)
        result = run.run_training(stop, run_dir, env=env, algo=algo)
        assert (int(result.state.iteration), result.stopped) == (iterations, why)
        # Resuming with the goal still set stops at once; the schedule spans all 8.
        again = run.run_training(stop, run_dir, resume=True, env=env, algo=algo)
        assert int(again.state.iteration) == iterations and again.stopped == why
    assert algo.config.iterations == 8


def test_init_from_starts_a_fresh_run_from_trained_parameters(tmp_path, algo):
    src_dir, src = _train(tmp_path, "source", algo, max_iterations=2)
    fresh = algo.init(jax.random.key(5))
    started = run.start_from(fresh, src_dir, env=ToyEnv(n_worlds=8))
    for x, y in zip(
        jax.tree.leaves(started.params), jax.tree.leaves(src.state.params), strict=True
    ):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    assert int(started.iteration) == 0  # optimizer, worlds and curriculum stay fresh
    for x, y in zip(
        jax.tree.leaves(started.opt_state), jax.tree.leaves(fresh.opt_state), strict=True
    ):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    wider = MAPPO(ToyEnv(n_worlds=8), toy_config(actor={"hidden": [8]}))
    with pytest.raises(ValueError, match="do not fit"):
        run.start_from(wider.init(jax.random.key(0)), src_dir, env=ToyEnv(n_worlds=8))
    with pytest.raises(FileNotFoundError, match="not a run directory"):
        run.start_from(fresh, tmp_path / "missing", env=ToyEnv(n_worlds=8))


def test_carry_over_keeps_the_trained_state_under_a_new_config(tmp_path, algo):
    """The new directory holds the source's parameters, optimizer, iteration and meta with
    fresh episodes, resumes under its config, and never overwrites without force."""
    src_dir, src = _train(tmp_path, "source", algo, max_iterations=2)
    env = ToyEnv(n_worlds=8)
    config = override(algo.config, {"seed": 7})
    out = run.carry_over(src_dir, config, tmp_path / "moved", env=env)
    loaded, meta = checkpoint.load(out, algo.template())
    for part in ("params", "opt_state"):
        for x, y in zip(
            jax.tree.leaves(getattr(loaded, part)),
            jax.tree.leaves(getattr(src.state, part)),
            strict=True,
        ):
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    assert (
        int(loaded.iteration) == 2 and meta["world_steps"] == 2 * config.world_steps_per_iteration
    )
    assert meta["carried_over_from"] == str(src_dir)
    assert run.load_run_config(out).seed == 7
    assert (out / "metrics.csv").read_text() == (src_dir / "metrics.csv").read_text()
    again = run.run_training(config, out, resume=True, env=env, algo=algo, max_iterations=3)
    assert int(again.state.iteration) == 3
    with pytest.raises(FileExistsError, match="already exists"):
        run.carry_over(src_dir, config, out, env=env)
    wider = toy_config(actor={"hidden": [8]})
    with pytest.raises(ValueError, match="do not fit"):
        run.carry_over(src_dir, wider, tmp_path / "wider", env=env)
