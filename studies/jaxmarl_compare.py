"""Our MAPPO against JaxMARL's on MPE simple spread: curves on shared axes and a table.

Inputs: our runs' ``metrics.csv`` (``marlmpc train jaxmarl_simple_spread --seed S``) and the
peer's CSVs from ``studies/jaxmarl_peer.py``. Returns are per agent and episode: ours as
logged (the mean over agents of each ended episode's return), the peer's divided by the 3
agents (its MPELogWrapper logs the return times the number of agents, "as per on-policy
codebase"). The final return of a seed is its mean over the last ``--tail`` env steps.

    python studies/jaxmarl_compare.py --ours runs/ss_s0 runs/ss_s1 runs/ss_s2 \
        (or docs/results/jaxmarl_simple_spread/ours_seed{0,1,2}.csv) \
        --peer docs/results/jaxmarl_simple_spread/peer_seed{0,1,2}.csv \
        --out docs/results/jaxmarl_simple_spread
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import numpy as np

N_AGENTS = 3


def _read(path: Path) -> list[dict]:
    with path.open() as f:
        return [{k: float(v) for k, v in row.items() if v != ""} for row in csv.DictReader(f)]


def ours(run: Path) -> tuple[np.ndarray, np.ndarray, float]:
    """(env steps, per-agent return, wall seconds of training) of one of our runs (its
    directory, or a CSV with its metrics.csv columns world_steps, iteration_s and
    episode_return)."""
    rows = _read(run if run.suffix == ".csv" else run / "metrics.csv")
    steps = np.array([r["world_steps"] for r in rows])
    ret = np.array([r["episode_return"] for r in rows])
    return steps, ret, float(sum(r["iteration_s"] for r in rows))


def peer(path: Path) -> tuple[np.ndarray, np.ndarray, float]:
    """(env steps after the update, per-agent return, wall seconds incl. compile)."""
    rows = _read(path)
    steps = np.array([r["env_steps"] for r in rows]) + (rows[1]["env_steps"] - rows[0]["env_steps"])
    ret = np.array([r["episode_return"] for r in rows]) / N_AGENTS
    return steps, ret, float(rows[-1]["wall_s"])


def binned(curves, edges: np.ndarray) -> np.ndarray:
    """(seeds, bins) mean return per env-step bin."""
    out = np.full((len(curves), len(edges) - 1), np.nan)
    for i, (steps, ret, _) in enumerate(curves):
        idx = np.digitize(steps, edges) - 1
        for b in range(len(edges) - 1):
            if np.any(idx == b):
                out[i, b] = ret[idx == b].mean()
    return out


def final(curve, tail: float) -> float:
    steps, ret, _ = curve
    return float(ret[steps > steps.max() - tail].mean())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--ours", type=Path, nargs="+", required=True)
    parser.add_argument("--peer", type=Path, nargs="+", required=True)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--tail", type=float, default=2e5, help="env steps of the final return")
    parser.add_argument("--bins", type=int, default=40)
    args = parser.parse_args()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sets = {
        "marlmpc MAPPO (MLP)": [ours(r) for r in args.ours],
        "JaxMARL MAPPO (GRU baseline)": [peer(p) for p in args.peer],
    }
    top = max(c[0].max() for cs in sets.values() for c in cs)
    edges = np.linspace(0, top, args.bins + 1)
    mid = 0.5 * (edges[1:] + edges[:-1])
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    table = {}
    for label, curves in sets.items():
        b = binned(curves, edges)
        mean = np.nanmean(b, 0)
        ax.plot(mid, mean, label=f"{label}, {len(curves)} seeds")
        ax.fill_between(mid, np.nanmin(b, 0), np.nanmax(b, 0), alpha=0.25)
        finals = [final(c, args.tail) for c in curves]
        walls = [c[2] for c in curves]
        table[label] = {
            "final_return_per_seed": finals,
            "final_mean": float(np.mean(finals)),
            "final_std": float(np.std(finals, ddof=1)) if len(finals) > 1 else 0.0,
            "final_min": float(np.min(finals)),
            "final_max": float(np.max(finals)),
            "wall_s_per_seed": walls,
            "env_steps": float(max(c[0].max() for c in curves)),
        }
    ax.set_xlabel("environment steps (world-steps)")
    ax.set_ylabel("mean episode return per agent")
    ax.set_title("MPE simple spread (3 agents), band: min-max over seeds")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    args.out.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out / "curves.png", dpi=120)
    (args.out / "summary.json").write_text(json.dumps(table, indent=2))
    for label, row in table.items():
        finals = ", ".join(f"{v:.2f}" for v in row["final_return_per_seed"])
        walls = ", ".join(f"{v:.0f}" for v in row["wall_s_per_seed"])
        print(
            f"{label}: final {row['final_mean']:.2f} +- {row['final_std']:.2f}"
            f" (seeds {finals}); wall s {walls}"
        )


if __name__ == "__main__":
    main()
