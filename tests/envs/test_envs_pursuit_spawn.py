"""Spawns, free wins and target assignment of pursuit-evasion.

The published runs never checked spawns: at level 1 the two pursuers start inside their
collision distance in about 44 % of episodes (free evader wins on the first step). The
``spawn_check`` option redraws until teammates start at least d + margin apart.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from marlmpc.envs import make
from marlmpc.envs.pursuit_evasion import env as pe
from marlmpc.envs.pursuit_evasion.config import paper_levels

N = 1000
N_STEP = 256
LEVELS = jax.tree.map(np.asarray, paper_levels())


@pytest.fixture(scope="module")
def checked():
    return make("pursuit_evasion", n_worlds=N, level=1, spawn_check=True)


@pytest.fixture(scope="module")
def published():
    return make("pursuit_evasion", n_worlds=N, level=1)


def distances(pos):
    d_ee = np.linalg.norm(pos[:, 0] - pos[:, 1], axis=-1)
    d_pp = np.linalg.norm(pos[:, 2] - pos[:, 3], axis=-1)
    d_pe = np.linalg.norm(pos[:, :2, None] - pos[:, None, 2:], axis=-1).min(axis=(1, 2))
    return d_ee, d_pp, d_pe


def test_published_spawn_points_and_boxes(published):
    cfg = published.cfg
    assert not cfg.spawn_check and cfg.random_targets
    assert cfg.evader_spawn == ((0.0, -0.5, 1.0), (0.0, 0.5, 1.0))
    assert cfg.pursuer_spawn == ((3.0, -0.25, 1.0), (3.0, 0.25, 1.0))
    spawn = jax.jit(published.spawn_positions)
    nominal = np.asarray(cfg.evader_spawn + cfg.pursuer_spawn)
    for level in (1, 4, 10):
        k = level - 1
        offset = np.abs(np.asarray(spawn(jax.random.key(level), jnp.asarray(level))) - nominal)
        assert offset[:, 2:, :2].max() <= LEVELS.pursuer_spawn_xy[k] + 1e-6
        assert offset[:, 2:, :2].max() > 0.95 * LEVELS.pursuer_spawn_xy[k]
        assert offset[:, 2:, 2].max() <= LEVELS.pursuer_spawn_z[k] + 1e-6
        assert offset[:, :2].max() <= LEVELS.evader_spawn[k] + 1e-6
    # Uniform: the pursuers' x offsets at level 1 have the std of U(-0.1, 0.1).
    pos = np.asarray(spawn(jax.random.key(0), jnp.asarray(1)))
    assert np.std(pos[:, 2:, 0]) == pytest.approx(0.1 / np.sqrt(3), rel=0.05)


def test_without_the_check_pursuers_often_start_inside_their_collision_distance(published):
    pos = np.asarray(jax.jit(published.spawn_positions)(jax.random.key(3), jnp.asarray(1)))
    _, d_pp, _ = distances(pos)
    # The authors' env: 43.6 % at level 1 (binomial std over 1000 draws: 1.6 %).
    assert np.mean(d_pp < LEVELS.pursuer_collision[0]) == pytest.approx(0.436, abs=0.05)


def test_every_checked_spawn_passes_at_every_level(checked):
    cfg = checked.cfg
    spawn = jax.jit(checked.spawn_positions)
    nominal = np.asarray(cfg.evader_spawn + cfg.pursuer_spawn)
    for level in range(1, 11):
        pos = np.asarray(spawn(jax.random.key(level), jnp.asarray(level)))
        k = level - 1
        d_ee, d_pp, d_pe = distances(pos)
        assert d_ee.min() >= LEVELS.evader_collision[k] + cfg.spawn_margin - 1e-6, level
        assert d_pp.min() >= LEVELS.pursuer_collision[k] + cfg.spawn_margin - 1e-6, level
        assert d_pe.min() >= LEVELS.pursuer_collision[k] + cfg.spawn_margin - 1e-6, level
        assert (pos >= np.asarray(cfg.geofence_low)).all() and (pos <= cfg.geofence_high).all()
        assert pos[..., 2].min() >= cfg.geofence_low[2] + cfg.spawn_margin - 1e-6
        offset = np.abs(pos - nominal)
        assert offset[:, 2:, :2].max() <= LEVELS.pursuer_spawn_xy[k] + 1e-6
        assert offset[:, 2:, 2].max() <= LEVELS.pursuer_spawn_z[k] + 1e-6
        assert offset[:, :2].max() <= LEVELS.evader_spawn[k] + 1e-6
        # Rejection, not collapse onto the nominal spawn (which fails at level 1).
        at_nominal = np.all(np.abs(pos[:, 2:] - nominal[2:]) < 1e-7, axis=(1, 2))
        assert not at_nominal.any(), level


def test_the_check_rejects_spawn_boxes_that_can_never_pass():
    with pytest.raises(ValueError, match="spawn check at level 1"):
        make("pursuit_evasion", spawn_check=True, evader_spawn=((1.0, 0.0, 1.0), (1.0, 0.1, 1.0)))
    # Without the check the same spawns are accepted (as the published runs would).
    make("pursuit_evasion", n_worlds=1, evader_spawn=((1.0, 0.0, 1.0), (1.0, 0.1, 1.0)))


def first_step(env_kwargs, key):
    env = make("pursuit_evasion", n_worlds=N_STEP, level=1, **env_kwargs)

    @jax.jit
    def run(key):
        k_reset, k_step = jax.random.split(key)
        _, state = env.reset(k_reset)
        zero = {a: jnp.zeros((N_STEP, 4)) for a in env.agents}
        return state, env.step(k_step, state, zero)[4]

    state, info = run(key)
    return np.asarray(state.sim.states.pos), jax.tree.map(np.asarray, info)


def test_free_wins_occur_without_the_check_and_never_with_it():
    pos, info = first_step({}, jax.random.key(0))
    _, d_pp, _ = distances(pos)
    free = info["free_win"]
    assert 0.3 < free.mean() < 0.6, free.mean()
    assert np.all(info["evader_win"][free] & info["episode_done"][free])
    assert np.all(info["reward_terms"]["pursuer_collision"][free] == pytest.approx(15.0))
    # A free win is a pursuer pair that spawned inside d_pp (a step moves them millimetres).
    np.testing.assert_array_equal(free, d_pp < LEVELS.pursuer_collision[0])
    _, info = first_step({"spawn_check": True}, jax.random.key(0))
    assert not info["free_win"].any() and not info["episode_done"].any()


def test_pursuer_targets_are_a_random_permutation_per_episode(published):
    _, state = jax.jit(published.reset)(jax.random.key(4))
    target = np.asarray(state.target)
    assert set(map(tuple, target)) == {(0, 1), (1, 0)}  # both assignments, nothing else
    assert np.mean(target[:, 0] == 1) == pytest.approx(0.5, abs=0.06)
    obs = published.observations(state)
    t = np.asarray(obs["evader_0"][:, pe.OBS_LAYOUT["targets"]]).reshape(N, 2, 2)
    np.testing.assert_array_equal(t.argmax(-1), target)
    fixed = make("pursuit_evasion", n_worlds=8, random_targets=False)
    _, state = jax.jit(fixed.reset)(jax.random.key(4))
    np.testing.assert_array_equal(state.target, np.tile([0, 1], (8, 1)))
