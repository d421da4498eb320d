"""Landing events, Table 3 reward terms and observation slices on crafted frames."""

import jax.numpy as jnp
import numpy as np
import pytest
from rotations import rot_rpy

from marlmpc.envs.landing.config import LEVELS, LandingConfig
from marlmpc.envs.landing.events import CRASH_CAUSES, landing_events
from marlmpc.envs.landing.observations import (
    LandingFrame,
    drone_observation,
    global_state,
    rover_observation,
)
from marlmpc.envs.landing.outcomes import primary_cause
from marlmpc.envs.landing.rewards import ALL_TERMS, agent_rewards, reward_terms

CFG = LandingConfig(n_worlds=1)
H = CFG.pad_height


def frame(
    pos=(0.0, 0.0, 1.0),
    vel=(0.0, 0.0, 0.0),
    rpy=(0.0, 0.0, 0.0),
    rates=(0.0, 0.0, 0.0),
    rover_pos=(0.0, 0.0),
    heading=0.0,
    rover_vel=(0.0, 0.0, 0.0),
) -> LandingFrame:
    def arr(x):
        return jnp.asarray(np.asarray(x, np.float32)[None])

    return LandingFrame(
        drone_pos=arr(pos),
        drone_vel=arr(vel),
        drone_rot=arr(rot_rpy(*rpy)),
        drone_rpy=arr(rpy),
        drone_rates=arr(rates),
        rover_pos=arr(rover_pos),
        rover_heading=arr(heading),
        rover_body_vel=arr(rover_vel),
        pad_height=jnp.asarray(H, jnp.float32),
    )


def events_of(f, at_edge=False, level=1):
    k = level - 1
    return landing_events(
        f,
        jnp.asarray([at_edge]),
        CFG,
        LEVELS.landing_zone_radius[k],
        LEVELS.landing_max_descent_speed[k],
    )


def terms_of(f, prev_dxy, prev_dz, ev, dcmd=None, dprev=None, rcmd=None, rprev=None, level=1):
    dcmd = np.zeros(4) if dcmd is None else dcmd
    dprev = np.zeros(4) if dprev is None else dprev
    rcmd = np.zeros(3) if rcmd is None else rcmd
    rprev = np.zeros(3) if rprev is None else rprev

    def arr(x):
        return jnp.asarray(np.asarray(x, np.float32)[None])

    zone = LEVELS.landing_zone_radius[level - 1]
    return reward_terms(
        f, arr(prev_dxy), arr(prev_dz), ev, arr(dcmd), arr(dprev), arr(rcmd), arr(rprev), CFG, zone
    )


def flags(ev):
    return {k: bool(getattr(ev, k)[0]) for k in ("pad_contact", "landed", "crashed")} | {
        "oob": bool(ev.out_of_bounds[0])
    }


def test_published_geometry_and_thresholds():
    assert (CFG.pad_height, CFG.pad_radius, CFG.contact_height) == (0.216, 0.127, 0.03)
    assert CFG.crash_height == pytest.approx(0.1065) and CFG.arena_half_size == 7.5
    assert (CFG.landing_max_rel_xy_speed, CFG.landing_max_tilt) == (0.1, 0.05)
    np.testing.assert_allclose(LEVELS.landing_zone_radius, [0.10, 0.09, 0.08, 0.07, 0.06, 0.05])
    np.testing.assert_allclose(LEVELS.landing_max_descent_speed, [0.08] * 4 + [0.05] * 2)


def test_soft_landing_at_pad_centre_pays_bonus_with_precision():
    rover = (1.0, -2.0)
    f = frame(pos=(1.0, -2.0, H + 0.02), vel=(0.0, 0.0, -0.05), rover_pos=rover)
    ev = events_of(f)
    assert flags(ev) == {"pad_contact": True, "landed": True, "crashed": False, "oob": False}
    terms = terms_of(f, 0.0, 0.03, ev)
    assert float(terms["landing_bonus"][0]) == pytest.approx(100.0 - 2.0 * 0.05 + 10.0, rel=1e-5)
    assert float(terms["crash"][0]) == 0.0
    drone, rover_r = agent_rewards(terms)
    assert float(drone[0]) > 100.0 and float(rover_r[0]) > 100.0


def test_landing_on_a_moving_rover_uses_relative_velocity_and_the_level_zone():
    # Rover heading +90 deg driving 0.5 m/s forward: world velocity (0, 0.5).
    f = frame(
        pos=(0.03, 0.0, H + 0.02),
        vel=(0.05, 0.45, -0.04),
        heading=np.pi / 2,
        rover_vel=(0.5, 0.0, 0.0),
    )
    v_rel = np.linalg.norm([0.05, -0.05, -0.04])
    for level, zone in ((1, 0.10), (4, 0.07)):
        ev = events_of(f, level=level)
        assert bool(ev.landed[0]), level
        want = 100.0 - 2.0 * v_rel + 10.0 * (1.0 - 0.03 / zone)
        got = float(terms_of(f, 0.0, 0.0, ev, level=level)["landing_bonus"][0])
        assert got == pytest.approx(want, rel=1e-5), level


GOOD = dict(pos=(0.0, 0.0, H + 0.02), vel=(0.0, 0.0, -0.03))


def touchdown(level, **change):
    """Events of a touchdown at ``level`` that meets every criterion except ``change``."""
    kwargs = dict(GOOD) | change
    return flags(events_of(frame(**kwargs), level=level))


@pytest.mark.parametrize("level", range(1, 7))
def test_success_criteria_thresholds_at_every_level(level):
    zone = float(LEVELS.landing_zone_radius[level - 1])
    sink = float(LEVELS.landing_max_descent_speed[level - 1])
    z = H + 0.02
    landed = {"pad_contact": True, "landed": True, "crashed": False, "oob": False}
    crashed = {"pad_contact": True, "landed": False, "crashed": True, "oob": False}
    assert touchdown(level) == landed
    # Landing zone radius of the level (inside the 0.127 m pad either way).
    assert touchdown(level, pos=(zone - 0.004, 0.0, z)) == landed
    assert touchdown(level, pos=(0.0, zone + 0.004, z)) == crashed
    # Sink rate below the level's tolerance, and not rising.
    assert touchdown(level, vel=(0.0, 0.0, -(sink - 0.004))) == landed
    assert touchdown(level, vel=(0.0, 0.0, -(sink + 0.004))) == crashed
    assert touchdown(level, vel=(0.0, 0.0, 0.0)) == landed
    assert touchdown(level, vel=(0.0, 0.0, 0.01)) == crashed
    # Horizontal speed relative to the pad below 0.1 m/s.
    assert touchdown(level, vel=(0.06, 0.07, -0.03)) == landed  # 0.092
    assert touchdown(level, vel=(0.08, 0.07, -0.03)) == crashed  # 0.106
    # |roll| and |pitch| below 0.05 rad; yaw is free.
    assert touchdown(level, rpy=(0.045, -0.045, 1.0)) == landed
    assert touchdown(level, rpy=(0.055, 0.0, 0.0)) == crashed
    assert touchdown(level, rpy=(0.0, -0.055, 0.0)) == crashed


def test_pad_contact_height_and_the_crash_height():
    # 3 cm above the pad surface is contact; higher is flight.
    assert touchdown(1, pos=(0.0, 0.0, H + 0.029), vel=(0.5, 0.0, 0.0))["crashed"]
    assert touchdown(1, pos=(0.0, 0.0, H + 0.031), vel=(0.5, 0.0, 0.0)) == {
        "pad_contact": False,
        "landed": False,
        "crashed": False,
        "oob": False,
    }
    # Under the pad surface (inside the rover) is a crash, however gentle.
    assert touchdown(1, pos=(0.0, 0.0, H - 0.01))["crashed"]
    # Beside the rover: below 0.1065 m anywhere is a crash, above it nothing happens.
    assert touchdown(1, pos=(1.0, 0.0, 0.10))["crashed"]
    assert not any(touchdown(1, pos=(1.0, 0.0, 0.11)).values())


@pytest.mark.parametrize(
    "why, kwargs, causes",
    [
        (
            "fast touchdown",
            dict(pos=(0.0, 0.0, H + 0.02), vel=(0.0, 0.0, -1.0)),
            {"fast_descent"},
        ),
        (
            "outside the zone",
            dict(pos=(0.11, 0.0, H + 0.02), vel=(0.0, 0.0, -0.03)),
            {"outside_zone"},
        ),
        ("sliding", dict(pos=(0.0, 0.0, H + 0.02), vel=(0.5, 0.0, -0.03)), {"sliding"}),
        (
            "tilted",
            dict(pos=(0.0, 0.0, H + 0.02), vel=(0.0, 0.0, -0.03), rpy=(0.4, 0.0, 0.0)),
            {"tilted"},
        ),
        ("rising", dict(pos=(0.0, 0.0, H + 0.02), vel=(0.0, 0.0, 0.1)), {"rising"}),
        ("under the pad", dict(pos=(0.0, 0.0, 0.5 * H), vel=(0.0, 0.0, 0.0)), {"under_pad"}),
        (
            "ground beside the rover",
            dict(pos=(1.0, 0.0, 0.05), vel=(0.0, 0.0, -0.2)),
            {"ground"},
        ),
        (
            "fast, sliding and off the zone at once",
            dict(pos=(0.11, 0.0, H + 0.02), vel=(0.5, 0.0, -1.0)),
            {"outside_zone", "fast_descent", "sliding"},
        ),
    ],
)
def test_bad_touchdowns_are_crashes_with_their_causes(why, kwargs, causes):
    f = frame(**kwargs)
    ev = events_of(f)
    assert bool(ev.crashed[0]) and not bool(ev.landed[0]), why
    mask = int(ev.crash_causes[0])
    assert {c for i, c in enumerate(CRASH_CAUSES) if mask >> i & 1} == causes, why
    assert primary_cause(mask) == min(causes, key=CRASH_CAUSES.index)
    terms = terms_of(f, 0.0, 0.0, ev)
    assert float(terms["crash"][0]) == -50.0
    assert float(terms["landing_bonus"][0]) == 0.0


def test_only_crashes_have_causes():
    soft = frame(pos=(0.0, 0.0, H + 0.01), vel=(0.0, 0.0, -0.05))
    flying_tilted = frame(pos=(0.0, 0.0, 1.0), vel=(0.0, 0.0, 1.0), rpy=(0.5, 0.0, 0.0))
    for f in (soft, flying_tilted):
        assert int(events_of(f).crash_causes[0]) == 0
    assert bool(events_of(soft).landed[0])
    assert primary_cause(0) is None


def test_drone_beside_the_pad_at_pad_height_is_not_a_landing():
    f = frame(pos=(CFG.pad_radius + 0.05, 0.0, H), vel=(0.0, 0.0, -0.1))
    ev = events_of(f)
    assert flags(ev) == {"pad_contact": False, "landed": False, "crashed": False, "oob": False}


def test_leaving_the_arena_is_out_of_bounds():
    for pos in [(CFG.arena_half_size + 0.1, 0.0, 1.0), (0.0, -7.6, 1.0), (0.0, 0.0, 3.2)]:
        f = frame(pos=pos, rover_pos=(0.0, 0.0))
        ev = events_of(f)
        assert flags(ev)["oob"] and not flags(ev)["crashed"], pos
        assert float(terms_of(f, 0.0, 0.0, ev)["boundary"][0]) == -50.0
    assert not flags(events_of(frame(pos=(7.4, -7.4, 1.0))))["oob"]


def test_every_reward_term_matches_a_hand_computation():
    # d_xy = r_corr exactly, so the corridor gate is sigmoid(0) = 0.5.
    f = frame(
        pos=(0.3, 0.0, 0.8),
        vel=(0.4, -0.3, -0.5),
        rpy=(0.1, -0.2, 0.3),
        rover_vel=(-0.4, 0.2, 1.0),
    )
    ev = events_of(f, at_edge=True)
    terms = terms_of(
        f,
        prev_dxy=0.35,
        prev_dz=0.7,
        ev=ev,
        # Smoothness acts on physical commands: drone [roll, pitch, yaw (rad), thrust (N)],
        # rover [vx, vy (m/s), omega (rad/s)].
        dcmd=[0.1, 0.0, -0.2, 0.45],
        dprev=[0.0, 0.0, 0.0, 0.40],
        rcmd=[0.2, -0.1, 0.4],
        rprev=[0.0, 0.0, 0.0],
    )
    g = 0.5
    d_z = 0.8 - H
    speed = np.sqrt(0.16 + 0.09 + 0.25)
    want = {
        "xy_progress": 10.0 * (0.35 - 0.3),
        "z_progress": 10.0 * g * (0.7 - d_z),
        "landing_bonus": 0.0,
        "crash": 0.0,
        "boundary": 0.0,
        "descent_speed": -2.0 * g * (0.5 - 0.3) ** 2,
        "altitude_hold": -0.3 * (1 - g) * (1.0 - 0.8) ** 2,
        "velocity": -2.0 * (speed - 0.6) ** 2,
        "xy_corridor_velocity": -5.0 * g * (0.16 + 0.09),
        "attitude": -0.01 * (0.01 + 0.04),
        "thrust_smoothness": -3.0 * 0.05**2,
        "rpy_smoothness": -5.0 * (0.01 + 0.04),
        "rover_stillness": -0.5 * g * (0.16 + 0.04),
        "rover_yaw_rate": -0.5 * g * 1.0,
        "rover_lateral": -0.2 * (0.04 + 0.16),
        "rover_vx_smoothness": -0.03 * 0.04,
        "rover_vy_smoothness": -0.03 * 0.01,
        "rover_omega_smoothness": -0.001 * 0.16,
        "rover_boundary": -1.0,
    }
    assert set(terms) == set(ALL_TERMS) == set(want)
    for name, value in want.items():
        assert float(terms[name][0]) == pytest.approx(value, rel=1e-4, abs=1e-7), name
    drone, rover = agent_rewards(terms)
    team = want["xy_progress"] + want["z_progress"]
    drone_only = sum(v for k, v in want.items() if not k.startswith("rover") and k != "xy_progress")
    drone_only -= want["z_progress"]
    rover_only = sum(v for k, v in want.items() if k.startswith("rover"))
    assert float(drone[0]) == pytest.approx(team + drone_only, rel=1e-4)
    assert float(rover[0]) == pytest.approx(team + rover_only, rel=1e-4)


def test_observation_slices_match_the_paper():
    rot = rot_rpy(0.1, -0.2, 0.3)
    f = frame(
        pos=(1.0, 2.0, 0.9),
        vel=(0.3, -0.1, 0.2),
        rpy=(0.1, -0.2, 0.3),
        rates=(0.5, -0.6, 0.7),
        rover_pos=(0.5, 1.0),
        heading=np.pi / 6,
        rover_vel=(0.4, 0.1, -0.3),
    )
    c, s = np.cos(np.pi / 6), np.sin(np.pi / 6)
    v_w = [0.4 * c - 0.1 * s, 0.4 * s + 0.1 * c]
    p_dr = [0.5, 1.0, 0.9]
    x_r = [0.5, 1.0, c, s, 0.4, 0.1, -0.3]
    z_r = [0.5, 1.0, *v_w, s, c, np.hypot(0.4, 0.1), 0.1]
    o_d = np.asarray(drone_observation(f))[0]
    o_r = np.asarray(rover_observation(f))[0]
    st = np.asarray(global_state(f))[0]
    assert o_d.shape == (29,) and o_r.shape == (15,) and st.shape == (24,)
    np.testing.assert_allclose(o_d[0:3], [1.0, 2.0, 0.9], atol=1e-6)
    np.testing.assert_allclose(o_d[3:6], [0.3, -0.1, 0.2], atol=1e-6)
    np.testing.assert_allclose(o_d[6:15], rot.reshape(9), atol=1e-6)
    np.testing.assert_allclose(o_d[15:18], [0.5, -0.6, 0.7], atol=1e-6)
    np.testing.assert_allclose(o_d[18:26], z_r, atol=1e-6)
    np.testing.assert_allclose(o_d[26:29], p_dr, atol=1e-6)
    np.testing.assert_allclose(o_r[0:7], x_r, atol=1e-6)
    np.testing.assert_allclose(o_r[7:10], p_dr, atol=1e-6)
    np.testing.assert_allclose(o_r[10:13], [0.3, -0.1, 0.2], atol=1e-6)
    assert o_r[13] == pytest.approx(np.linalg.norm([0.3, -0.1, 0.2]), rel=1e-6)
    assert o_r[14] == pytest.approx(np.linalg.norm(p_dr), rel=1e-6)
    np.testing.assert_allclose(st[6:9], [0.1, -0.2, 0.3], atol=1e-6)
    np.testing.assert_allclose(st[12:19], x_r, atol=1e-6)
    assert st[22] == pytest.approx(np.hypot(0.5, 1.0), rel=1e-6)
    assert st[23] == pytest.approx(0.9 - H, rel=1e-6)


def test_config_rejects_bad_values():
    with pytest.raises(ValueError, match="landing zone radii exceed pad_radius"):
        LandingConfig(pad_radius=0.08)  # level 1's zone is 0.10 m
    with pytest.raises(ValueError, match="level"):
        LandingConfig(level=7)
    with pytest.raises(ValueError, match="pad_radius"):
        LandingConfig(pad_radius=0.0)
    with pytest.raises(ValueError, match="drone_thrust_range"):
        LandingConfig(drone_thrust_range=(0.5, 0.1))
