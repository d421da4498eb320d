"""Training curves from ``metrics.csv``: the paper's Figure 3 (mean total reward, success
rate and curriculum level against environment steps, runs on shared axes) and Figure 7
(success rate, smoothed and raw, with dashed lines where the curriculum advanced)."""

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
    against environment (world) steps, one line per run; an entry that is a list of runs
    (seeds) is drawn as their mean with the seeds' range as a band."""
    fig = new_figure(7.0, 7.5)
    axes = fig.subplots(3, 1, sharex=True)
    for i, (label, rows) in enumerate(runs.items()):
        color = f"C{i % 10}"
        if rows and isinstance(rows[0], list):
            for ax, name in zip(axes, ("episode_return", "success_rate", "level"), strict=True):
                steps, mean, lo, hi = seed_band(rows, name, window)
                seeds = f"{label} ({len(rows)} seeds)"
                if name == "level":
                    ax.step(steps, mean, where="post", color=color, label=seeds)
                    ax.fill_between(steps, lo, hi, step="post", color=color, alpha=0.2, lw=0)
                else:
                    ax.plot(steps, mean, color=color, label=seeds)
                    ax.fill_between(steps, lo, hi, color=color, alpha=0.2, lw=0)
            continue
        done = _with_episodes(rows)
        steps = column(done, "world_steps")
        axes[0].plot(
            steps, smooth(column(done, "episode_return"), window), color=color, label=label
        )
        axes[1].plot(steps, smooth(column(done, "success_rate"), window), color=color, label=label)
        axes[2].step(
            column(rows, "world_steps"),
            level_after(rows),
            where="post",
            color=color,
            label=label,
        )
    axes[0].set_ylabel("mean total reward")
    axes[1].set_ylabel(success_label)
    axes[1].set_ylim(-0.02, 1.02)
    axes[2].set_ylabel("curriculum level")
    axes[2].set_xlabel("environment steps (steps x worlds)")
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    return fig


def success_levels_figure(
    runs: dict[str, Rows | list[Rows]], success_label: str = "landing rate", window: int = 10
) -> Figure:
    """Figure 7: success rate per run, smoothed (solid) over the raw values (faint), with
    dashed vertical lines at each run's level advances; a list of runs (seeds) is drawn as
    the mean of their smoothed rates with the seeds' range as a band."""
    fig = new_figure(7.0, 3.8)
    ax = fig.subplots()
    for i, (label, rows) in enumerate(runs.items()):
        color = f"C{i % 10}"
        if rows and isinstance(rows[0], list):
            steps, mean, lo, hi = seed_band(rows, "success_rate", window)
            ax.fill_between(steps, lo, hi, color=color, alpha=0.2, lw=0)
            ax.plot(steps, mean, color=color, lw=1.8, label=f"{label} ({len(rows)} seeds)")
            advances = np.concatenate([level_advances(r) for r in rows])
        else:
            done = _with_episodes(rows)
            steps, rate = column(done, "world_steps"), column(done, "success_rate")
            ax.plot(steps, rate, color=color, alpha=0.25, lw=0.8)
            ax.plot(steps, smooth(rate, window), color=color, lw=1.8, label=label)
            advances = level_advances(rows)
        for x in advances:
            ax.axvline(x, color=color, ls="--", lw=0.9, alpha=0.7)
    ax.set_xlabel("environment steps (steps x worlds)")
    ax.set_ylabel(success_label)
    ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def training_curve_figure(rows: Rows, name: str) -> Figure:
    """The quickstart's figure: success rate and episode return against world-steps, raw
    (iterations in which no episode ended are skipped: they carry no rate or return)."""
    done = _with_episodes(rows)
    steps = column(done, "world_steps")
    fig = new_figure(10.0, 3.8)
    ax1, ax2 = fig.subplots(1, 2)
    ax1.plot(steps, column(done, "success_rate"), marker=".")
    ax1.set(xlabel="world-steps", ylabel="success rate (completed episodes)", ylim=(-0.02, 1.02))
    ax2.plot(steps, column(done, "episode_return"), marker=".")
    ax2.set(xlabel="world-steps", ylabel="mean episode return")
    for ax in (ax1, ax2):
        ax.ticklabel_format(axis="x", style="sci", scilimits=(0, 0))
    fig.suptitle(f"training curve: {name}")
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
    """One level's progress per run against the world-steps trained there: each curriculum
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
        ax.plot(ends, rates, color=color, lw=1.4, label=f"{label}: blocks (training)")
        if evals:
            x, y = zip(*sorted(evals), strict=True)
            ax.plot(x, y, color=color, ls="--", marker="o", label=f"{label}: deterministic")
    ax.set_xlabel(f"world-steps trained at level {level}")
    ax.set_ylabel(success_label)
    ax.set_title(f"level {level}")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return fig
