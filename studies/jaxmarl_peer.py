"""Run JaxMARL's own MAPPO baseline (``baselines/MAPPO/mappo_rnn_mpe.py``) unchanged and
record its learning curve: one CSV row per update (env steps, mean return, wall seconds).

The script is run from a checkout of the JaxMARL repository (outside this package) with
hydra overrides on its command line, as its README runs it; the only thing added is a
recorder behind ``wandb.log``, the script's one output channel (its config sets
``WANDB_MODE: disabled``). Needs the peer's dependencies, which marlmpc does not:

    python -m venv --system-site-packages /tmp/peer
    /tmp/peer/bin/pip install "jaxmarl[algs]==0.2.0"
    git --git-dir=<mirror of FLAIROx/JaxMARL> archive HEAD baselines/MAPPO | tar -x -C /tmp/JaxMARL
    /tmp/peer/bin/python studies/jaxmarl_peer.py --repo /tmp/JaxMARL --seed 0 \
        --out docs/results/jaxmarl_simple_spread/peer_seed0.csv TOTAL_TIMESTEPS=2e6

Trailing ``KEY=VALUE`` arguments are passed to the script as hydra overrides.
"""

from __future__ import annotations

import argparse
import csv
import runpy
import sys
import tempfile
import time
from pathlib import Path

SCRIPT = Path("baselines/MAPPO/mappo_rnn_mpe.py")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repo", type=Path, required=True, help="JaxMARL checkout")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, required=True, help="CSV of the learning curve")
    parser.add_argument("overrides", nargs="*", help="hydra overrides, KEY=VALUE")
    args = parser.parse_args()
    script = args.repo / SCRIPT
    if not script.is_file():
        sys.exit(f"{script} not found: --repo must be a JaxMARL checkout")
    args.out.parent.mkdir(parents=True, exist_ok=True)

    import wandb

    rows: list[dict] = []
    start = time.perf_counter()
    real_init = wandb.init

    def record(metrics: dict, *_, **__) -> None:
        rows.append(
            {
                "env_steps": int(metrics["env_step"]),
                "episode_return": float(metrics["returns"]),
                "entropy": float(metrics["entropy"]),
                "wall_s": time.perf_counter() - start,
            }
        )

    def init(*a, **kw):
        run = real_init(*a, **kw)
        wandb.log = record  # the script calls the module's log from its io_callback
        return run

    wandb.init = init
    hydra_dir = Path(tempfile.mkdtemp(prefix="jaxmarl_peer_hydra_"))  # its logs, not ours
    sys.argv = [
        str(script),
        f"SEED={args.seed}",
        f"hydra.run.dir={hydra_dir.resolve()}",
        *args.overrides,
    ]
    runpy.run_path(str(script), run_name="__main__")
    total = time.perf_counter() - start
    with args.out.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    print(f"{len(rows)} updates, {rows[-1]['env_steps']} env steps, {total:.1f} s -> {args.out}")


if __name__ == "__main__":
    main()
