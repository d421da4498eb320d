"""What a pursuit-evasion evaluation episode is summarized by, its outcome table, and the
bodies that figures and videos draw (the task's ``TaskOutcomes``, ``task.py``).

Per first episode: evader win (and, of those, free wins: the pursuers spawned inside their
collision distance and collided on the first step), pursuer win, timeout, and how many
drones died of which cause. The env reports causes only through its Table 1 reward terms,
each ``coefficient * events / n_pairs`` (an event is one drone, or one colliding pair); the
counts are recovered exactly from them. ``pursuit_episodes`` gives the same per episode,
with its outcome in words.
"""

from __future__ import annotations

from typing import Any

import jax.numpy as jnp
import numpy as np

from marlmpc.envs import drone_world as dw

# Pursuit-evasion death causes: summary name -> (reward term, config coefficient field,
# drones lost per rewarded event: collisions are rewarded once per pair).
_PE_CAUSES = {
    "captures": ("capture", "capture_reward", 1),
    "evader_collisions": ("evader_collision", "evader_collision_reward", 2),
    "pursuer_collisions": ("pursuer_collision", "pursuer_collision_reward", 2),
    "boundary": ("boundary", "boundary_reward", 1),
}


def pursuit_summary(env: Any, infos: dict) -> tuple[dict, dict]:
    """Per-step (sums, finals) of pursuit-evasion: death counts summed, outcome kept."""
    cfg = env.cfg
    sums = {}
    for name, (term, coef_field, drones) in _PE_CAUSES.items():
        coef = getattr(cfg, coef_field)
        if coef == 0:
            raise ValueError(f"cannot count {name}: the env's {coef_field} is 0")
        count = infos["reward_terms"][term] * cfg.n_pairs / coef
        sums[name] = drones * jnp.round(count).astype(jnp.int32)
    finals = {
        "evader_win": infos["evader_win"],
        "free_win": infos["free_win"],
        "pursuer_win": infos["pursuer_win"],
        "timeout": infos["truncated"],
        "length": infos["episode_length"],
        "episode_return": infos["episode_return"][env.agents[0]],
    }
    return sums, finals


def pursuit_table(sums: dict, finals: dict) -> dict[str, float]:
    """Counts and rates over the evaluated episodes (numpy inputs of shape (W,))."""
    n = len(finals["evader_win"])
    out: dict[str, float] = {"episodes": n}
    for k in ("evader_win", "free_win", "pursuer_win", "timeout"):
        out[k] = int(np.sum(finals[k]))
        out[f"{k}_rate"] = out[k] / n
    for k in _PE_CAUSES:
        out[k] = int(np.sum(sums[k]))
    out["mean_length"] = float(np.mean(finals["length"]))
    out["mean_return"] = float(np.mean(finals["episode_return"]))
    return out


OUTCOMES = ("evader_win", "pursuer_win", "timeout")
"""Per-episode outcome names, in the order the flags are read."""


def describe_episode(row: dict) -> str:
    """An episode's outcome in words, with what happened in it: "evaders win (pursuers
    collided)", "evaders win (pursuers collided at spawn)", "pursuers win (2 evaders
    captured)", "timeout (nobody lost)"."""
    outcome = {"evader_win": "evaders win", "pursuer_win": "pursuers win"}.get(
        row["outcome"], row["outcome"]
    )
    plural = lambda n, word: f"{n} {word}{'s' if n != 1 else ''}"  # noqa: E731
    events = []
    if row["pursuer_collisions"]:
        events.append("pursuers collided" + (" at spawn" if row["free_win"] else ""))
    if row["captures"]:
        events.append(f"{plural(row['captures'], 'evader')} captured")
    if row["evader_collisions"]:
        events.append("evaders collided")
    if row["boundary"]:
        events.append(f"{plural(row['boundary'], 'evader')} out of bounds")
    return f"{outcome} ({', '.join(events) or 'nobody lost'})"


def pursuit_episodes(sums: dict, finals: dict) -> list[dict[str, Any]]:
    """One JSON-ready row per episode (numpy (W,) inputs): ``episode`` (1-based),
    ``outcome`` (one of ``OUTCOMES``), ``free_win``, ``length`` (steps), ``return`` (the
    evaders' shared episode return), the drones lost per cause (``captures``,
    ``evader_collisions``, ``pursuer_collisions``: drones, ``boundary``) and
    ``description`` (``describe_episode``)."""
    rows = []
    for i in range(len(finals["evader_win"])):
        outcome = next((k for k in OUTCOMES[:2] if finals[k][i]), "timeout")
        row: dict[str, Any] = {
            "episode": i + 1,
            "outcome": outcome,
            "free_win": bool(finals["free_win"][i]),
            "length": int(finals["length"][i]),
            "return": float(finals["episode_return"][i]),
            **{k: int(sums[k][i]) for k in _PE_CAUSES},
        }
        row["description"] = describe_episode(row)
        rows.append(row)
    return rows


def format_pursuit_table(title: str, table: dict, max_rows: int = 0) -> str:
    """Outcome counts of pursuit-evasion as a Markdown table (``max_rows``: unused, the
    table has no per-episode rows)."""
    del max_rows
    n = table["episodes"]
    rows = [
        ("Evader win", f"{table['evader_win']}/{n} ({100 * table['evader_win_rate']:.1f}%)"),
        (
            "of which free at spawn",
            f"{table['free_win']}/{n} ({100 * table['free_win_rate']:.1f}%)",
        ),
        ("Pursuer win", f"{table['pursuer_win']}/{n} ({100 * table['pursuer_win_rate']:.1f}%)"),
        ("Timeout", f"{table['timeout']}/{n} ({100 * table['timeout_rate']:.1f}%)"),
        ("Evaders captured", str(table["captures"])),
        ("Evaders lost to teammate collision", str(table["evader_collisions"])),
        ("Pursuers lost to teammate collision", str(table["pursuer_collisions"])),
        ("Evaders out of bounds / ground", str(table["boundary"])),
        ("Mean episode length [steps]", f"{table['mean_length']:.1f}"),
    ]
    lines = [f"**{title}**", "", "| Outcome | Count |", "|---|---|"]
    lines += [f"| {k} | {v} |" for k, v in rows]
    return "\n".join(lines)


def positions(state: Any) -> Any:
    """(W, 4, 3) world positions [m] of e0, e1, p0, p1."""
    return dw.position(state.sim)


def poses(state: Any) -> Any:
    """(W, 4, 7) [position m, quaternion x y z w] of e0, e1, p0, p1."""
    return jnp.concatenate([dw.position(state.sim), state.sim.states.quat], axis=-1)
