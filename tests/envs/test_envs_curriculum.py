"""Curriculum level tables, the success window and the advance/regress rule; randomization."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from marlmpc.envs import curriculum as cur
from marlmpc.envs.randomization import draw_physics


def test_level_params_picks_rows_under_jit():
    table = {"a": jnp.arange(10.0), "b": jnp.arange(20.0).reshape(10, 2)}
    row = jax.jit(cur.level_params)(table, jnp.asarray(3))
    assert float(row["a"]) == 2.0 and row["b"].tolist() == [4.0, 5.0]
    assert float(cur.level_params(table, 99)["a"]) == 9.0
    assert cur.table_size(table) == 10
    with pytest.raises(ValueError, match="different numbers of levels"):
        cur.table_size({"a": jnp.zeros(3), "b": jnp.zeros(4)})


def test_window_records_only_finished_episodes():
    s = cur.init_curriculum(level=1, window=4)
    done = jnp.array([True, False, True])
    s = cur.record_episodes(s, done, jnp.array([True, True, False]))
    assert int(s.count) == 2 and float(cur.success_rate(s)) == pytest.approx(0.5)
    # Five more finish at once: only the last four stay in the window.
    s = cur.record_episodes(s, jnp.ones(5, bool), jnp.array([False, True, True, True, True]))
    assert int(s.count) == 7 and float(cur.success_rate(s)) == pytest.approx(1.0)


def test_advance_only_on_a_full_window_at_threshold():
    update = jax.jit(cur.update_level, static_argnums=(1, 2, 3))
    s = cur.init_curriculum(level=2, window=10)
    s = cur.record_episodes(s, jnp.ones(9, bool), jnp.ones(9, bool))
    s, change = update(s, 10, 0.7, None)
    assert int(change) == 0 and int(s.level) == 2  # 9 of 10: window not full
    s = cur.record_episodes(s, jnp.ones(1, bool), jnp.zeros(1, bool))
    s, change = update(s, 10, 0.9, None)
    assert int(change) == 1 and int(s.level) == 3 and int(s.count) == 0  # 0.9 >= 0.9
    s = cur.record_episodes(s, jnp.ones(10, bool), jnp.array([True] * 6 + [False] * 4))
    s, change = update(s, 10, 0.7, None)
    assert int(change) == 0  # 0.6 < 0.7
    s, change = update(s, 10, 0.7, 0.6)
    assert int(change) == -1 and int(s.level) == 2  # regress at <= 0.6
    top = cur.record_episodes(cur.init_curriculum(10, 2), jnp.ones(2, bool), jnp.ones(2, bool))
    assert int(update(top, 10, 0.7, None)[0].level) == 10


def test_bad_curriculum_arguments():
    with pytest.raises(ValueError, match="window"):
        cur.init_curriculum(1, 0)
    with pytest.raises(ValueError, match="1-based"):
        cur.init_curriculum(0, 10)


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
