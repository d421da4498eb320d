"""Mass-sweep heatmaps: one run's evader win rate over the two evaders' masses, and the
paper's Figure 4 comparison (A, B and A - B on a diverging scale, red where A is better)."""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.colors import TwoSlopeNorm

from marlmpc.viz.figures import Figure, new_figure


def _panel(ax, fig, masses, grid, title, cmap, norm=None, vmin=None, vmax=None, label=""):
    m = np.asarray(masses, float)
    step = (m[1] - m[0]) if len(m) > 1 else 1.0
    edges = np.concatenate([m - step / 2, [m[-1] + step / 2]])
    # grid[i][j]: evader 0 at masses[i] (y axis), evader 1 at masses[j] (x axis).
    mesh = ax.pcolormesh(edges, edges, np.asarray(grid), cmap=cmap, norm=norm, vmin=vmin, vmax=vmax)
    ticks = m[:: max(1, -(-len(m) // 6))]  # at most 6 labels
    ax.set_xticks(ticks)
    ax.set_yticks(ticks)
    ax.set_xlabel("evader 1 mass [g]")
    ax.set_ylabel("evader 0 mass [g]")
    ax.set_title(title, fontsize=10)
    ax.set_aspect("equal")
    fig.colorbar(mesh, ax=ax, shrink=0.8, label=label)


def sweep_figure(result: dict[str, Any], title: str = "evader win rate") -> Figure:
    """One heatmap of ``result["win_rate"]`` (a ``mass_sweep`` result)."""
    fig = new_figure(4.6, 4.0)
    ax = fig.subplots()
    _panel(
        ax,
        fig,
        result["masses_g"],
        result["win_rate"],
        title,
        "viridis",
        vmin=0,
        vmax=1,
        label="win rate",
    )
    return fig


def compare_figure(a: dict[str, Any], b: dict[str, Any], label_a: str, label_b: str) -> Figure:
    """Figure 4: panels A, B (win rate, shared 0..1 scale) and A - B (diverging, centred 0).

    Raises:
        ValueError: the two sweeps were run on different mass grids.
    """
    if list(a["masses_g"]) != list(b["masses_g"]):
        raise ValueError(f"sweeps use different mass grids: {a['masses_g']} vs {b['masses_g']}")
    wa, wb = np.asarray(a["win_rate"]), np.asarray(b["win_rate"])
    diff = wa - wb
    span = max(float(np.abs(diff).max()), 1e-3)
    fig = new_figure(13.0, 4.0)
    axes = fig.subplots(1, 3)
    m = a["masses_g"]
    _panel(axes[0], fig, m, wa, label_a, "viridis", vmin=0, vmax=1, label="win rate")
    _panel(axes[1], fig, m, wb, label_b, "viridis", vmin=0, vmax=1, label="win rate")
    norm = TwoSlopeNorm(vcenter=0.0, vmin=-span, vmax=span)
    _panel(
        axes[2],
        fig,
        m,
        diff,
        f"{label_a} − {label_b}",
        "RdBu_r",
        norm=norm,
        label="win-rate difference",
    )
    return fig
