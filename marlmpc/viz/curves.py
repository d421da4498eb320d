"""Training curves from ``metrics.csv``: the paper's Figure 3 (mean total reward, success
rate and curriculum level against world-steps, runs on shared axes), Figure 7 (success
rate, smoothed and raw, with dashed lines where the curriculum advanced) and the
quickstart's one-glance figure. Step axes are in millions of world-steps (environment steps
x worlds), the unit the README and the results pages quote."""

from __future__ import annotations

import numpy as np

from marlmpc.viz.figures import Figure, new_figure

Rows = list[dict[str, float]]


def column(rows: Rows, name: str) -> np.ndarray:
    """One metrics column as an array; raises KeyError naming the columns that exist."""
    if rows and name not in rows[0]:
        raise KeyError(f"metrics.csv has no column {name!r}; it has {', '.join(rows[0])}")
    return np.asarray([r[name] for r in rows], float)


def smooth(x: np.ndarray, window: int) -> np.ndarray:
    """Trailing moving average over up to ``window`` points (same length as ``x``)."""
    if window <= 1 or len(x) == 0:
        return x
    c = np.cumsum(np.insert(x, 0, 0.0))
    idx = np.arange(1, len(x) + 1)
    lo = np.maximum(idx - window, 0)
    return (c[idx] - c[lo]) / (idx - lo)


STEPS_LABEL = "world-steps (M)"
"""Label of every step axis: world-steps (environment steps x worlds) in millions."""


def millions(steps: np.ndarray | float) -> np.ndarray:
    """World-steps in millions (the unit of the step axes)."""
    return np.asarray(steps, float) / 1e6


def _steps_axis(ax, label: str = STEPS_LABEL) -> None:
    """Label the x axis as world-steps (M), its ticks as plain numbers (no offset text)."""
    ax.set_xlabel(label)
    ax.ticklabel_format(axis="x", style="plain", useOffset=False)


def _with_episodes(rows: Rows) -> Rows:
    """Rows of iterations in which at least one episode ended (rates are defined)."""
    return [r for r in rows if r.get("episodes", 1.0) > 0]


def level_after(rows: Rows) -> np.ndarray:
    """(T,) the curriculum level from the end of each iteration on (``next_level``: the
    level its block promoted the run to, so a run that stopped on reaching a level shows
    it)."""
    return column(rows, "next_level")


def level_advances(rows: Rows) -> np.ndarray:
    """World steps at which the curriculum level rose (the end of the iteration whose
    block promoted the run)."""
    return column(rows, "world_steps")[level_after(rows) > column(rows, "level")]


def seed_band(
    group: list[Rows], name: str, window: int = 1
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Column ``name`` of runs that differ only in their seed, aligned by iteration.

    Each run's column is smoothed on its own (iterations without an ended episode are
    skipped for rate columns and carry the last value); returns (world_steps, mean, low,
    high) over the runs that reached each iteration (low/high: the seeds' range); the
    level of a run that stopped earlier is held at the one it reached.
    """
    longest = max(group, key=len)
    steps = column(longest, "world_steps")
    values = np.full((len(group), len(steps)), np.nan)
    for i, rows in enumerate(group):
        x = level_after(rows) if name == "level" else column(rows, name)
        if name in RATE_COLUMNS:
            has = np.asarray([r.get("episodes", 1.0) > 0 for r in rows])
            x = _carry_forward(np.where(has, x, np.nan))
            x = np.where(np.isnan(x), 0.0, x)
        if name == "level":
            values[i, : len(x)] = x
            values[i, len(x) :] = x[-1]  # a run that stopped stays at the level it reached
        else:
            values[i, : len(x)] = smooth(x, window)
    with np.errstate(all="ignore"):
        return steps, np.nanmean(values, 0), np.nanmin(values, 0), np.nanmax(values, 0)


RATE_COLUMNS = ("episode_return", "success_rate")
"""Columns defined only in iterations in which an episode ended."""


def _carry_forward(x: np.ndarray) -> np.ndarray:
    out = x.copy()
    for i in range(1, len(out)):
        if np.isnan(out[i]):
            out[i] = out[i - 1]
    return out


def training_curves_figure(
    runs: dict[str, Rows | list[Rows]], success_label: str = "success rate", window: int = 5
) -> Figure:
    """Figure 3: three stacked panels (mean total reward, success rate, curriculum level)
    against world-steps (M), one line per run; an entry that is a list of runs (seeds) is
    drawn as their mean with the seeds' range as a band."""
    fig = new_figure(7.0, 7.5)
    axes = fig.subplots(3, 1, sharex=True)
    for i, (label, rows) in enumerate(runs.items()):
        color = f"C{i % 10}"
        if rows and isinstance(rows[0], list):
            for ax, name in zip(axes, ("episode_return", "success_rate", "level"), strict=True):
                steps, mean, lo, hi = seed_band(rows, name, window)
                steps = millions(steps)
                seeds = f"{label} ({len(rows)} seeds)"
                if name == "level":
                    ax.step(steps, mean, where="post", color=color, label=seeds)
                    ax.fill_between(steps, lo, hi, step="post", color=color, alpha=0.2, lw=0)
                else:
                    ax.plot(steps, mean, color=color, label=seeds)
                    ax.fill_between(steps, lo, hi, color=color, alpha=0.2, lw=0)
            continue
        done = _with_episodes(rows)
        steps = millions(column(done, "world_steps"))
        axes[0].plot(
            steps, smooth(column(done, "episode_return"), window), color=color, label=label
        )
        axes[1].plot(steps, smooth(column(done, "success_rate"), window), color=color, label=label)
        axes[2].step(
            millions(column(rows, "world_steps")),
            level_after(rows),
            where="post",
            color=color,
            label=label,
        )
    axes[0].set_ylabel("mean total reward")
    axes[1].set_ylabel(success_label)
    axes[1].set_ylim(-0.02, 1.02)
    axes[2].set_ylabel("curriculum level")
    _steps_axis(axes[2])
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    return fig


def success_levels_figure(
    runs: dict[str, Rows | list[Rows]], success_label: str = "landing rate", window: int = 10
) -> Figure:
    """Figure 7: success rate per run against world-steps (M), smoothed (solid) over the raw
    values (faint), with dashed vertical lines at each run's level advances; a list of runs
    (seeds) is drawn as the mean of their smoothed rates with the seeds' range as a band."""
    fig = new_figure(7.0, 3.8)
    ax = fig.subplots()
    for i, (label, rows) in enumerate(runs.items()):
        color = f"C{i % 10}"
        if rows and isinstance(rows[0], list):
            steps, mean, lo, hi = seed_band(rows, "success_rate", window)
            steps = millions(steps)
            ax.fill_between(steps, lo, hi, color=color, alpha=0.2, lw=0)
            ax.plot(steps, mean, color=color, lw=1.8, label=f"{label} ({len(rows)} seeds)")
            advances = np.concatenate([level_advances(r) for r in rows])
        else:
            done = _with_episodes(rows)
            steps, rate = millions(column(done, "world_steps")), column(done, "success_rate")
            ax.plot(steps, rate, color=color, alpha=0.25, lw=0.8)
            ax.plot(steps, smooth(rate, window), color=color, lw=1.8, label=label)
            advances = level_advances(rows)
        for x in millions(advances):
            ax.axvline(x, color=color, ls="--", lw=0.9, alpha=0.7)
    _steps_axis(ax)
    ax.set_ylabel(success_label)
    ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def pooled_rate(rows: Rows, window: int) -> np.ndarray:
    """(T,) success rate over the episodes completed in each trailing window of ``window``
    iterations: each iteration's rate weighted by its ``episodes`` column (an iteration
    that ended no episode weighs nothing; NaN where the whole window ended none)."""
    rate = column(rows, "success_rate")
    weight = column(rows, "episodes") if rows and "episodes" in rows[0] else np.ones(len(rows))
    weight = np.where(np.isfinite(rate), weight, 0.0)
    wins = np.cumsum(np.insert(np.where(weight > 0, rate * weight, 0.0), 0, 0.0))
    total = np.cumsum(np.insert(weight, 0, 0.0))
    idx = np.arange(1, len(rows) + 1)
    lo = np.maximum(idx - max(window, 1), 0)
    ended = total[idx] - total[lo]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(ended > 0, (wins[idx] - wins[lo]) / ended, np.nan)


def training_curve_figure(
    rows: Rows,
    name: str,
    untrained_rate: float | None = None,
    final_rate: float | None = None,
    window: int = 10,
) -> Figure:
    """The quickstart's figure, learning at a glance: the success rate of the episodes
    completed in each trailing window of ``window`` iterations (``pooled_rate``; each
    iteration's own rate as faint points behind it) against world-steps (M), the curriculum
    level on a secondary axis, and horizontal marks at ``untrained_rate`` and
    ``final_rate`` (deterministic evaluations of the untrained and the trained policy, in
    [0, 1]) when given; titled with the run's ``name``."""
    steps = millions(column(rows, "world_steps"))
    done = _with_episodes(rows)
    fig = new_figure(8.0, 5.0)
    ax = fig.subplots()
    ax.plot(
        millions(column(done, "world_steps")),
        column(done, "success_rate"),
        ls="none",
        marker=".",
        color="C0",
        alpha=0.25,
        label="per iteration (sampled actions)",
    )
    ax.plot(
        steps,
        pooled_rate(rows, window),
        color="C0",
        lw=2.0,
        label=f"pooled over {window} iterations' completed episodes",
    )
    marks = (
        (untrained_rate, "untrained policy, deterministic evaluation", "C3", ":"),
        (final_rate, "trained, deterministic evaluation", "C2", "--"),
    )
    for rate, what, color, ls in marks:
        if rate is None:
            continue
        percent = f"{100 * rate:.0f} %"
        ax.axhline(rate, color=color, ls=ls, lw=1.4, label=f"{what}: {percent}")
        ax.annotate(
            percent,
            (1.0, rate),
            xycoords=("axes fraction", "data"),
            xytext=(-4, 3),
            textcoords="offset points",
            ha="right",
            va="bottom",
            color=color,
            fontsize=8,
        )
    ax.set_ylabel("success rate (completed episodes)")
    ax.set_ylim(-0.02, 1.05)
    _steps_axis(ax)
    ax.grid(alpha=0.3)
    levels = ax.twinx()
    level = level_after(rows) if rows and "next_level" in rows[0] else column(rows, "level")
    levels.step(steps, level, where="post", color="gray", lw=1.2, label="curriculum level")
    levels.set_ylabel("curriculum level")
    levels.set_ylim(0.5, max(float(np.max(level, initial=1.0)), 1.0) + 0.5)
    levels.yaxis.get_major_locator().set_params(integer=True)
    lines = ax.get_legend_handles_labels()
    more = levels.get_legend_handles_labels()
    fig.legend(
        lines[0] + more[0], lines[1] + more[1], fontsize=8, loc="outside lower center", ncol=2
    )
    ax.set_title(f"training curve: {name}")
    return fig


def level_blocks(rows: Rows, level: int) -> tuple[np.ndarray, np.ndarray]:
    """The curriculum blocks completed at ``level``: (world-steps trained at the level when
    each block ended, the block's win rate), each (B,).

    A block's rate is logged in ``last_block_success_rate`` on the iteration that ends it,
    an iteration that trained at the block's level (the one that promotes the run reports
    the new level in ``next_level``).
    """
    rates = column(rows, "last_block_success_rate")
    ended = (np.diff(rates, prepend=-1.0) != 0) & (rates >= 0.0) & (column(rows, "level") == level)
    return _cumulative_at_level(rows, level)[ended], rates[ended]


def _cumulative_at_level(rows: Rows, level: int) -> np.ndarray:
    """(T,) world-steps trained at ``level`` up to the end of each iteration."""
    steps = column(rows, "world_steps")
    trained = np.diff(steps, prepend=0.0) * (column(rows, "level") == level)
    return np.cumsum(trained)


def steps_at_level(rows: Rows, level: int, world_steps: float) -> float:
    """World-steps a run trained at ``level`` up to ``world_steps`` (from its iterations'
    rows; a checkpoint saved before the run's metrics reach the level gives 0)."""
    done = column(rows, "world_steps") <= world_steps
    at = _cumulative_at_level(rows, level)
    return float(at[done][-1]) if done.any() else 0.0


def level_figure(
    runs: dict[str, tuple[Rows, list[tuple[float, float]]]],
    level: int,
    success_label: str = "success rate",
) -> Figure:
    """One level's progress per run against the world-steps (M) trained there: each curriculum
    block's win rate (training, sampled actions; a line) and the deterministic evaluations
    of the run's checkpoints (markers). ``runs``: {label: (metrics rows, [(world-steps at
    the level, rate), ...])}; a run with neither at the level is left out."""
    fig = new_figure(7.0, 3.8)
    ax = fig.subplots()
    for i, (label, (rows, evals)) in enumerate(runs.items()):
        color = f"C{i % 10}"
        ends, rates = level_blocks(rows, level)
        if len(ends) == 0 and not evals:
            continue  # a run that has not trained at this level
        ax.plot(millions(ends), rates, color=color, lw=1.4, label=f"{label}: blocks (training)")
        if evals:
            x, y = zip(*sorted(evals), strict=True)
            ax.plot(
                millions(x), y, color=color, ls="--", marker="o", label=f"{label}: deterministic"
            )
    _steps_axis(ax, f"world-steps trained at level {level} (M)")
    ax.set_ylabel(success_label)
    ax.set_title(f"level {level}")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return fig
