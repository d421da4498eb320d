"""Writing what the control loop flew: one ``.npz`` per episode (every tick's timing, the
policies' inputs and outputs, the backend's record) and a JSON summary (outcomes and
timing statistics).

``episode_<i>.npz`` arrays (T ticks; times in s from the first release):
``release_s``, ``start_s``, ``end_s`` (T,); ``compute_s`` (T, n_agents) each agent's policy
call; ``missed`` (T,) bool deadline misses; ``skipped`` (T,) releases dropped after a tick;
``obs/<agent>`` (T, obs_dim), ``mpc_x0/<agent>`` (T, nx), ``action/<agent>`` (T, act_dim) in
[-1, 1], ``command/<agent>`` (T, act_dim) physical; ``plant/<name>`` the backend's record
(sim: true positions ``drone_pos`` (T, M, 3) m, landing ``rover_pos`` (T, 2) m; cflib: the
measured kinematics and the setpoints sent).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from marlmpc.deploy.loop import Flight


def write_flight(path: Path, flight: Flight) -> Path:
    """Write ``flight``'s per-tick arrays to ``path`` (.npz)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **flight.arrays())
    return path


def write_summary(path: Path, summary: dict[str, Any]) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(summary, indent=2, default=_plain) + "\n")
    return path


def _plain(x: Any) -> Any:
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, Path):
        return str(x)
    raise TypeError(f"not JSON serializable: {type(x).__name__}")
