"""What a landing evaluation episode is summarized by, its result table (the paper's
Table 5), and the bodies that figures and videos draw (the task's ``TaskOutcomes``,
``task.py``).

Landed / crashed / out of bounds / timeout, the crashes by cause
(``marlmpc.envs.landing.events.CRASH_CAUSES``) and the drone's offset from the pad centre
at the end of the episode (Delta x, Delta y, d: mean and std); per trial, its outcome in
words (``landing_episodes``).
"""

from __future__ import annotations

from typing import Any

import jax.numpy as jnp
import numpy as np

from marlmpc.envs import drone_world as dw
from marlmpc.envs.landing.events import CRASH_CAUSES

# Columns of the landing env's critic state (marlmpc.envs.landing.observations).
_LANDING_DXY = slice(19, 21)
_LANDING_D = 22


def landing_summary(env: Any, infos: dict) -> tuple[dict, dict]:
    """Per-step (sums, finals) of the landing task: events, the final pad offset and each
    agent's episode return (``<agent>_return``)."""
    del env
    ev, final = infos["events"], infos["final_global_state"]
    finals = {
        "landed": ev["landed"],
        "crashed": ev["crashed"],
        "out_of_bounds": ev["out_of_bounds"],
        "timeout": infos["truncated"],
        "length": infos["episode_length"],
        "dx": final[:, _LANDING_DXY][:, 0],
        "dy": final[:, _LANDING_DXY][:, 1],
        "d": final[:, _LANDING_D],
        "crash_causes": ev["crash_causes"],
        **{f"{agent}_return": ret for agent, ret in infos["episode_return"].items()},
    }
    return {"rover_at_edge_steps": ev["rover_at_edge"].astype(jnp.int32)}, finals


def primary_cause(mask: int) -> str | None:
    """The first cause in ``CRASH_CAUSES`` order set in a crash's bit ``mask`` (None if 0)."""
    for i, name in enumerate(CRASH_CAUSES):
        if mask >> i & 1:
            return name
    return None


def _spread(finals: dict, where: np.ndarray) -> dict[str, dict[str, float]] | None:
    """{dx, dy, d: {mean, std}} (m) over the trials selected by ``where``; None if none."""
    if not np.any(where):
        return None
    return {
        k: {"mean": float(np.mean(finals[k][where])), "std": float(np.std(finals[k][where]))}
        for k in ("dx", "dy", "d")
    }


def _results(finals: dict) -> tuple[np.ndarray, list[str | None]]:
    """Each trial's Table 5 result ("Success", "Crash", "Out of bounds", "Timeout"), (W,),
    and its crash's primary cause (None if it did not crash)."""
    result = np.where(
        finals["landed"],
        "Success",
        np.where(
            finals["crashed"],
            "Crash",
            np.where(finals["out_of_bounds"], "Out of bounds", "Timeout"),
        ),
    )
    masks = np.asarray(finals["crash_causes"]).astype(int)
    crashed = np.asarray(finals["crashed"], bool)
    causes = [primary_cause(int(m)) if c else None for m, c in zip(masks, crashed, strict=True)]
    return result, causes


def landing_table(sums: dict, finals: dict) -> dict[str, Any]:
    """Landing rate, crashes by cause, pad offsets and per-trial rows (Table 5) from numpy
    (W,) arrays. ``crash_causes`` counts each crash once, by its primary cause;
    ``crash_criteria`` counts every cause a crash had (a crash can fail several);
    ``sums`` (the rover's steps at the edge of its area) are not in the table."""
    del sums
    n = len(finals["landed"])
    result, causes = _results(finals)
    masks = np.asarray(finals["crash_causes"]).astype(int)
    crashed = np.asarray(finals["crashed"], bool)
    trials = [
        {
            "trial": i + 1,
            "result": str(result[i]),
            "cause": causes[i],
            "dx": float(finals["dx"][i]),
            "dy": float(finals["dy"][i]),
            "d": float(finals["d"][i]),
        }
        for i in range(n)
    ]
    landed_at = np.asarray(finals["landed"], bool)
    landed = int(np.sum(landed_at))
    return {
        "episodes": n,
        "landed": landed,
        "landing_rate": landed / n,
        "crashed": int(np.sum(crashed)),
        "out_of_bounds": int(np.sum(finals["out_of_bounds"])),
        "timeout": int(np.sum(finals["timeout"])),
        "crash_causes": {k: causes.count(k) for k in CRASH_CAUSES},
        "crash_criteria": {
            k: int(np.sum(crashed & (masks >> i & 1).astype(bool)))
            for i, k in enumerate(CRASH_CAUSES)
        },
        "mean_error": float(np.mean(finals["d"])),
        "mean_error_landed": float(np.mean(finals["d"][landed_at])) if landed else None,
        "offsets": _spread(finals, np.ones(n, bool)),
        "offsets_landed": _spread(finals, landed_at),
        "trials": trials,
    }


OUTCOME_NAMES = {
    "Success": "landed",
    "Crash": "crashed",
    "Out of bounds": "out_of_bounds",
    "Timeout": "timeout",
}
"""Per-episode outcome name of each Table 5 result."""


def describe_trial(row: dict) -> str:
    """A trial's outcome in words: "landed, touchdown error 0.02 m", "crashed (fast
    descent), 0.31 m from the pad", "out of bounds", "timeout, 0.80 m from the pad"."""
    outcome = row["outcome"]
    if outcome == "landed":
        return f"landed, touchdown error {row['d']:.2f} m"
    if outcome == "out_of_bounds":
        return "out of bounds"
    cause = f" ({row['crash_cause'].replace('_', ' ')})" if row.get("crash_cause") else ""
    return f"{outcome}{cause}, {row['d']:.2f} m from the pad"


def landing_episodes(sums: dict, finals: dict) -> list[dict[str, Any]]:
    """One JSON-ready row per trial (numpy (W,) inputs): ``episode`` (1-based, the table's
    trial), ``outcome`` ("landed", "crashed", "out_of_bounds", "timeout"), ``crash_cause``
    (primary) and ``crash_criteria`` (every cause) of a crash, ``length`` (steps), each
    agent's ``<agent>_return``, the final pad offset ``dx``, ``dy``, ``d`` (m),
    ``touchdown_error`` (m; d of a landed trial, else None) and ``description``
    (``describe_trial``)."""
    del sums
    result, causes = _results(finals)
    masks = np.asarray(finals["crash_causes"]).astype(int)
    returns = sorted(k for k in finals if k.endswith("_return"))
    rows = []
    for i, (res, cause, mask) in enumerate(zip(result, causes, masks, strict=True)):
        landed = bool(finals["landed"][i])
        row: dict[str, Any] = {
            "episode": i + 1,
            "outcome": OUTCOME_NAMES[str(res)],
            "crash_cause": cause,
            "crash_criteria": [k for j, k in enumerate(CRASH_CAUSES) if cause and mask >> j & 1],
            "length": int(finals["length"][i]),
            **{k: float(finals[k][i]) for k in returns},
            **{k: float(finals[k][i]) for k in ("dx", "dy", "d")},
            "touchdown_error": float(finals["d"][i]) if landed else None,
        }
        row["description"] = describe_trial(row)
        rows.append(row)
    return rows


def format_landing_table(title: str, table: dict, max_rows: int = 5) -> str:
    """The paper's Table 5 block as Markdown: a header line, then Trial | Result | dx | dy | d."""
    n, landed = table["episodes"], table["landed"]
    head = (
        f"**{title}** (Success Rate: {landed}/{n}, {100 * table['landing_rate']:.0f}%,"
        f" Mean Error: {table['mean_error']:.3f} m)"
    )
    lines = [head, ""]
    for label, key in (("all trials", "offsets"), ("landed", "offsets_landed")):
        spread = table.get(key)
        if spread:
            cells = ", ".join(
                f"{name} {spread[k]['mean']:.3f} ± {spread[k]['std']:.3f}"
                for name, k in (("Δx", "dx"), ("Δy", "dy"), ("d", "d"))
            )
            lines.append(f"- Offset at the end, {label} (mean ± std, m): {cells}")
    causes = {k: v for k, v in table.get("crash_causes", {}).items() if v}
    if causes:
        named = ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in causes.items())
        lines.append(f"- Crashes by primary cause: {named}")
    if len(lines) > 2:
        lines.append("")
    lines += ["| Trial | Result | Δx [m] | Δy [m] | d [m] |", "|---|---|---|---|---|"]
    for row in table["trials"][:max_rows]:
        result = row["result"] + (
            f" ({row['cause'].replace('_', ' ')})" if row.get("cause") else ""
        )
        lines.append(
            f"| T{row['trial']} | {result} | {row['dx']:.3f} | {row['dy']:.3f} | {row['d']:.3f} |"
        )
    if n > max_rows:
        lines.append(f"| … | {n - max_rows} more trials in the JSON | | | |")
    return "\n".join(lines)


def positions(state: Any) -> Any:
    """(W, 2, 3) world positions [m] of the drone and the rover (on the floor, z = 0)."""
    pos = dw.position(state.sim)[:, 0]
    floor = jnp.zeros(pos.shape[:1] + (1,), pos.dtype)
    return jnp.stack([pos, jnp.concatenate([state.rover.pos, floor], -1)], axis=1)


def poses(state: Any) -> Any:
    """(W, 2, 7) [position m, quaternion x y z w] of the drone and the rover (on the floor,
    z = 0; its heading as a yaw quaternion)."""
    drone = jnp.concatenate([dw.position(state.sim), state.sim.states.quat], axis=-1)[:, 0]
    half = state.rover.heading / 2
    zeros = jnp.zeros_like(half)
    quat = jnp.stack([zeros, zeros, jnp.sin(half), jnp.cos(half)], -1)
    rover = jnp.concatenate([state.rover.pos, zeros[:, None], quat], -1)
    return jnp.stack([drone, rover], axis=1)
