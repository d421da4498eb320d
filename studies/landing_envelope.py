"""How the landing drone's sink envelope (``marlmpc.envs.landing.constraints``) trades hard
touchdowns for landings: a landing run evaluated with its "safe" set switched on at several
(v_0 fraction, k_v) pairs, without retraining, on the same seeded trials.

The envelope is -v_z <= v_0 + k_v max(z - z_c, 0) with v_0 a fraction of the tightest
level's touchdown limit (``SINK_FRACTION``, ``SINK_GAIN``). Each pair rebuilds the run's
environment with the module's two constants set to it (the set is built from them when the
environment is made), so the actors and parameters are the run's own.

Run: ``python studies/landing_envelope.py RUN [--pairs 0.8,1.5 0.2,1.0 --episodes 64
--level 6 --seed 1 --transfer [--only latency_steps ...] --json OUT]``; ``--only`` keeps
just the named errors of the transfer world (``TransferConfig`` fields; the rest zero, no
estimator unless named).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import tempfile
from pathlib import Path

import yaml

import marlmpc.envs.landing.constraints as envelope
from marlmpc.envs.landing.transfer import NONE, TransferConfig
from marlmpc.eval.evaluate import evaluate_run
from marlmpc.eval.runs import load_run


def with_safe_set(run_dir: Path, out: Path) -> Path:
    """A copy of ``run_dir``'s config and checkpoint in ``out`` with
    ``actor.mpc_constraints: safe``."""
    out.mkdir(parents=True, exist_ok=True)
    config = yaml.safe_load((run_dir / "config.yaml").read_text())
    config["actor"]["mpc_constraints"] = "safe"
    (out / "config.yaml").write_text(yaml.safe_dump(config, sort_keys=False))
    for f in run_dir.iterdir():
        if f.name.startswith("checkpoint") or f.name == "metrics.csv":
            (out / f.name).write_bytes(f.read_bytes())
    return out


def transfer_world(args) -> TransferConfig | bool:
    """The evaluation's world: False (nominal), True (``TransferConfig()``) or the default
    world's errors named in ``--only``, the others zero."""
    if not args.only:
        return args.transfer
    full = TransferConfig()
    unknown = [f for f in args.only if f not in {x.name for x in dataclasses.fields(full)}]
    if unknown:
        raise SystemExit(f"--only: not TransferConfig fields: {unknown}")
    return dataclasses.replace(NONE, **{f: getattr(full, f) for f in args.only})


def evaluate_pair(run_dir: Path, fraction: float, gain: float, args) -> dict:
    """Landing counts of ``run_dir`` with the envelope (``fraction``, ``gain``)."""
    old = envelope.SINK_FRACTION, envelope.SINK_GAIN
    envelope.SINK_FRACTION, envelope.SINK_GAIN = fraction, gain
    try:
        report, _ = evaluate_run(
            load_run(run_dir), args.episodes, args.level, args.seed, transfer=transfer_world(args)
        )
    finally:
        envelope.SINK_FRACTION, envelope.SINK_GAIN = old
    table = report["table"]
    return {
        "sink_fraction": fraction,
        "sink_gain": gain,
        "landed": table["landed"],
        "crash_causes": {k: v for k, v in table["crash_causes"].items() if v},
        "timeout": table["timeout"],
        "out_of_bounds": table["out_of_bounds"],
        "mpc": report.get("mpc"),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run", type=Path, help="a landing run directory with an MPC drone")
    parser.add_argument("--pairs", nargs="+", default=["0.8,1.5", "0.3,1.5", "0.2,1.0"])
    parser.add_argument("--episodes", type=int, default=64)
    parser.add_argument("--level", type=int, default=6)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--transfer", action="store_true", help="the transfer world")
    parser.add_argument("--only", nargs="+", default=None, help="TransferConfig fields to keep")
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    pairs = [tuple(float(v) for v in p.split(",")) for p in args.pairs]
    if any(len(p) != 2 for p in pairs):
        parser.error("each of --pairs is FRACTION,GAIN")
    with tempfile.TemporaryDirectory() as tmp:
        run_dir = with_safe_set(args.run, Path(tmp) / args.run.name)
        rows = [evaluate_pair(run_dir, f, g, args) for f, g in pairs]
    for row in rows:
        print(json.dumps(row))
    if args.json is not None:
        record = {
            "run": str(args.run),
            "episodes": args.episodes,
            "level": args.level,
            "seed": args.seed,
            "transfer": args.transfer,
            "only": args.only,
            "rows": rows,
        }
        args.json.write_text(json.dumps(record, indent=1))


if __name__ == "__main__":
    main()
