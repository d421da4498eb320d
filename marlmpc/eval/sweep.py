"""The paper's mass-robustness sweep (Figure 4): independent simulated masses for the two
evaders, 30.6 g to 50.6 g in 2 g steps, N episodes a cell, last curriculum level, no
randomization, deterministic actions. Only the simulator's mass changes: the actors (and
the MPC model inside an MPC actor) are exactly the trained ones, built with the nominal
mass of the run's config.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from marlmpc.envs import drone_world as dw
from marlmpc.envs.pursuit_evasion.outcomes import pursuit_summary
from marlmpc.eval.episodes import Controller, episode_runner, learned_controller
from marlmpc.eval.evaluate import episode_steps
from marlmpc.eval.outcomes import outcomes_for
from marlmpc.eval.runs import LoadedRun, eval_env, load_run

PAPER_MASSES_G = tuple(round(30.6 + 2.0 * i, 1) for i in range(11))
"""Evader masses of the paper's grid, g."""


def set_evader_masses(env: Any, obs: dict, state: Any, masses: jax.Array) -> tuple[dict, Any]:
    """Fresh pursuit-evasion ``state`` with the evaders' simulated masses set to ``masses``
    (W, 2) kg; positions, pursuers and inertia unchanged, rotors at the new hover rpm (as
    the env's own ``evader_mass`` override does). Observations do not depend on mass."""
    sim = state.sim
    mass = dw.mass(sim).at[:, :2].set(jnp.asarray(masses, jnp.float32))
    inertia = jnp.diagonal(sim.params.J, axis1=-2, axis2=-1)
    everywhere = jnp.ones((env.n_worlds,), bool)
    sim = env.world.reset(sim, everywhere, dw.position(sim), mass, inertia)
    return obs, state.replace(sim=sim)


def sweep_runner(
    env: Any, controller: Controller, steps: int | None = None, trace: Any = None
) -> Callable[[Any, jax.Array, jax.Array], Any]:
    """Jitted ``run(params, key, masses (W, 2) kg) -> EpisodeResults`` (compiled once);
    ``steps`` defaults to a full episode, ``trace`` as in ``episode_runner``."""
    return episode_runner(
        env,
        controller,
        pursuit_summary,
        episode_steps(env) if steps is None else steps,
        prepare=lambda obs, state, m: set_evader_masses(env, obs, state, m),
        trace=trace,
    )


def mass_sweep(
    run: LoadedRun | Path,
    episodes: int = 1000,
    masses_g: tuple[float, ...] = PAPER_MASSES_G,
    level: int | None = None,
    seed: int = 0,
    progress: Callable[[int, int, float], None] | None = None,
) -> dict[str, Any]:
    """Evader win rate on the (evader 0 mass, evader 1 mass) grid.

    Args:
        level: curriculum level (default: the env's last level).
        progress: called as ``progress(cell, n_cells, seconds_so_far)`` after every cell.

    Returns:
        JSON-ready {run, masses_g, episodes, level, seed, win_rate[i][j] (evader 0 at
        masses_g[i], evader 1 at masses_g[j]), pursuer_win_rate, timeout_rate, seconds}.
    """
    if not isinstance(run, LoadedRun):
        run = load_run(Path(run))
    if not outcomes_for(run.config.env).mass_sweep:
        raise ValueError(f"the mass sweep is defined for pursuit_evasion, not {run.config.env}")
    if episodes < 1:
        raise ValueError(f"episodes must be positive, got {episodes}")
    probe = eval_env(run.config, 1, 1)
    level = probe.n_levels if level is None else level
    env = eval_env(run.config, episodes, level, randomize=False)
    runner = sweep_runner(env, learned_controller(env, run.learners))
    key = jax.random.key(seed)  # the same spawns in every cell: differences come from mass
    k = len(masses_g)
    grids = {name: np.zeros((k, k)) for name in ("evader_win", "pursuer_win", "timeout")}
    start = time.perf_counter()
    for i, m0 in enumerate(masses_g):
        for j, m1 in enumerate(masses_g):
            masses = jnp.broadcast_to(jnp.asarray([m0, m1], jnp.float32) * 1e-3, (episodes, 2))
            finals = jax.device_get(runner(run.params, key, masses).finals)
            for name, grid in grids.items():
                grid[i, j] = float(np.mean(finals[name]))
            if progress is not None:
                progress(i * k + j + 1, k * k, time.perf_counter() - start)
    return {
        "run": str(run.run_dir),
        "masses_g": list(masses_g),
        "episodes": episodes,
        "level": level,
        "seed": seed,
        "win_rate": grids["evader_win"].tolist(),
        "pursuer_win_rate": grids["pursuer_win"].tolist(),
        "timeout_rate": grids["timeout"].tolist(),
        "seconds": time.perf_counter() - start,
    }


def write_sweep(result: dict[str, Any], out_dir: Path) -> tuple[Path, Path]:
    """Write ``mass_sweep.json`` and ``mass_sweep.csv`` (one row per cell) to ``out_dir``."""
    import json

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    json_path = out_dir / "mass_sweep.json"
    json_path.write_text(json.dumps(result, indent=2))
    csv_path = out_dir / "mass_sweep.csv"
    lines = [
        "mass_evader_0_g,mass_evader_1_g,episodes,evader_win_rate,pursuer_win_rate,timeout_rate"
    ]
    masses = result["masses_g"]
    for i, m0 in enumerate(masses):
        for j, m1 in enumerate(masses):
            lines.append(
                f"{m0},{m1},{result['episodes']},{result['win_rate'][i][j]:.4f},"
                f"{result['pursuer_win_rate'][i][j]:.4f},{result['timeout_rate'][i][j]:.4f}"
            )
    csv_path.write_text("\n".join(lines) + "\n")
    return json_path, csv_path


def read_sweep(path: Path) -> dict[str, Any]:
    """A sweep result from ``mass_sweep.json`` (or a directory holding one)."""
    import json

    path = Path(path)
    if path.is_dir():
        path = path / "mass_sweep.json"
    if not path.exists():
        raise FileNotFoundError(f"no sweep result at {path}: run marlmpc sweep-mass first")
    return json.loads(path.read_text())
