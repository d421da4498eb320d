"""Running mean/std standardization of actor observations and critic states."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from toy_env import ToyEnv, toy_config

from marlmpc.mappo import checkpoint
from marlmpc.mappo.normalization import CLIP, RunningStats
from marlmpc.mappo.trainer import MAPPO


def test_merging_masked_batches_gives_the_statistics_of_the_valid_rows():
    rng = np.random.default_rng(0)
    a, b = rng.normal(3.0, 2.0, (7, 5, 4)), rng.normal(-1.0, 0.5, (3, 5, 4))
    ma, mb = rng.random((7, 5)) < 0.6, rng.random((3, 5)) < 0.6
    stats = RunningStats.init((4,)).merge(jnp.asarray(a), jnp.asarray(ma))
    stats = stats.merge(jnp.asarray(b), jnp.asarray(mb))
    rows = np.concatenate([a[ma], b[mb]])
    np.testing.assert_allclose(np.asarray(stats.mean), rows.mean(0), rtol=1e-5)
    np.testing.assert_allclose(np.asarray(stats.var), rows.var(0), rtol=1e-4)
    assert float(stats.count) == len(rows)
    # An empty batch changes nothing.
    same = stats.merge(jnp.asarray(b), jnp.zeros((3, 5), bool))
    np.testing.assert_allclose(np.asarray(same.mean), np.asarray(stats.mean))
    np.testing.assert_allclose(np.asarray(same.var), np.asarray(stats.var))


def test_standardize_clips_and_passes_no_gradient_to_the_statistics():
    stats = RunningStats(jnp.asarray([1.0, -2.0]), jnp.asarray([4.0, 0.25]), jnp.asarray(10.0))
    x = jnp.asarray([[3.0, -1.5], [100.0, -100.0]])
    np.testing.assert_allclose(np.asarray(stats.standardize(x)), [[1.0, 1.0], [CLIP, -CLIP]])
    g = jax.grad(lambda s: jnp.sum(s.standardize(x)))(stats)
    assert float(jnp.abs(g.mean).sum() + jnp.abs(g.var).sum()) == 0.0


def test_training_merges_each_rollout_and_checkpoints_keep_the_statistics(tmp_path):
    env = ToyEnv(n_worlds=8)
    algo = MAPPO(env, toy_config(ppo={"normalize_inputs": True}))
    ts = algo.init()
    name, group = algo.learners.names[0], algo.learners.groups[0]
    assert float(ts.params[name]["obs_norm"].count) == 0.0
    before = ts
    ts, _ = algo.iteration(ts)
    # The first rollout used the empty statistics (identity); its valid observations are
    # now merged: replay the same rollout to read them.
    from marlmpc.mappo.rollout import rollout

    key, k_roll, _ = jax.random.split(before.key, 3)
    scales = {n: (s.mean, s.std) for n, s in before.value_stats.items()}
    _, traj = rollout(env, algo.learners, before.params, scales, before.carry, k_roll, 16)
    obs = np.stack([np.asarray(traj.obs[a]) for a in group])
    valid = np.stack([np.asarray(traj.valid[a]) for a in group])
    stats = ts.params[name]["obs_norm"]
    assert float(stats.count) == valid.sum()
    np.testing.assert_allclose(np.asarray(stats.mean), obs[valid].mean(0), rtol=1e-4, atol=1e-6)
    state_stats = ts.params[name]["state_norm"]
    assert float(state_stats.count) == valid.any(axis=0).sum()
    # The optimizer never touches the statistics; checkpoints carry them exactly.
    checkpoint.save(tmp_path, ts, {"iteration": 1})
    restored, _ = checkpoint.load(tmp_path, algo.init())
    np.testing.assert_array_equal(
        np.asarray(restored.params[name]["obs_norm"].mean), np.asarray(stats.mean)
    )


def test_without_normalization_the_parameters_hold_no_statistics():
    algo = MAPPO(ToyEnv(n_worlds=8), toy_config(ppo={"normalize_inputs": False}))
    params = algo.init().params
    assert all(set(p) == {"actor", "critic"} for p in params.values())
    with pytest.raises(KeyError):
        params[algo.learners.names[0]]["obs_norm"]
