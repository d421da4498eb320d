"""Shared matplotlib set-up: the Agg backend (no display), figure saving."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402


def new_figure(width: float, height: float) -> Figure:
    """A figure of ``width`` x ``height`` inches not tracked by pyplot's state machine."""
    return Figure(figsize=(width, height), layout="constrained")


def save(fig: Figure, path: Path, dpi: int = 110) -> Path:
    """Write ``fig`` to ``path`` (PNG by suffix), creating folders; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    return path


__all__ = ["Figure", "new_figure", "plt", "save"]
