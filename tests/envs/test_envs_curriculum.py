"""Curriculum level tables, the block rule (advance only at a block's end), randomization."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from marlmpc.envs import curriculum as cur
from marlmpc.envs.randomization import draw_physics

update = jax.jit(cur.update_level, static_argnums=(1, 2, 3, 4))


def test_level_params_picks_rows_under_jit():
    table = {"a": jnp.arange(10.0), "b": jnp.arange(20.0).reshape(10, 2)}
    row = jax.jit(cur.level_params)(table, jnp.asarray(3))
    assert float(row["a"]) == 2.0 and row["b"].tolist() == [4.0, 5.0]
    assert float(cur.level_params(table, 99)["a"]) == 9.0
    assert cur.table_size(table) == 10
    with pytest.raises(ValueError, match="different numbers of levels"):
        cur.table_size({"a": jnp.zeros(3), "b": jnp.zeros(4)})


def test_record_counts_world_steps_and_only_finished_episodes():
    s = cur.init_curriculum(level=1)
    assert (int(s.episodes), int(s.successes), int(s.steps)) == (0, 0, 0)
    assert float(s.last_rate) == -1.0
    s = cur.record_episodes(s, jnp.array([True, False, True]), jnp.array([True, True, False]))
    # A success flag of a world whose episode did not end is not counted.
    assert (int(s.episodes), int(s.successes), int(s.steps)) == (2, 1, 3)
    assert float(cur.success_rate(s)) == pytest.approx(0.5)
    s = cur.record_episodes(s, jnp.zeros(3, bool), jnp.ones(3, bool))
    assert (int(s.episodes), int(s.successes), int(s.steps)) == (2, 1, 6)
    assert float(cur.success_rate(cur.init_curriculum())) == 0.0  # no episode yet


def test_level_changes_only_at_the_end_of_a_block_then_counters_reset():
    block = 40
    s = cur.init_curriculum(level=2)
    # 36 world-steps, every episode a success: far above the threshold, but mid-block.
    for _ in range(9):
        s = cur.record_episodes(s, jnp.ones(4, bool), jnp.ones(4, bool))
        s, change = update(s, 10, 0.7, block, None)
        assert int(change) == 0 and int(s.level) == 2
    assert (int(s.episodes), int(s.steps), float(s.last_rate)) == (36, 36, -1.0)
    # The 10th call completes the block (40 >= 40): 37 / 40 = 0.925 >= 0.7 advances.
    s = cur.record_episodes(s, jnp.ones(4, bool), jnp.array([True, False, False, False]))
    s, change = update(s, 10, 0.7, block, None)
    assert int(change) == 1 and int(s.level) == 3
    assert (int(s.episodes), int(s.successes), int(s.steps)) == (0, 0, 0)
    assert float(s.last_rate) == pytest.approx(37 / 40)
    # Next block: exactly the threshold advances (0.5 >= 0.5), judged on this block alone.
    s = cur.record_episodes(s, jnp.ones(block, bool), jnp.arange(block) % 2 == 0)
    s, change = update(s, 10, 0.5, block, None)
    assert int(change) == 1 and int(s.level) == 4 and float(s.last_rate) == 0.5


def test_a_block_ends_even_without_episodes_and_a_low_rate_never_regresses_by_default():
    block = 8
    s = cur.init_curriculum(level=5)
    s = cur.record_episodes(s, jnp.zeros(block, bool), jnp.zeros(block, bool))
    s, change = update(s, 10, 0.7, block, None)
    assert int(change) == 0 and int(s.level) == 5 and int(s.steps) == 0
    assert float(s.last_rate) == 0.0
    # 0 successes in a full block: no regression without a regress threshold ...
    s = cur.record_episodes(s, jnp.ones(block, bool), jnp.zeros(block, bool))
    s, change = update(s, 10, 0.7, block, None)
    assert int(change) == 0 and int(s.level) == 5
    # ... one level down with one, at the block's end only.
    s = cur.record_episodes(s, jnp.ones(block - 1, bool), jnp.zeros(block - 1, bool))
    s, change = update(s, 10, 0.7, block, 0.3)
    assert int(change) == 0 and int(s.level) == 5 and int(s.steps) == block - 1
    s = cur.record_episodes(s, jnp.ones(1, bool), jnp.ones(1, bool))  # 1 / 8 <= 0.3
    s, change = update(s, 10, 0.7, block, 0.3)
    assert int(change) == -1 and int(s.level) == 4 and int(s.steps) == 0


def test_levels_stay_within_the_table():
    top = cur.record_episodes(cur.init_curriculum(10), jnp.ones(4, bool), jnp.ones(4, bool))
    s, change = update(top, 10, 0.7, 4, None)
    assert int(change) == 0 and int(s.level) == 10 and int(s.steps) == 0
    bottom = cur.record_episodes(cur.init_curriculum(1), jnp.ones(4, bool), jnp.zeros(4, bool))
    s, change = update(bottom, 10, 0.7, 4, 0.3)
    assert int(change) == 0 and int(s.level) == 1


def test_bad_curriculum_arguments():
    with pytest.raises(ValueError, match="1-based"):
        cur.init_curriculum(0)


def test_physics_draws_match_sigmas_and_zero_sigma_is_nominal():
    j0 = np.array([1.57e-5, 1.71e-5, 3.0e-5])
    key = jax.random.key(0)
    nominal = draw_physics(key, 500, 4, 0.0406, j0)
    np.testing.assert_allclose(nominal.mass, 0.0406, rtol=1e-6)
    np.testing.assert_allclose(nominal.inertia, np.broadcast_to(j0, (500, 4, 3)), rtol=1e-6)
    assert float(jnp.abs(nominal.force).max()) == 0.0
    d = draw_physics(key, 500, 4, 0.0406, j0, 2e-3, 1e-6, 5e-3, 50e-6)
    assert d.mass.shape == (500, 4) and d.torque.shape == (500, 4, 3)
    assert float(jnp.std(d.mass)) == pytest.approx(2e-3, rel=0.1)
    assert float(jnp.std(d.inertia[..., 0])) == pytest.approx(1e-6, rel=0.1)
    assert float(jnp.std(d.force)) == pytest.approx(5e-3, rel=0.1)
    assert float(jnp.std(d.torque)) == pytest.approx(50e-6, rel=0.1)
    assert float(jnp.abs(d.mass.mean() - 0.0406)) < 3e-4
