"""Pursuit-evasion death rules, outcomes and Table 1 rewards on crafted states."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from marlmpc.envs.pursuit_evasion.config import PursuitEvasionConfig, paper_levels
from marlmpc.envs.pursuit_evasion.rules import apply_death_rules, outcome, reward_terms

CFG = PursuitEvasionConfig(n_worlds=1)
SAFE = np.array([[1.0, -0.5, 1.0], [1.0, 0.5, 1.0], [-1.0, -0.5, 1.0], [-1.0, 0.5, 1.0]])
ALL = jnp.ones((1, 4), bool)
D_PE, D_EE = 0.2, 0.3


def rules(pos, alive=ALL):
    return apply_death_rules(CFG, jnp.asarray(pos)[None], alive, D_PE, D_EE)


def flags(d):
    return {k: np.asarray(getattr(d, k))[0].tolist() for k in d.__dataclass_fields__}


def test_nobody_dies_in_the_safe_layout():
    d = rules(SAFE)
    assert np.asarray(d.alive).all()
    assert not any(np.asarray(getattr(d, k)).any() for k in ("captured", "ground", "geofence"))


def test_capture_kills_evader_and_capturing_pursuer_only_within_d_pe():
    pos = SAFE.copy()
    pos[3] = pos[0] + [0.0, 0.0, 0.19]  # pursuer 1 within 0.2 m of evader 0
    f = flags(rules(pos))
    assert f["captured"] == [True, False] and f["capturing"] == [False, True]
    assert f["alive"] == [False, True, True, False]
    pos[3] = pos[0] + [0.0, 0.0, 0.21]
    assert flags(rules(pos))["alive"] == [True] * 4


def test_dead_pursuer_cannot_capture():
    pos = SAFE.copy()
    pos[3] = pos[0] + [0.05, 0.0, 0.0]
    alive = jnp.array([[True, True, True, False]])
    f = flags(rules(pos, alive))
    assert f["captured"] == [False, False] and f["alive"] == [True, True, True, False]


def test_ground_geofence_and_evader_collision():
    pos = SAFE.copy()
    pos[0, 2] = 0.07  # below the 0.0725 m collision sphere
    f = flags(rules(pos))
    assert f["ground"] == [True, False] and f["alive"] == [False, True, True, True]
    pos = SAFE.copy()
    pos[1, 1] = 3.01  # outside the +-3 m geofence
    f = flags(rules(pos))
    assert f["geofence"] == [False, True] and f["alive"] == [True, False, True, True]
    pos = SAFE.copy()
    pos[1] = pos[0] + [0.29, 0.0, 0.0]
    f = flags(rules(pos))
    assert f["evader_collision"] == [True, True] and f["alive"] == [False, False, True, True]
    pos[1] = pos[0] + [0.31, 0.0, 0.0]
    assert flags(rules(pos))["alive"] == [True] * 4


def test_pursuer_collision_uses_d_pp_equal_to_d_pe():
    pos = SAFE.copy()
    pos[3] = pos[2] + [0.0, 0.19, 0.0]
    f = flags(rules(pos))
    assert f["pursuer_collision"] == [True, True] and f["alive"] == [True, True, False, False]
    pos[3] = pos[2] + [0.0, 0.21, 0.0]
    assert flags(rules(pos))["alive"] == [True] * 4


def test_evader_causes_are_exclusive():
    pos = SAFE.copy()
    pos[0, 2] = 0.05
    pos[2] = pos[0] + [0.1, 0.0, 0.0]  # captured while touching the ground
    f = flags(rules(pos))
    assert f["captured"][0] and not f["ground"][0]


@pytest.mark.parametrize(
    "alive, evader_win, pursuer_win",
    [
        ([1, 1, 1, 1], False, False),
        ([1, 0, 0, 0], True, False),  # all pursuers dead, one evader alive
        ([0, 0, 1, 0], False, True),
        ([0, 0, 0, 0], False, True),  # everyone dead: pursuers win
        ([0, 1, 0, 1], False, False),
    ],
)
def test_outcomes(alive, evader_win, pursuer_win):
    e, p = outcome(jnp.asarray([alive], bool))
    assert bool(e[0]) == evader_win and bool(p[0]) == pursuer_win


def test_every_reward_term_against_hand_computation():
    pos = SAFE.copy()
    pos[3] = pos[2] + [0.0, 0.15, 0.0]  # pursuers collide (d_pp = 0.2)
    vel = np.zeros((4, 3))
    vel[0] = [0.3, 0.0, -0.4]
    vel[1] = [0.0, 1.0, 0.0]
    vel[2] = [0.0, 0.8, 0.0]
    vel[3] = [0.1, -0.7, 0.0]
    alive = jnp.array([[True, False, True, True]])  # evader 1 is already dead
    rpy = np.array([[[0.1, -0.2, 0.2], [0.5, 0.5, 0.5]]])
    action = np.array([[[0.1, 0.2, 0.0, 0.5], [1.0, 1.0, 1.0, 1.0]]])
    prev = np.array([[[0.0, 0.0, 0.3, 0.1], [0.0, 0.0, 0.0, 0.0]]])
    hover = 0.05
    d = apply_death_rules(CFG, jnp.asarray(pos)[None], alive, D_PE, D_EE)
    t = reward_terms(
        CFG, d, alive, jnp.asarray(pos)[None], jnp.asarray(vel)[None], rpy, action, prev, hover
    )
    t = {k: float(v[0]) for k, v in t.items()}
    # p0 - p1 = (0, -0.15, 0); v0 - v1 = (-0.1, 1.5, 0): closing speed 1.5 m/s, twice (i != j).
    expected = {
        "capture": 0.0,
        "evader_collision": 0.0,
        "pursuer_collision": 30.0 * 2 / 2,
        "closing_velocity": 1.0 * 2 * 1.5 / 2,
        "boundary": 0.0,
        "proximity": 0.3 * np.exp(-2.5 * 0.15) / 2,
        "attitude": -0.01 * np.linalg.norm([0.1, -0.2, 0.2]) / 2,
        "velocity": -0.03 * (0.09 + 0.16) / 2,
        "hover_thrust": -0.5 * (0.5 - 0.05) ** 2 / 2,
        "thrust_smoothness": -5.0 * 0.4**2 / 2,
        "control_smoothness": -1.0 * (0.01 + 0.04 + 0.09) / 2,
    }
    assert set(t) == set(expected)
    for name, value in expected.items():
        assert t[name] == pytest.approx(value, rel=1e-5, abs=1e-7), name


def test_event_terms_count_each_dying_evader():
    pos = SAFE.copy()
    pos[2] = pos[0] + [0.1, 0.0, 0.0]  # evader 0 captured
    pos[1, 2] = 3.5  # evader 1 leaves the geofence
    d = apply_death_rules(CFG, jnp.asarray(pos)[None], ALL, D_PE, D_EE)
    z = jnp.zeros((1, 2, 4))
    t = reward_terms(
        CFG, d, ALL, jnp.asarray(pos)[None], jnp.zeros((1, 4, 3)), jnp.zeros((1, 2, 3)), z, z, 0.0
    )
    assert float(t["capture"][0]) == pytest.approx(-5.0 / 2)
    assert float(t["boundary"][0]) == pytest.approx(-5.0 / 2)
    assert float(t["pursuer_collision"][0]) == 0.0 and float(t["closing_velocity"][0]) == 0.0
    pos = SAFE.copy()
    pos[1] = pos[0] + [0.0, 0.1, 0.0]
    d = apply_death_rules(CFG, jnp.asarray(pos)[None], ALL, D_PE, D_EE)
    t = reward_terms(
        CFG, d, ALL, jnp.asarray(pos)[None], jnp.zeros((1, 4, 3)), jnp.zeros((1, 2, 3)), z, z, 0.0
    )
    assert float(t["evader_collision"][0]) == pytest.approx(-5.0 * 2 / 2)


def test_table2_levels():
    lv = jax.tree.map(np.asarray, paper_levels())
    assert lv.pursuer_collision.shape == (10,)
    np.testing.assert_allclose(lv.pursuer_collision[[0, 6, 9]], [0.5, 0.35, 0.2], rtol=1e-6)
    np.testing.assert_allclose(lv.sigma_mass[[2, 3, 4]], [0.0, 1e-3, 2e-3], rtol=1e-6)
    np.testing.assert_allclose(lv.sigma_torque[[4, 5]], [0.0, 50e-6], rtol=1e-6)
    np.testing.assert_allclose(lv.evader_spawn, [0.0] * 9 + [0.1], rtol=1e-6)
