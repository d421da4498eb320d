"""Evaluation episodes with scripted controllers of known outcome, and the result tables."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from marlmpc.envs import make
from marlmpc.envs.landing.config import LEVELS
from marlmpc.envs.landing.events import CRASH_CAUSES
from marlmpc.envs.landing.outcomes import format_landing_table, landing_table
from marlmpc.envs.landing.scripted import scripted_actions
from marlmpc.envs.pursuit_evasion.outcomes import format_pursuit_table, pursuit_summary
from marlmpc.envs.pursuit_evasion.rules import apply_death_rules, reward_terms
from marlmpc.eval.episodes import Controller, constant_controller, episode_runner
from marlmpc.eval.evaluate import episode_outcomes, outcome_table, run_episodes


def test_hovering_evaders_are_all_captured_by_untangled_pursuers():
    # Checked spawns and pursuer i on evader i: the pursuers never cross or start entangled.
    env = make(
        "pursuit_evasion",
        n_worlds=4,
        level=1,
        randomize=False,
        spawn_check=True,
        random_targets=False,
    )
    hover = constant_controller({a: (0.0, 0.0, 0.0, 0.0) for a in env.agents})
    res = run_episodes(env, "pursuit_evasion", hover, seed=0, trace=True)
    table = outcome_table("pursuit_evasion", res)
    assert table["episodes"] == 4
    assert table["pursuer_win_rate"] == 1.0 and table["evader_win"] == 0
    assert table["timeout"] == 0 and table["free_win"] == 0
    assert table["captures"] == 8  # both evaders of every world
    assert table["pursuer_collisions"] == 0 and table["boundary"] == 0
    # Hovering evaders stay where they spawned (within 5 cm) until they are caught.
    path = res.trace[res.in_episode[:, 0], 0]
    assert np.abs(path[:, :2] - path[0, :2]).max() < 0.05
    assert 0 < table["mean_length"] < env.cfg.episode_steps
    assert "Evader win | 0/4 (0.0%)" in format_pursuit_table("hover", table)
    # Without a trace the runner stops once every first episode ended: same results.
    fast = run_episodes(env, "pursuit_evasion", hover, seed=0, trace=False)
    assert outcome_table("pursuit_evasion", fast) == table


def test_published_spawns_give_free_wins_and_pursuer_collisions_count_two_drones():
    env = make("pursuit_evasion", n_worlds=16, level=1, randomize=False)
    hover = constant_controller({a: (0.0, 0.0, 0.0, 0.0) for a in env.agents})
    table = outcome_table("pursuit_evasion", run_episodes(env, "pursuit_evasion", hover, seed=0))
    assert table["timeout"] == 0
    assert table["evader_win"] + table["pursuer_win"] == 16
    # Hovering evaders win only when the two pursuers collide: two drones per such episode.
    assert table["pursuer_collisions"] == 2 * table["evader_win"] > 0
    assert 0 < table["free_win"] <= table["evader_win"]
    assert table["captures"] >= 2 * table["pursuer_win"]


def test_scripted_landing_controller_lands_every_trial():
    env = make("landing", n_worlds=4, level=1, randomize=False)
    ctrl = Controller(lambda p, obs, state, m: (scripted_actions(env, state), m), lambda n: ())
    res = run_episodes(env, "landing", ctrl, seed=3)
    table = outcome_table("landing", res)
    assert table["landing_rate"] == 1.0 and table["crashed"] == 0 and table["timeout"] == 0
    d = np.hypot([t["dx"] for t in table["trials"]], [t["dy"] for t in table["trials"]])
    np.testing.assert_allclose(d, [t["d"] for t in table["trials"]], atol=1e-5)
    assert max(d) <= float(LEVELS.landing_zone_radius[0])
    assert "(Success Rate: 4/4, 100%" in format_landing_table("scripted", table)
    # Per trial: landed, with its touchdown error (the final pad offset) and returns.
    rows = episode_outcomes("landing", res)
    assert [r["outcome"] for r in rows] == ["landed"] * 4
    assert [r["touchdown_error"] for r in rows] == [t["d"] for t in table["trials"]]
    assert all(np.isfinite(r["drone_return"]) and np.isfinite(r["rover_return"]) for r in rows)
    assert all(r["length"] <= env.cfg.max_steps for r in rows)


def test_a_falling_drone_crashes_with_a_cause_in_every_trial():
    # Minimum thrust, level attitude: the drone drops onto the pad or the floor.
    env = make("landing", n_worlds=8, level=1, randomize=False)
    drop = constant_controller({"drone": (0.0, 0.0, 0.0, -1.0), "rover": (0.0, 0.0, 0.0)})
    table = outcome_table("landing", run_episodes(env, "landing", drop, seed=0))
    assert table["crashed"] == 8 and table["landed"] == 0
    assert sum(table["crash_causes"].values()) == 8
    assert all(t["cause"] in CRASH_CAUSES for t in table["trials"])
    # Off the pad it is the floor; on the pad a free fall is far beyond the sink-rate limit.
    assert table["crash_causes"]["ground"] + table["crash_criteria"]["fast_descent"] >= 8


def test_pursuit_counts_are_recovered_exactly_from_the_rules_reward_terms():
    env = make("pursuit_evasion", n_worlds=3)
    cfg = env.cfg
    d_pe, d_ee = 0.2, 0.3
    pos = np.tile(
        [[1.0, -0.5, 1.0], [1.0, 0.5, 1.0], [-1.0, -0.5, 1.0], [-1.0, 0.5, 1.0]], (3, 1, 1)
    )
    pos[0, 2] = pos[0, 0] + [0.1, 0, 0]  # world 0: both evaders captured
    pos[0, 3] = pos[0, 1] + [0.1, 0, 0]
    pos[1, 1] = pos[1, 0] + [0.1, 0, 0]  # world 1: the evaders collide
    pos[2, 3] = pos[2, 2] + [0.0, 0.1, 0]  # world 2: the pursuers collide, evader 1 too high
    pos[2, 1, 2] = 2.5
    pos = jnp.asarray(pos, jnp.float32)
    alive = jnp.ones((3, 4), bool)
    deaths = apply_death_rules(cfg, pos, alive, d_pe, d_ee)
    cmd = jnp.zeros((3, 2, 4))
    terms = reward_terms(cfg, deaths, alive, pos, jnp.zeros((3, 4, 3)), cmd[..., :3], cmd, cmd)
    infos = {
        "reward_terms": terms,
        "evader_win": jnp.array([False, False, True]),
        "free_win": jnp.array([False, False, True]),
        "pursuer_win": jnp.array([True, True, False]),
        "truncated": jnp.zeros(3, bool),
        "episode_length": jnp.array([5, 6, 1]),
        "episode_return": {"evader_0": jnp.zeros(3)},
    }
    sums, finals = pursuit_summary(env, infos)
    sums = jax.tree.map(np.asarray, sums)
    assert sums["captures"].tolist() == [2, 0, 0]
    assert sums["evader_collisions"].tolist() == [0, 2, 0]  # drones, from one pair
    assert sums["pursuer_collisions"].tolist() == [0, 0, 2]
    assert sums["boundary"].tolist() == [0, 0, 1]
    assert finals["evader_win"].tolist() == [False, False, True]


def test_landing_table_counts_results_causes_and_offsets():
    bit = {name: 1 << i for i, name in enumerate(CRASH_CAUSES)}
    finals = {
        "landed": np.array([True, False, True, False, False]),
        "crashed": np.array([False, True, False, False, True]),
        "out_of_bounds": np.array([False, False, False, False, False]),
        "timeout": np.array([False, False, False, True, False]),
        "dx": np.array([0.03, 0.3, 0.0, 1.0, 0.0]),
        "dy": np.array([0.04, -0.4, 0.01, 0.0, 0.2]),
        "d": np.array([0.05, 0.5, 0.01, 1.0, 0.2]),
        "crash_causes": np.array(
            [0, bit["sliding"] | bit["fast_descent"], 0, 0, bit["ground"]], np.int32
        ),
    }
    table = landing_table({}, finals)
    assert table["landed"] == 2 and table["landing_rate"] == 0.4 and table["crashed"] == 2
    assert [t["result"] for t in table["trials"]] == [
        "Success",
        "Crash",
        "Success",
        "Timeout",
        "Crash",
    ]
    # Each crash once by its first cause; every failed criterion in crash_criteria.
    assert [t["cause"] for t in table["trials"]] == [None, "fast_descent", None, None, "ground"]
    assert sum(table["crash_causes"].values()) == table["crashed"]
    assert table["crash_causes"]["fast_descent"] == 1 and table["crash_causes"]["sliding"] == 0
    assert table["crash_criteria"]["sliding"] == 1 and table["crash_criteria"]["ground"] == 1
    assert table["mean_error"] == pytest.approx(0.352)
    assert table["mean_error_landed"] == pytest.approx(0.03)
    landed = table["offsets_landed"]
    assert landed["dx"]["mean"] == pytest.approx(0.015) and landed["dx"]["std"] == pytest.approx(
        0.015
    )
    assert table["offsets"]["d"]["std"] == pytest.approx(np.std(finals["d"]))
    text = format_landing_table("MLP", table, max_rows=2)
    assert "**MLP** (Success Rate: 2/5, 40%, Mean Error: 0.352 m)" in text
    assert "| T2 | Crash (fast descent) | 0.300 | -0.400 | 0.500 |" in text
    assert "Crashes by primary cause: ground 1, fast descent 1" in text
    assert "landed (mean ± std, m): Δx 0.015 ± 0.015" in text
    assert "3 more trials" in text
    none_landed = landing_table({}, {k: v[3:] for k, v in finals.items()})
    assert none_landed["offsets_landed"] is None and none_landed["mean_error_landed"] is None


def test_runner_rejects_a_non_positive_step_count():
    env = make("pursuit_evasion", n_worlds=1)
    with pytest.raises(ValueError, match="steps must be positive"):
        episode_runner(env, constant_controller({}), pursuit_summary, 0)
