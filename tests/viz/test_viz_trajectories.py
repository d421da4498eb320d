"""Trajectory figures on synthetic traces: titled with each drawn episode's outcome, with a
legend for every line style and marker, drawing exactly the episodes asked for."""

import numpy as np

from marlmpc.cli.tasks import drawn_episodes, trajectory_figure
from marlmpc.eval.episodes import EpisodeResults
from marlmpc.viz.trajectories import episode_figure, trials_figure

PE_NAMES = ("evader 0", "evader 1", "pursuer 0", "pursuer 1")


def _trace(t=30, w=4, k=4):
    rng = np.random.default_rng(0)
    trace = np.cumsum(rng.normal(size=(t, w, k, 3)) * 0.01, axis=0)
    inside = np.ones((t, w), bool)
    inside[20:, 1] = False  # world 1's first episode ends after 20 steps
    return trace, inside


def _legend_texts(fig):
    legends = list(fig.legends) + [ax.get_legend() for ax in fig.axes if ax.get_legend()]
    return [t.get_text() for legend in legends for t in legend.get_texts()]


def test_the_pursuit_figure_names_its_outcome_the_line_styles_and_markers():
    trace, inside = _trace()
    fig = episode_figure(trace, inside, PE_NAMES, title="episode 1: evaders win (x)")
    assert len(fig.axes) == 4  # x, y, z curves + 3D
    assert fig.get_suptitle() == "episode 1: evaders win (x)"
    texts = _legend_texts(fig)
    assert texts == [
        "evader 0 (solid)",
        "evader 1 (solid)",
        "pursuer 0 (dashed)",
        "pursuer 1 (dashed)",
        "start (3D panel)",
        "end of the episode (3D panel)",
    ]


def test_the_trials_figure_names_each_trials_outcome_and_marks_the_landed_ones():
    trace, inside = _trace(k=2)
    outcomes = ["landed, touchdown error 0.02 m", "crashed (ground), 0.40 m from the pad"]
    success = np.array([True, False, True, False])
    fig = trials_figure(trace, inside, success, 2, "run, level 6", ("drone", "rover"), outcomes)
    texts = _legend_texts(fig)
    assert texts[:2] == [f"T1: {outcomes[0]}", f"T2: {outcomes[1]}"]
    assert "drone (solid)" in texts and "rover (dashed, its trial's colour)" in texts
    assert "drone's end: success" in texts and "drone's end: failure" in texts
    assert fig.axes[0].get_title() == "run, level 6: success in 1 of 2 trials (T1)"
    assert [t.get_text() for t in fig.axes[0].texts] == [" T1", " T2"]  # beside the ends
    lines = fig.axes[0].get_lines()
    assert [ln.get_linestyle() for ln in lines] == ["-", "--", "-", "--"]
    assert len(lines[2].get_data_3d()[0]) == 20  # only the first episode of world 1


def test_a_figure_draws_no_more_trials_than_were_evaluated():
    trace, inside = _trace(k=2, w=4)
    fig = trials_figure(trace, inside, np.ones(4, bool), trials=5)
    solid = [ln for ln in fig.axes[0].get_lines() if ln.get_linestyle() == "-"]
    assert len(solid) == 4
    assert fig.axes[0].get_title() == "success in 4 of 4 trials (T1, T2, T3, T4)"
    assert drawn_episodes("landing", 5, 4) == 4 and drawn_episodes("landing", 5, 100) == 5
    assert drawn_episodes("pursuit_evasion", 5, 100) == 1


def _report(env, rows, transfer=None):
    return {"env": env, "level": 3, "transfer": transfer, "per_episode": rows}


def test_trajectory_figures_of_an_evaluation_are_titled_with_its_outcomes():
    trace, inside = _trace()
    finals = {"success": np.array([True, False, False, False])}
    results = EpisodeResults({}, finals, np.ones(4, bool), trace, inside)
    rows = [{"description": "evaders win (pursuers collided)"}, {"description": "timeout"}]
    fig = trajectory_figure(_report("pursuit_evasion", rows), results, 5, "pe_mpc_256x2")
    assert fig.get_suptitle() == (
        "pe_mpc_256x2, level 3\nepisode 1: evaders win (pursuers collided)"
    )
    results = EpisodeResults({}, finals, np.ones(4, bool), trace[:, :, :2], inside)
    rows = [{"description": f"outcome {i}"} for i in range(4)]
    fig = trajectory_figure(_report("landing", rows, {"mass_error": 0.1}), results, 3, "land")
    assert fig.axes[0].get_title() == "land, level 3, transfer: success in 1 of 3 trials (T1)"
    assert _legend_texts(fig)[:3] == ["T1: outcome 0", "T2: outcome 1", "T3: outcome 2"]
