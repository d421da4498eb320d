"""Property test: 1,000 resets at every level respect the spawn distance check and geofence."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from marlmpc.envs import make
from marlmpc.envs.pursuit_evasion.config import paper_levels

N = 1000


@pytest.fixture(scope="module")
def env():
    return make("pursuit_evasion", n_worlds=N, level=1)


def test_every_spawn_passes_the_checks_at_every_level(env):
    cfg = env.cfg
    levels = jax.tree.map(np.asarray, paper_levels())
    spawn = jax.jit(env.spawn_positions)
    nominal = np.asarray(cfg.evader_spawn + cfg.pursuer_spawn)
    for level in range(1, 11):
        pos = np.asarray(spawn(jax.random.key(level), jnp.asarray(level)))
        k = level - 1
        d_ee = np.linalg.norm(pos[:, 0] - pos[:, 1], axis=-1)
        d_pp = np.linalg.norm(pos[:, 2] - pos[:, 3], axis=-1)
        d_pe = np.linalg.norm(pos[:, :2, None] - pos[:, None, 2:], axis=-1).min(axis=(1, 2))
        assert d_ee.min() >= levels.evader_collision[k] + cfg.spawn_margin - 1e-6, level
        assert d_pp.min() >= levels.pursuer_collision[k] + cfg.spawn_margin - 1e-6, level
        assert d_pe.min() >= levels.pursuer_collision[k] + cfg.spawn_margin - 1e-6, level
        assert (pos >= np.asarray(cfg.geofence_low)).all() and (pos <= cfg.geofence_high).all()
        assert pos[..., 2].min() > cfg.ground_radius
        # Spawns stay in their boxes; evaders are deterministic below level 10.
        offset = np.abs(pos - nominal)
        assert offset[:, 2:, :2].max() <= levels.pursuer_spawn_xy[k] + 1e-6
        assert offset[:, 2:, 2].max() <= levels.pursuer_spawn_z[k] + 1e-6
        assert offset[:, 2:, :2].max() > 0.9 * levels.pursuer_spawn_xy[k]  # boxes are used
        assert offset[:, :2].max() <= levels.evader_spawn[k] + 1e-6
        if level == 10:
            assert offset[:, :2].max() > 0.09
        # The distance check rejects candidates rather than collapsing everyone to nominal.
        at_nominal = np.all(np.abs(pos[:, 2:] - nominal[2:]) < 1e-7, axis=(1, 2))
        assert at_nominal.mean() < 0.01, level
