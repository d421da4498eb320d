"""Trajectory figures from recorded positions (``EpisodeResults.trace``, (T, W, K, 3)).

Pursuit-evasion (Figure 5): per-axis position curves of the four drones over time above a
3D plot of one episode. Landing (Figure 9): several trials in 3D, drone solid, rover
dashed, an endpoint marker per trial (circle: landed, cross: failed).
"""

from __future__ import annotations

import numpy as np

from marlmpc.viz.figures import Figure, new_figure

PE_NAMES = ("evader 0", "evader 1", "pursuer 0", "pursuer 1")
PE_COLORS = ("tab:blue", "tab:cyan", "tab:red", "tab:orange")


def episode_path(trace: np.ndarray, in_episode: np.ndarray, world: int) -> np.ndarray:
    """(T_w, K, 3) positions of ``world``'s first episode."""
    return trace[in_episode[:, world], world]


def pursuit_figure(
    trace: np.ndarray, in_episode: np.ndarray, world: int = 0, dt: float = 0.02
) -> Figure:
    """Figure 5: x, y, z against time (three panels) and the 3D paths of one episode."""
    path = episode_path(trace, in_episode, world)
    t = np.arange(len(path)) * dt
    fig = new_figure(10.0, 7.5)
    grid = fig.add_gridspec(2, 3, height_ratios=(1.0, 1.6))
    for axis, name in enumerate("xyz"):
        ax = fig.add_subplot(grid[0, axis])
        for k, (label, color) in enumerate(zip(PE_NAMES, PE_COLORS, strict=True)):
            ax.plot(
                t, path[:, k, axis], color=color, label=label, lw=1.4, ls="-" if k < 2 else "--"
            )
        ax.set_xlabel("t [s]")
        ax.set_ylabel(f"{name} [m]")
        ax.grid(alpha=0.3)
        if axis == 0:
            ax.legend(fontsize=7)
    ax3 = fig.add_subplot(grid[1, :], projection="3d")
    for k, (label, color) in enumerate(zip(PE_NAMES, PE_COLORS, strict=True)):
        ax3.plot(*path[:, k].T, color=color, label=label, ls="-" if k < 2 else "--")
        ax3.scatter(*path[0, k], color=color, marker="o", s=18)
        ax3.scatter(*path[-1, k], color=color, marker="x", s=30)
    ax3.set_xlabel("x [m]")
    ax3.set_ylabel("y [m]")
    ax3.set_zlabel("z [m]")
    return fig


def landing_figure(
    trace: np.ndarray, in_episode: np.ndarray, landed: np.ndarray, trials: int = 5, title: str = ""
) -> Figure:
    """Figure 9: ``trials`` landing trials in 3D; trace entities are (drone, rover)."""
    fig = new_figure(6.5, 5.5)
    ax = fig.add_subplot(projection="3d")
    for w in range(min(trials, trace.shape[1])):
        path = episode_path(trace, in_episode, w)
        color = f"C{w}"
        ax.plot(*path[:, 0].T, color=color, lw=1.5, label=f"T{w + 1} drone")
        ax.plot(*path[:, 1].T, color=color, lw=1.2, ls="--")
        end = path[-1, 0]
        ok = bool(landed[w])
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
    ax.set_title(title or "drone (solid), rover (dashed); o landed, X failed", fontsize=9)
    ax.legend(fontsize=7, loc="upper left")
    return fig
