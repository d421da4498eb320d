"""What an evaluation episode is summarized by, per environment, and the result tables.

Pursuit-evasion (per first episode): evader win (and, of those, free wins: the pursuers
spawned inside their collision distance and collided on the first step), pursuer win,
timeout, and how many drones died of which cause. The env reports causes only through its
Table 1 reward terms, each ``coefficient * events / n_pairs`` (an event is one drone, or one
colliding pair); the counts are recovered exactly from them.
Landing: landed / crashed / out of bounds / timeout, the crashes by cause
(``marlmpc.envs.landing.events.CRASH_CAUSES``) and the drone's offset from the pad centre
at the end of the episode (Delta x, Delta y, d: mean and std), as in the paper's Table 5.
"""

from __future__ import annotations

from typing import Any

import jax.numpy as jnp
import numpy as np

from marlmpc.envs.landing.events import CRASH_CAUSES

# Pursuit-evasion death causes: summary name -> (reward term, config coefficient field,
# drones lost per rewarded event: collisions are rewarded once per pair).
_PE_CAUSES = {
    "captures": ("capture", "capture_reward", 1),
    "evader_collisions": ("evader_collision", "evader_collision_reward", 2),
    "pursuer_collisions": ("pursuer_collision", "pursuer_collision_reward", 2),
    "boundary": ("boundary", "boundary_reward", 1),
}
# Columns of the landing env's critic state (marlmpc.envs.landing.observations).
_LANDING_DXY = slice(19, 21)
_LANDING_D = 22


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


def landing_summary(env: Any, infos: dict) -> tuple[dict, dict]:
    """Per-step (sums, finals) of the landing task: events and the final pad offset."""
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
    }
    return {"rover_at_edge_steps": ev["rover_at_edge"].astype(jnp.int32)}, finals


SUMMARIES = {"pursuit_evasion": pursuit_summary, "rover_landing": landing_summary}


class NoEvaluation(LookupError):
    """The env has no outcome table (only the paper's two tasks have one)."""


def summary_for(env_name: str):
    """The step summary of a registered env; raises NoEvaluation naming the supported ones."""
    if env_name not in SUMMARIES:
        known = ", ".join(SUMMARIES)
        raise NoEvaluation(f"no evaluation of env {env_name!r} (its outcomes); known: {known}")
    return SUMMARIES[env_name]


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


def landing_table(finals: dict) -> dict[str, Any]:
    """Landing rate, crashes by cause, pad offsets and per-trial rows (Table 5) from numpy
    (W,) arrays. ``crash_causes`` counts each crash once, by its primary cause;
    ``crash_criteria`` counts every cause a crash had (a crash can fail several)."""
    n = len(finals["landed"])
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


def format_pursuit_table(title: str, table: dict) -> str:
    """Outcome counts of pursuit-evasion as a Markdown table."""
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
