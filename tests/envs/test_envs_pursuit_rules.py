"""Pursuit-evasion death rules, outcomes and Table 1 rewards on crafted states.

Published scaling (team reward, n_pairs = 2): a captured evader -2.5, an evader on the
ground or outside the geofence -2.5, an evader pair collision -2.5, a pursuer pair
collision +15 plus half its closing speed; proximity every step; penalties on physical
commands (rad, N).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from marlmpc.envs.pursuit_evasion.config import PursuitEvasionConfig, paper_levels
from marlmpc.envs.pursuit_evasion.rules import apply_death_rules, outcome, reward_terms

CFG = PursuitEvasionConfig(n_worlds=1)
SAFE = np.array([[1.0, -0.5, 1.0], [1.0, 0.5, 1.0], [-1.0, -0.5, 1.0], [-1.0, 1.5, 1.0]])
ALL = jnp.ones((1, 4), bool)
D_PE, D_EE = 0.2, 0.3
HOVER_N = 0.0406 * 9.81
EVENTS = ("capture", "evader_collision", "pursuer_collision", "closing_velocity", "boundary")


def rules(pos, alive=ALL):
    return apply_death_rules(CFG, jnp.asarray(pos)[None], alive, D_PE, D_EE)


def flags(d):
    return {k: np.asarray(getattr(d, k))[0].tolist() for k in d.__dataclass_fields__}


def terms_of(pos, vel=None, alive=ALL, rpy=None, cmd=None, prev=None):
    """Reward terms (floats) of one world; commands default to hover (no penalties)."""
    pos = jnp.asarray(pos, jnp.float32)[None]
    vel = jnp.zeros((1, 4, 3)) if vel is None else jnp.asarray(vel, jnp.float32)[None]
    hover = jnp.asarray([[[0.0, 0.0, 0.0, HOVER_N]] * 2])
    cmd = hover if cmd is None else jnp.asarray(cmd, jnp.float32)[None]
    prev = hover if prev is None else jnp.asarray(prev, jnp.float32)[None]
    rpy = jnp.zeros((1, 2, 3)) if rpy is None else jnp.asarray(rpy, jnp.float32)[None]
    d = apply_death_rules(CFG, pos, alive, D_PE, D_EE)
    t = reward_terms(CFG, d, alive, pos, vel, rpy, cmd, prev)
    return {k: float(v[0]) for k, v in t.items()}


def test_published_settings():
    assert (CFG.geofence_low, CFG.geofence_high) == ((-5.0, -5.0, 0.5), (5.0, 5.0, 2.0))
    low, high = CFG.evader_action_box()
    np.testing.assert_allclose(low, [-0.2, -0.2, -0.1, 0.5 * HOVER_N], rtol=1e-6)
    np.testing.assert_allclose(high, [0.2, 0.2, 0.1, 1.5 * HOVER_N], rtol=1e-6)
    assert high[3] == pytest.approx(0.5974, abs=1e-4) and low[3] == pytest.approx(0.1991, abs=1e-4)


def test_nobody_dies_in_the_safe_layout():
    d = rules(SAFE)
    assert np.asarray(d.alive).all()
    causes = ("captured", "ground", "geofence", "evader_collision", "pursuer_collision")
    assert not any(np.asarray(getattr(d, k)).any() for k in causes)
    t = terms_of(SAFE)
    assert all(t[k] == 0.0 for k in EVENTS)


def test_capture_kills_evader_and_capturing_pursuer_only_within_d_pe():
    pos = SAFE.copy()
    pos[3] = pos[0] + [0.0, 0.0, 0.19]  # pursuer 1 within 0.2 m of evader 0
    f = flags(rules(pos))
    assert f["captured"] == [True, False] and f["capturing"] == [False, True]
    assert f["alive"] == [False, True, True, False]
    assert terms_of(pos)["capture"] == pytest.approx(-2.5)
    pos[3] = pos[0] + [0.0, 0.0, 0.21]
    assert flags(rules(pos))["alive"] == [True] * 4
    assert terms_of(pos)["capture"] == 0.0


def test_one_pursuer_near_both_evaders_captures_both():
    pos = SAFE.copy()
    pos[1] = pos[0] + [0.0, 0.35, 0.0]  # evaders 0.35 m apart: no evader collision
    pos[2] = pos[0] + [0.0, 0.175, 0.0]  # pursuer 0 halfway, 0.175 m from each
    f = flags(rules(pos))
    assert f["captured"] == [True, True] and f["capturing"] == [True, False]
    assert f["alive"] == [False, False, False, True]
    assert terms_of(pos)["capture"] == pytest.approx(-5.0)


def test_dead_pursuer_cannot_capture():
    pos = SAFE.copy()
    pos[3] = pos[0] + [0.05, 0.0, 0.0]
    alive = jnp.array([[True, True, True, False]])
    f = flags(rules(pos, alive))
    assert f["captured"] == [False, False] and f["alive"] == [True, True, True, False]


@pytest.mark.parametrize(
    "evader, offset, cause",
    [
        (0, (0.0, 0.0, -0.51), "ground"),  # z = 0.49 < 0.5
        (1, (0.0, 0.0, 1.01), "geofence"),  # z = 2.01 > 2.0
        (1, (0.0, 4.51, 0.0), "geofence"),  # y = 5.01
        (0, (-6.01, 0.0, 0.0), "geofence"),  # x = -5.01
    ],
)
def test_ground_and_geofence_kill_and_cost_2_5(evader, offset, cause):
    pos = SAFE.copy()
    pos[evader] += offset
    f = flags(rules(pos))
    assert f[cause][evader] and not f[cause][1 - evader]
    assert f["alive"][evader] is False and f["alive"].count(False) == 1
    assert terms_of(pos)["boundary"] == pytest.approx(-2.5)
    pos[evader] -= 0.02 * np.sign(offset)  # just inside: z 0.51, 1.99, y 4.99, x -4.99
    assert flags(rules(pos))["alive"] == [True] * 4


def test_both_evaders_out_cost_2_5_each():
    pos = SAFE.copy()
    pos[0, 2] = 0.3
    pos[1, 0] = 5.5
    assert terms_of(pos)["boundary"] == pytest.approx(-5.0)


def test_evader_pair_collision_costs_2_5_per_pair():
    pos = SAFE.copy()
    pos[1] = pos[0] + [0.29, 0.0, 0.0]
    f = flags(rules(pos))
    assert f["evader_collision"] == [True, True] and f["alive"] == [False, False, True, True]
    assert terms_of(pos)["evader_collision"] == pytest.approx(-2.5)
    pos[1] = pos[0] + [0.31, 0.0, 0.0]
    assert flags(rules(pos))["alive"] == [True] * 4
    assert terms_of(pos)["evader_collision"] == 0.0


def test_pursuer_pair_collision_pays_15_plus_half_the_closing_speed():
    pos = SAFE.copy()
    pos[3] = pos[2] + [0.0, 0.15, 0.0]  # d_pp = 0.15 < 0.2
    vel = np.zeros((4, 3))
    vel[2] = [0.0, 0.8, 0.0]
    vel[3] = [0.1, -0.7, 0.0]  # closing at 1.5 m/s along the line between them
    f = flags(rules(pos))
    assert f["pursuer_collision"] == [True, True] and f["alive"] == [True, True, False, False]
    t = terms_of(pos, vel)
    assert t["pursuer_collision"] == pytest.approx(15.0)
    assert t["closing_velocity"] == pytest.approx(1.5 / 2, rel=1e-5)
    # Moving apart: no closing bonus; the collision is still paid.
    t = terms_of(pos, -vel)
    assert t["pursuer_collision"] == pytest.approx(15.0) and t["closing_velocity"] == 0.0
    pos[3] = pos[2] + [0.0, 0.21, 0.0]
    assert flags(rules(pos))["alive"] == [True] * 4
    assert terms_of(pos, vel)["pursuer_collision"] == 0.0
    assert terms_of(pos, vel)["closing_velocity"] == 0.0


def test_simultaneous_causes_are_all_counted():
    # Evader 0 is captured by pursuer 0 below the floor; pursuer 0 also hits pursuer 1.
    pos = SAFE.copy()
    pos[0, 2] = 0.45
    pos[2] = pos[0] + [0.1, 0.0, 0.0]
    pos[3] = pos[2] + [0.0, 0.0, 0.15]
    f = flags(rules(pos))
    assert f["captured"][0] and f["ground"][0]
    assert f["capturing"][0] and f["pursuer_collision"] == [True, True]
    assert f["alive"] == [False, True, False, False]
    t = terms_of(pos)
    assert t["capture"] == pytest.approx(-2.5) and t["boundary"] == pytest.approx(-2.5)
    assert t["pursuer_collision"] == pytest.approx(15.0)
    # An evader pair that collides outside the geofence pays both.
    pos = SAFE.copy()
    pos[0] = [0.0, 5.2, 1.0]
    pos[1] = [0.0, 5.3, 1.0]
    f = flags(rules(pos))
    assert f["evader_collision"] == [True, True] and f["geofence"] == [True, True]
    t = terms_of(pos)
    assert t["evader_collision"] == pytest.approx(-2.5) and t["boundary"] == pytest.approx(-5.0)


def test_dead_drones_take_part_in_no_rule():
    pos = SAFE.copy()
    pos[0, 2] = 0.1  # dead evader 0 on the ground
    pos[3] = pos[2] + [0.0, 0.1, 0.0]  # dead pursuer 1 next to pursuer 0
    alive = jnp.array([[False, True, True, False]])
    f = flags(rules(pos, alive))
    assert not f["ground"][0] and f["pursuer_collision"] == [False, False]
    assert f["alive"] == [False, True, True, False]
    t = terms_of(pos, alive=alive)
    assert all(t[k] == 0.0 for k in EVENTS)


def test_proximity_is_paid_every_step_even_with_both_pursuers_dead():
    pos = SAFE.copy()
    pos[3] = pos[2] + [0.0, 1.0, 0.0]
    for alive in ([True] * 4, [True, True, False, False], [False, True, False, True]):
        t = terms_of(pos, alive=jnp.asarray([alive]))
        assert t["proximity"] == pytest.approx(0.3 * np.exp(-2.5 * 1.0) / 2, rel=1e-6), alive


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


def test_penalties_on_physical_commands_against_hand_computation():
    pos = SAFE.copy()
    vel = np.zeros((4, 3))
    vel[0] = [0.3, 0.0, -0.4]
    vel[1] = [0.0, 1.0, 0.0]
    alive = jnp.array([[True, False, True, True]])  # evader 1 is already dead: no penalties
    rpy = [[0.1, -0.2, 0.2], [0.5, 0.5, 0.5]]
    cmd = [[0.1, 0.2, 0.0, 0.5], [0.2, 0.2, 0.1, 0.1]]  # rad, rad, rad, N
    prev = [[0.0, 0.0, 0.05, 0.45], [0.0, 0.0, 0.0, 0.4]]
    t = terms_of(pos, vel, alive, rpy, cmd, prev)
    d_pp = 2.0  # pursuers at y -0.5 and 1.5
    expected = {
        "capture": 0.0,
        "evader_collision": 0.0,
        "pursuer_collision": 0.0,
        "closing_velocity": 0.0,
        "boundary": 0.0,
        "proximity": 0.3 * np.exp(-2.5 * d_pp) / 2,
        "attitude": -0.01 * np.linalg.norm([0.1, -0.2, 0.2]) / 2,
        "velocity": -0.03 * (0.09 + 0.16) / 2,
        "hover_thrust": -0.5 * (0.5 - HOVER_N) ** 2 / 2,
        "thrust_smoothness": -5.0 * 0.05**2 / 2,
        "control_smoothness": -1.0 * (0.01 + 0.04 + 0.0025) / 2,
    }
    assert set(t) == set(expected)
    for name, value in expected.items():
        assert t[name] == pytest.approx(value, rel=1e-5, abs=1e-8), name
    # Both evaders alive: evader 1's penalties are added.
    t2 = terms_of(pos, vel, ALL, rpy, cmd, prev)
    extra = -0.5 * (0.1 - HOVER_N) ** 2 / 2
    assert t2["hover_thrust"] == pytest.approx(expected["hover_thrust"] + extra, rel=1e-5)
    extra = -1.0 * (0.04 + 0.04 + 0.01) / 2
    assert t2["control_smoothness"] == pytest.approx(expected["control_smoothness"] + extra)


def test_table2_levels():
    lv = jax.tree.map(np.asarray, paper_levels())
    assert lv.pursuer_collision.shape == (10,)
    np.testing.assert_allclose(lv.pursuer_collision[[0, 6, 9]], [0.5, 0.35, 0.2], rtol=1e-6)
    np.testing.assert_allclose(lv.sigma_mass[[2, 3, 4]], [0.0, 1e-3, 2e-3], rtol=1e-6)
    np.testing.assert_allclose(lv.sigma_torque[[4, 5]], [0.0, 50e-6], rtol=1e-6)
    np.testing.assert_allclose(lv.evader_spawn, [0.0] * 9 + [0.1], rtol=1e-6)
