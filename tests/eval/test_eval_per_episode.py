"""Per-episode outcome rows of the evaluation JSON (``TaskOutcomes.episodes``), on crafted
first-episode summaries: each row's outcome, length, return, task figures and its outcome
in words."""

import json

import numpy as np

from marlmpc.envs.landing.events import CRASH_CAUSES
from marlmpc.envs.landing.outcomes import landing_episodes, landing_table
from marlmpc.envs.pursuit_evasion.outcomes import pursuit_episodes, pursuit_table
from marlmpc.eval.episodes import EpisodeResults
from marlmpc.eval.evaluate import episode_outcomes

BIT = {name: 1 << i for i, name in enumerate(CRASH_CAUSES)}


def _landing_finals():
    return {
        "landed": np.array([True, False, False, False]),
        "crashed": np.array([False, True, False, False]),
        "out_of_bounds": np.array([False, False, True, False]),
        "timeout": np.array([False, False, False, True]),
        "length": np.array([120, 80, 40, 500], np.int32),
        "dx": np.array([0.012, 0.3, 2.0, 0.8]),
        "dy": np.array([-0.016, -0.4, 0.0, 0.0]),
        "d": np.array([0.02, 0.5, 2.0, 0.8]),
        "crash_causes": np.array([0, BIT["sliding"] | BIT["fast_descent"], 0, 0], np.int32),
        "drone_return": np.array([12.5, -3.0, -5.0, 1.0], np.float32),
        "rover_return": np.array([2.0, 0.0, 0.0, 0.5], np.float32),
    }


def test_landing_rows_name_each_trials_outcome_and_touchdown_error():
    finals = _landing_finals()
    rows = landing_episodes({}, finals)
    assert [r["episode"] for r in rows] == [1, 2, 3, 4]
    assert [r["outcome"] for r in rows] == ["landed", "crashed", "out_of_bounds", "timeout"]
    assert [r["length"] for r in rows] == [120, 80, 40, 500]
    assert rows[0]["drone_return"] == 12.5 and rows[0]["rover_return"] == 2.0
    assert rows[0]["touchdown_error"] == 0.02 and rows[1]["touchdown_error"] is None
    # The crash's primary cause (Table 5's) and every criterion it failed.
    assert rows[1]["crash_cause"] == "fast_descent"
    assert rows[1]["crash_criteria"] == ["fast_descent", "sliding"]
    assert rows[0]["crash_criteria"] == [] and rows[0]["crash_cause"] is None
    assert [r["description"] for r in rows] == [
        "landed, touchdown error 0.02 m",
        "crashed (fast descent), 0.50 m from the pad",
        "out of bounds",
        "timeout, 0.80 m from the pad",
    ]
    # The rows agree with the table's trials, and the whole report stays JSON.
    trials = landing_table({}, finals)["trials"]
    assert [r["d"] for r in rows] == [t["d"] for t in trials]
    json.dumps(rows)


def _pursuit(events):
    """sums and finals of crafted episodes: (outcome, free, captures, evader collisions,
    pursuer collisions, boundary) each."""
    n = len(events)
    col = lambda i, dtype=int: np.array([e[i] for e in events], dtype)  # noqa: E731
    finals = {
        "evader_win": col(0, object) == "evader_win",
        "pursuer_win": col(0, object) == "pursuer_win",
        "timeout": col(0, object) == "timeout",
        "free_win": col(1, bool),
        "length": np.arange(1, n + 1, dtype=np.int32) * 10,
        "episode_return": np.linspace(-1.0, 1.0, n).astype(np.float32),
    }
    names = ("captures", "evader_collisions", "pursuer_collisions", "boundary")
    sums = {k: col(i + 2).astype(np.int32) for i, k in enumerate(names)}
    return sums, finals


def test_pursuit_rows_say_who_won_and_what_happened():
    sums, finals = _pursuit(
        [
            ("evader_win", False, 0, 0, 2, 0),
            ("evader_win", True, 0, 0, 2, 0),
            ("pursuer_win", False, 2, 0, 0, 0),
            ("pursuer_win", False, 1, 0, 0, 1),
            ("timeout", False, 0, 0, 0, 0),
        ]
    )
    rows = pursuit_episodes(sums, finals)
    assert [r["outcome"] for r in rows] == [
        "evader_win",
        "evader_win",
        "pursuer_win",
        "pursuer_win",
        "timeout",
    ]
    assert [r["description"] for r in rows] == [
        "evaders win (pursuers collided)",
        "evaders win (pursuers collided at spawn)",
        "pursuers win (2 evaders captured)",
        "pursuers win (1 evader captured, 1 evader out of bounds)",
        "timeout (nobody lost)",
    ]
    assert [r["length"] for r in rows] == [10, 20, 30, 40, 50]
    assert rows[0]["return"] == -1.0 and rows[1]["free_win"] and not rows[0]["free_win"]
    assert rows[2]["captures"] == 2 and rows[0]["pursuer_collisions"] == 2
    # Per-episode rows add up to the table's counts.
    table = pursuit_table(sums, finals)
    for key in ("captures", "evader_collisions", "pursuer_collisions", "boundary"):
        assert sum(r[key] for r in rows) == table[key]
    assert sum(r["outcome"] == "evader_win" for r in rows) == table["evader_win"]
    json.dumps(rows)


def test_an_evaluation_reports_one_row_per_episode_for_a_task_that_has_them():
    sums, finals = _pursuit([("pursuer_win", False, 2, 0, 0, 0), ("timeout", False, 0, 0, 0, 0)])
    results = EpisodeResults(sums, {**finals, "success": finals["evader_win"]}, np.ones(2, bool))
    rows = episode_outcomes("pursuit_evasion", results)
    assert [r["episode"] for r in rows] == [1, 2]
    assert rows[0]["description"] == "pursuers win (2 evaders captured)"
