"""Training-curve figures on synthetic metrics: step axes in millions of world-steps
without an offset, and the quickstart's one-glance figure."""

import io

import numpy as np
import pytest

from marlmpc.viz.curves import (
    STEPS_LABEL,
    level_figure,
    pooled_rate,
    success_levels_figure,
    training_curve_figure,
    training_curves_figure,
)

STEP = 3.2e7  # world-steps per iteration: a 1e8 offset if the axis counted world-steps


def _rows(n=12):
    levels = [1] * 4 + [2] * 4 + [3] * 4
    next_levels = levels[1:] + levels[-1:]
    rates = [-1.0, -1.0, 0.5, 0.7, 0.7, 0.7, 0.6, 0.8, 0.8, 0.8, 0.8, 0.9]
    return [
        {
            "iteration": i + 1,
            "world_steps": STEP * (i + 1),
            "episodes": 0 if i == 0 else 2 * i,
            "success_rate": 0.0 if i == 0 else min(1.0, 0.1 * i),
            "episode_return": float(i),
            "level": levels[i],
            "next_level": next_levels[i],
            "last_block_success_rate": rates[i],
        }
        for i in range(n)
    ]


def _drawn(fig):
    fig.savefig(io.BytesIO(), format="png")  # tick labels and offsets exist once drawn
    return fig


def _step_axes(fig):
    return [ax for ax in fig.axes if ax.get_xlabel()]


@pytest.mark.parametrize(
    "make",
    [
        lambda rows: training_curves_figure({"a": rows, "seeds": [rows, rows[:6]]}),
        lambda rows: success_levels_figure({"a": rows, "seeds": [rows, rows[:6]]}),
        lambda rows: training_curve_figure(rows, "a"),
    ],
    ids=["figure3", "figure7", "quickstart"],
)
def test_step_axes_are_world_steps_in_millions_without_an_offset(make):
    fig = _drawn(make(_rows()))
    (ax,) = _step_axes(fig)
    assert ax.get_xlabel() == STEPS_LABEL == "world-steps (M)"
    assert ax.xaxis.get_offset_text().get_text() == ""
    x = np.concatenate([ln.get_xdata() for ln in ax.get_lines() if len(ln.get_xdata()) > 2])
    assert x.max() == pytest.approx(12 * STEP / 1e6)


def test_the_level_figure_counts_the_steps_at_its_level_in_millions():
    rows = _rows()
    fig = _drawn(level_figure({"a": (rows, [(3.2e7, 0.9), (0.0, 0.7)])}, 2))
    ax = fig.axes[0]
    assert ax.get_xlabel() == "world-steps trained at level 2 (M)"
    assert ax.xaxis.get_offset_text().get_text() == ""
    np.testing.assert_allclose(ax.get_lines()[0].get_xdata(), [96.0, 128.0])  # two blocks
    np.testing.assert_allclose(ax.get_lines()[1].get_xdata(), [0.0, 32.0])


def test_the_pooled_rate_weighs_each_iteration_by_its_completed_episodes():
    rows = [
        {"success_rate": 0.0, "episodes": 0.0},
        {"success_rate": 1.0, "episodes": 1.0},
        {"success_rate": 0.0, "episodes": 3.0},
        {"success_rate": 0.5, "episodes": 4.0},
    ]
    rate = pooled_rate(rows, 2)
    assert np.isnan(rate[0])  # no episode ended yet
    np.testing.assert_allclose(rate[1:], [1.0, 0.25, 2.0 / 7.0])
    np.testing.assert_allclose(pooled_rate(rows, 1)[1:], [1.0, 0.0, 0.5])


def test_the_quickstart_figure_shows_rate_level_and_the_deterministic_evaluations():
    rows = _rows()
    fig = training_curve_figure(rows, "quick", untrained_rate=0.1, final_rate=0.85)
    rate_ax, level_ax = fig.axes
    assert rate_ax.get_title() == "training curve: quick"
    raw, pooled, untrained, final = rate_ax.get_lines()
    assert raw.get_alpha() < 0.5 and raw.get_linestyle() == "None"  # faint points
    assert len(raw.get_xdata()) == 11  # iteration 1 ended no episode
    np.testing.assert_allclose(pooled.get_ydata()[1:], pooled_rate(rows, 10)[1:])
    assert untrained.get_ydata()[0] == 0.1 and final.get_ydata()[0] == 0.85
    (level,) = level_ax.get_lines()
    assert level.get_drawstyle() == "steps-post" and level.get_ydata()[-1] == 3
    assert level_ax.get_ylabel() == "curriculum level"
    texts = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "untrained policy, deterministic evaluation: 10 %" in texts
    assert "trained, deterministic evaluation: 85 %" in texts
    assert "curriculum level" in texts
    # Without the evaluations: the rate and the level only.
    assert len(training_curve_figure(rows, "quick").axes[0].get_lines()) == 2
