"""Trajectory figures from recorded positions (``EpisodeResults.trace``, (T, W, K, 3)),
in the two styles a task can ask for (``TaskOutcomes.figure``).

"episode" (the paper's Figure 5, pursuit-evasion): per-axis position curves of the K bodies
over time above a 3D plot of one episode. "trials" (Figure 9, landing): several episodes
in 3D, the first body solid, the others dashed, an endpoint marker per episode (circle:
success, cross: failure).
"""

from __future__ import annotations

import numpy as np

from marlmpc.viz.figures import Figure, new_figure

COLORS = ("tab:blue", "tab:cyan", "tab:red", "tab:orange", "tab:green", "tab:purple")


def episode_path(trace: np.ndarray, in_episode: np.ndarray, world: int) -> np.ndarray:
    """(T_w, K, 3) positions of ``world``'s first episode."""
    return trace[in_episode[:, world], world]


def episode_figure(
    trace: np.ndarray,
    in_episode: np.ndarray,
    names: tuple[str, ...],
    world: int = 0,
    dt: float = 0.02,
) -> Figure:
    """Figure 5: x, y, z against time (three panels) and the 3D paths of one episode;
    ``names`` label the K bodies (the second half dashed: pursuit-evasion's pursuers)."""
    path = episode_path(trace, in_episode, world)
    half = (len(names) + 1) // 2
    styles = [
        (name, COLORS[k % len(COLORS)], "-" if k < half else "--") for k, name in enumerate(names)
    ]
    t = np.arange(len(path)) * dt
    fig = new_figure(10.0, 7.5)
    grid = fig.add_gridspec(2, 3, height_ratios=(1.0, 1.6))
    for axis, name in enumerate("xyz"):
        ax = fig.add_subplot(grid[0, axis])
        for k, (label, color, ls) in enumerate(styles):
            ax.plot(t, path[:, k, axis], color=color, label=label, lw=1.4, ls=ls)
        ax.set_xlabel("t [s]")
        ax.set_ylabel(f"{name} [m]")
        ax.grid(alpha=0.3)
        if axis == 0:
            ax.legend(fontsize=7)
    ax3 = fig.add_subplot(grid[1, :], projection="3d")
    for k, (label, color, ls) in enumerate(styles):
        ax3.plot(*path[:, k].T, color=color, label=label, ls=ls)
        ax3.scatter(*path[0, k], color=color, marker="o", s=18)
        ax3.scatter(*path[-1, k], color=color, marker="x", s=30)
    ax3.set_xlabel("x [m]")
    ax3.set_ylabel("y [m]")
    ax3.set_zlabel("z [m]")
    return fig


def trials_figure(
    trace: np.ndarray,
    in_episode: np.ndarray,
    success: np.ndarray,
    trials: int = 5,
    title: str = "",
    names: tuple[str, ...] = ("drone", "rover"),
) -> Figure:
    """Figure 9: ``trials`` episodes in 3D; the first body of ``names`` solid, the others
    dashed; ``success`` (W,) marks each episode's end."""
    fig = new_figure(6.5, 5.5)
    ax = fig.add_subplot(projection="3d")
    for w in range(min(trials, trace.shape[1])):
        path = episode_path(trace, in_episode, w)
        color = f"C{w}"
        ax.plot(*path[:, 0].T, color=color, lw=1.5, label=f"T{w + 1} {names[0]}")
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
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    others = ", ".join(names[1:])
    legend = f"{names[0]} (solid)" + (f", {others} (dashed)" if others else "")
    ax.set_title(title or f"{legend}; o success, X failure", fontsize=9)
    ax.legend(fontsize=7, loc="upper left")
    return fig
