"""Trajectory figures from recorded positions (``EpisodeResults.trace``, (T, W, K, 3)),
in the two styles a task can ask for (``TaskOutcomes.figure``).

"episode" (the paper's Figure 5, pursuit-evasion): per-axis position curves of the K bodies
over time above a 3D plot of one episode. "trials" (Figure 9, landing): several episodes
in 3D, the first body solid, the others dashed, an endpoint marker per episode (circle:
success, cross: failure).

Both are titled with what happened (each drawn episode's outcome in words, the
``description`` of ``TaskOutcomes.episodes``) and carry a legend for every line style and
marker they draw.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib.lines import Line2D

from marlmpc.viz.figures import Figure, new_figure

COLORS = ("tab:blue", "tab:cyan", "tab:red", "tab:orange", "tab:green", "tab:purple")


def episode_path(trace: np.ndarray, in_episode: np.ndarray, world: int) -> np.ndarray:
    """(T_w, K, 3) positions of ``world``'s first episode."""
    return trace[in_episode[:, world], world]


def _marker(marker: str, label: str, face: str = "gray", size: float = 7.0) -> Line2D:
    """A legend entry for a marker drawn without a line."""
    return Line2D(
        [], [], ls="none", marker=marker, color=face, markeredgecolor="black", ms=size, label=label
    )


def episode_figure(
    trace: np.ndarray,
    in_episode: np.ndarray,
    names: tuple[str, ...],
    world: int = 0,
    dt: float = 0.02,
    title: str = "",
) -> Figure:
    """Figure 5: x, y, z against time (three panels) and the 3D paths of one episode;
    ``names`` label the K bodies (the second half dashed: pursuit-evasion's pursuers),
    ``dt`` is the step in s, ``title`` (the episode's outcome) heads the figure. The legend
    names each body with its line style and the 3D panel's start (o) and end (x) markers."""
    path = episode_path(trace, in_episode, world)
    half = (len(names) + 1) // 2
    styles = [
        (name, COLORS[k % len(COLORS)], "-" if k < half else "--") for k, name in enumerate(names)
    ]
    t = np.arange(len(path)) * dt
    fig = new_figure(10.0, 8.0)
    grid = fig.add_gridspec(2, 3, height_ratios=(1.0, 1.6))
    for axis, name in enumerate("xyz"):
        ax = fig.add_subplot(grid[0, axis])
        for k, (label, color, ls) in enumerate(styles):
            ax.plot(t, path[:, k, axis], color=color, label=label, lw=1.4, ls=ls)
        ax.set_xlabel("t [s]")
        ax.set_ylabel(f"{name} [m]")
        ax.grid(alpha=0.3)
    ax3 = fig.add_subplot(grid[1, :], projection="3d")
    for k, (label, color, ls) in enumerate(styles):
        ax3.plot(*path[:, k].T, color=color, label=label, ls=ls)
        ax3.scatter(*path[0, k], color=color, marker="o", s=18)
        ax3.scatter(*path[-1, k], color=color, marker="x", s=30)
    ax3.set_xlabel("x [m]")
    ax3.set_ylabel("y [m]")
    ax3.set_zlabel("z [m]")
    handles = [
        Line2D([], [], color=color, ls=ls, lw=1.4, label=f"{label} ({_style_name(ls)})")
        for label, color, ls in styles
    ]
    handles += [
        Line2D([], [], ls="none", marker="o", color="gray", label="start (3D panel)"),
        Line2D([], [], ls="none", marker="x", color="gray", label="end of the episode (3D panel)"),
    ]
    fig.legend(handles=handles, loc="outside lower center", ncol=3, fontsize=8)
    if title:
        fig.suptitle(title, fontsize=10)
    return fig


def _style_name(ls: str) -> str:
    return "solid" if ls == "-" else "dashed"


def trials_figure(
    trace: np.ndarray,
    in_episode: np.ndarray,
    success: np.ndarray,
    trials: int = 5,
    title: str = "",
    names: tuple[str, ...] = ("drone", "rover"),
    outcomes: Sequence[str] = (),
) -> Figure:
    """Figure 9: the first ``trials`` episodes (at most W) in 3D; the first body of
    ``names`` solid, the others dashed; ``success`` (W,) marks each episode's end (a
    circle in the trial's colour, a black cross for a failure) and a label "T<i>" beside
    it. ``outcomes`` (one per episode, in words) name each trial in the legend ("T3:
    landed, touchdown error 0.02 m"); the title is ``title`` and which trials succeeded.
    The legend also explains the line styles and the end markers."""
    fig = new_figure(9.0, 5.5)
    ax = fig.add_subplot(projection="3d")
    drawn = min(trials, trace.shape[1])
    handles = []
    for w in range(drawn):
        path = episode_path(trace, in_episode, w)
        color = f"C{w % 10}"
        label = f"T{w + 1}" + (f": {outcomes[w]}" if w < len(outcomes) else "")
        handles += ax.plot(*path[:, 0].T, color=color, lw=1.5, label=label)
        for k in range(1, path.shape[1]):
            ax.plot(*path[:, k].T, color=color, lw=1.2, ls="--")
        end = path[-1, 0]
        ok = bool(success[w])
        ax.scatter(
            *end,
            color=color if ok else "black",
            marker="o" if ok else "X",
            s=40,
            edgecolors="black",
        )
        ax.text(*end, f" T{w + 1}", color=color, fontsize=7)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    handles.append(Line2D([], [], color="gray", lw=1.5, label=f"{names[0]} (solid)"))
    if len(names) > 1:
        others = ", ".join(names[1:])
        label = f"{others} (dashed, its trial's colour)"
        handles.append(Line2D([], [], color="gray", lw=1.2, ls="--", label=label))
    handles.append(_marker("o", f"{names[0]}'s end: success"))
    handles.append(_marker("X", f"{names[0]}'s end: failure", face="black"))
    fig.legend(handles=handles, fontsize=7, loc="outside right upper")
    ok = [f"T{w + 1}" for w in range(drawn) if success[w]]
    summary = f"success in {len(ok)} of {drawn} trials" + (f" ({', '.join(ok)})" if ok else "")
    ax.set_title(f"{title}: {summary}" if title else summary, fontsize=9)
    return fig
