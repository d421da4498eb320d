"""The rollout split by worlds over two devices: each device runs its own worlds."""

import jax
import numpy as np
import pytest
from jax.sharding import PartitionSpec
from toy_env import ToyEnv, toy_config

from marlmpc.envs import make
from marlmpc.envs.base import with_worlds
from marlmpc.mappo.sharding import AXIS, WorldLayout, choose_devices
from marlmpc.mappo.trainer import MAPPO

pytestmark = pytest.mark.skipif(
    len(jax.devices()) < 2, reason="needs two devices (tests/conftest.py makes two CPU devices)"
)


def _shard(layout: WorldLayout, tree, d: int, n: int):
    """Device d's part of a W-world tree, as the n-world tree its env works on."""
    leaves = [
        leaf[d * n : (d + 1) * n] if spec == PartitionSpec(AXIS) else leaf
        for leaf, spec in zip(layout.leaves(tree), layout.specs, strict=True)
    ]
    return layout.as_shard(leaves)


def _numbers(x) -> np.ndarray:
    """An array's values; a PRNG key's key data (crazyflow keeps one in its state)."""
    if jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key):
        x = jax.random.key_data(x)
    return np.asarray(x)


def _check_devices_run_their_own_worlds(algo: MAPPO):
    """The split rollout equals, per device d, the one-device rollout of d's worlds on the
    smaller env with the key folded with d."""
    ts = algo.init()
    carry, traj, last, _, _ = algo._collect_jit(jax.device_put(ts, algo.split.replicated()))
    _, k_roll, _ = jax.random.split(ts.key, 3)
    shared = (ts.params, algo._scales(ts.value_stats))
    n = algo._shard_env.n_worlds
    for d in range(algo.split.size):
        local = _shard(algo._carry_layout, ts.carry, d, n)
        want = algo._rollout(algo._shard_env, shared, local, jax.random.fold_in(k_roll, d))
        part = slice(d * n, (d + 1) * n)
        got = (
            _shard(algo._carry_layout, carry, d, n),
            jax.tree.map(lambda x, part=part: x[:, part], traj),
            jax.tree.map(lambda x, part=part: x[part], last),
        )
        for a, b in zip(jax.tree.leaves(got), jax.tree.leaves(want), strict=True):
            np.testing.assert_allclose(_numbers(a), _numbers(b), rtol=1e-5, atol=1e-6)
    # The two devices' worlds are not copies of each other.
    agent = algo.env.agents[-1]
    acts = np.asarray(traj.action[agent])
    assert not np.allclose(acts[:, :n], acts[:, n:])


def test_world_layout_splits_the_leaves_that_hold_worlds_and_shares_the_rest():
    env = make("pursuit_evasion", n_worlds=4)
    half = with_worlds(env, 2)
    assert type(half) is type(env) and half.n_worlds == 2 and half.cfg.n_worlds == 2
    k = jax.random.key(0)
    layout = WorldLayout.of(jax.eval_shape(env.reset, k), jax.eval_shape(half.reset, k), 4, 2)
    specs = set(layout.specs)
    assert specs == {PartitionSpec(), PartitionSpec(AXIS)}  # some shared, some split
    obs_specs = layout.specs[: len(jax.tree.leaves(jax.eval_shape(env.reset, k)[0]))]
    assert all(s == PartitionSpec(AXIS) for s in obs_specs)
    with pytest.raises(ValueError, match="not split on axis 0"):
        WorldLayout.of({"x": jax.ShapeDtypeStruct((4, 3), float)},
                       {"x": jax.ShapeDtypeStruct((4, 2), float)}, 4, 2)  # fmt: skip


@pytest.mark.integration
def test_split_rollout_of_linearized_mpc_actors_and_its_training_iteration():
    env = ToyEnv(n_worlds=8)
    small = {"mpc_iterations": 12, "hidden": [16, 16]}
    cfg = toy_config("mpc", actor=small, ppo={"mpc_update": "linearized", "rollout_length": 8})
    algo = MAPPO(env, cfg, devices=jax.devices()[:2])
    _check_devices_run_their_own_worlds(algo)
    ts, m = algo.iteration(algo.init())
    assert int(ts.iteration) == 1 and np.isfinite(float(m["loss"]))
    assert np.isfinite(float(m["lin_err_rms"]))


@pytest.mark.integration
def test_split_rollout_of_a_crazyflow_env_is_each_device_running_its_own_worlds():
    """A real env: its shared state leaves (level, simulator settings) stay the same on both
    devices, and each device's worlds are the smaller env's rollout. Pursuit-evasion: its
    four agents share one policy. The toy test above covers MPC actors and the update; the
    landing env trains split over two devices in ``tests/cli/test_cli_train.py``."""
    env_name = "pursuit_evasion"
    from marlmpc.mappo.config import TrainConfig, override

    cfg = override(TrainConfig(), {
        "env": env_name,
        "ppo": {"n_worlds": 4, "rollout_length": 8, "minibatches": 2, "epochs": 1},
        "actor": {"kind": "mlp", "hidden": [16, 16]}, "critic": {"hidden": [16, 16]},
    })  # fmt: skip
    algo = MAPPO(make(env_name, n_worlds=4), cfg, devices=jax.devices()[:2])
    _check_devices_run_their_own_worlds(algo)


def test_split_needs_worlds_divisible_by_the_devices_and_enough_devices():
    env = ToyEnv(n_worlds=9)
    with pytest.raises(ValueError, match="does not split over 2 devices"):
        MAPPO(env, toy_config("mlp", ppo={"n_worlds": 9}), devices=jax.devices()[:2])
    with pytest.raises(ValueError, match="asked for 99 devices"):
        choose_devices(99, 8)
    with pytest.raises(ValueError, match="9 worlds do not split over 2 devices"):
        choose_devices(2, 9)
    assert choose_devices(1, 9) == jax.devices()[:1]
    # auto: the most devices that divide the worlds, one device on a single pinned core.
    assert choose_devices("auto", 8) == jax.devices()[:2]
    assert choose_devices("auto", 9) == jax.devices()[:1]
    assert choose_devices("auto", 8, one_core=True) == jax.devices()[:1]
