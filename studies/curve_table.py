"""Summaries of training curves from run directories' ``metrics.csv``: the world-step at
which each curriculum level was first reached, and the success rate (episodes pooled) per
block of world-steps.

    python studies/curve_table.py runs/pe_mpc runs/pe_mlp256_s0 [--block 655360]
    python studies/curve_table.py RUN ... --markdown   # one table: levels x runs
    python studies/curve_table.py RUN ... --profile    # per run and level: blocks, traces
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

from marlmpc.mappo.run import read_metrics
from marlmpc.viz.curves import level_blocks


def level_reached(rows: list[dict]) -> dict[int, int]:
    """{level: world-steps at which it was first trained}: the start of the first
    iteration at it, or the end of the iteration whose block promoted the run to it
    (``next_level``), so a run that stopped on reaching a level lists it."""
    out: dict[int, int] = {}
    for r in rows:
        start = int(r["world_steps"]) - int(r["world_steps"] / r["iteration"])
        out.setdefault(int(r["level"]), start)
        out.setdefault(int(r["next_level"]), int(r["world_steps"]))
    return out


def block_rates(rows: list[dict], block: int) -> list[tuple[int, float, int]]:
    """(block end in world-steps, success rate, episodes) per block of ``block`` steps."""
    out, landed, episodes, end = [], 0.0, 0.0, block
    for r in rows:
        landed += r["success_rate"] * r["episodes"]
        episodes += r["episodes"]
        if r["world_steps"] >= end:
            out.append((int(r["world_steps"]), landed / max(episodes, 1.0), int(episodes)))
            landed, episodes, end = 0.0, 0.0, end + block
    return out


PROFILE_TRACES = ("entropy", "approx_kl", "clip_fraction", "grad_norm", "episode_length")


def level_profile(rows: list[dict]) -> dict[int, dict]:
    """{level: {world_steps, blocks, trace means}} of one run.

    world_steps: world-steps trained at the level; blocks: the win rates of the curriculum
    blocks completed there (``marlmpc.viz.curves.level_blocks``); each trace in
    ``PROFILE_TRACES``: its mean over the level's iterations.
    """
    out: dict[int, dict] = {}
    prev_steps = 0
    for r in rows:
        stats = out.setdefault(
            int(r["level"]),
            {"world_steps": 0, "n": 0, **dict.fromkeys(PROFILE_TRACES, 0.0)},
        )
        stats["world_steps"] += int(r["world_steps"]) - prev_steps
        stats["n"] += 1
        for key in PROFILE_TRACES:
            stats[key] += float(r[key])
        prev_steps = int(r["world_steps"])
    for level, stats in out.items():
        for key in PROFILE_TRACES:
            stats[key] /= max(stats["n"], 1)
        stats["blocks"] = list(level_blocks(rows, level)[1])
    return out


def markdown_profile(runs: list[Path]) -> str:
    """Rows: run x level; the world-steps spent there, its blocks' win rates (count, median,
    best) and the trace means of ``level_profile``."""
    head = (
        "| run | level | world-steps there | blocks | median block | best block | "
        + " | ".join(PROFILE_TRACES)
        + " |"
    )
    lines = [head, "|---" * (6 + len(PROFILE_TRACES)) + "|"]
    for run in runs:
        for level, s in sorted(level_profile(read_metrics(run)).items()):
            blocks = sorted(s["blocks"])
            median = f"{statistics.median(blocks):.3f}" if blocks else "–"
            best = f"{blocks[-1]:.3f}" if blocks else "–"
            traces = " | ".join(f"{s[k]:.3g}" for k in PROFILE_TRACES)
            lines.append(
                f"| `{run.name}` | {level} | {s['world_steps'] / 1e6:.2f}M | {len(blocks)} |"
                f" {median} | {best} | {traces} |"
            )
    return "\n".join(lines)


def markdown_levels(runs: list[Path]) -> str:
    """Rows: runs (world-steps trained, last level); columns: the world-step at which each
    level from 2 on was first run, in millions ('–' if not reached)."""
    reached = {run: level_reached(read_metrics(run)) for run in runs}
    top = max(max(r) for r in reached.values())
    head = "| run | world-steps | " + " | ".join(f"L{k}" for k in range(2, top + 1)) + " |"
    lines = [head, "|---" * (top + 1) + "|"]
    for run, levels in reached.items():
        rows = read_metrics(run)
        cells = [f"{levels[k] / 1e6:.2f}M" if k in levels else "–" for k in range(2, top + 1)]
        steps = f"{int(rows[-1]['world_steps']) / 1e6:.2f}M"
        lines.append(f"| `{run.name}` | {steps} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--block", type=int, default=655_360)
    parser.add_argument("--markdown", action="store_true", help="levels as one Markdown table")
    parser.add_argument("--profile", action="store_true", help="per level: blocks and traces")
    args = parser.parse_args()
    if args.profile:
        print(markdown_profile(args.runs))
        return
    if args.markdown:
        print(markdown_levels(args.runs))
        return
    for run in args.runs:
        rows = read_metrics(run)
        last = rows[-1]
        reached = ", ".join(f"{k}: {v / 1e6:.2f}M" for k, v in sorted(level_reached(rows).items()))
        print(
            f"## {run.name}: {len(rows)} iterations, {int(last['world_steps']) / 1e6:.2f}M"
            f" world-steps, level {int(last['level'])}"
        )
        print(f"level first run at: {reached}")
        rates = "; ".join(
            f"{e / 1e6:.2f}M {rate:.2f} ({n})" for e, rate, n in block_rates(rows, args.block)
        )
        print(f"success rate per block (end, rate, episodes): {rates}")
        print()


if __name__ == "__main__":
    main()
