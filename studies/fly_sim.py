"""Episodes flown through the deployment path (``marlmpc fly``, sim backend) beside the
evaluation of the same policy on the same episodes.

The run is exported (to a temporary folder); ``--episodes`` episodes fly through the
real-time loop at 50 Hz wall clock (exported programs, runtime, physical commands,
crazyflow), episode i starting where ``marlmpc eval`` with ``--seed`` starts its episode i;
then the evaluation runs on the same episodes. The JSON holds both outcome tables, the
per-episode results side by side, and the loop's timing (period, release lateness, compute,
deadline misses) with the host's load average, since the loop shares the CPU.

Run: ``python studies/fly_sim.py RUN [--episodes 20 --seed 0 --transfer --no-realtime
--json OUT --log DIR]`` (a run directory or pretrained/<name>).
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

from marlmpc.deploy.flight import fly_policy
from marlmpc.eval.evaluate import evaluate_run

# The evaluation's landing trial results, as the sim backend names them.
_LANDING = {"Success": "landed", "Crash": "crashed", "Out of bounds": "out_of_bounds"}


def evaluation_results(report: dict, results) -> list[tuple[str, int]]:
    """(result, steps) per episode of an evaluation, named as the sim backend names them."""
    lengths = [int(n) for n in results.finals["length"]]
    if "trials" in report["table"]:
        names = [_LANDING.get(t["result"], "timeout") for t in report["table"]["trials"]]
    else:
        finals = results.finals
        names = [
            "evader_win" if finals["evader_win"][i] else
            "pursuer_win" if finals["pursuer_win"][i] else "timeout"
            for i in range(len(lengths))
        ]  # fmt: skip
    return list(zip(names, lengths, strict=True))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--transfer", action="store_true", help="landing: the transfer world")
    parser.add_argument("--no-realtime", dest="realtime", action="store_false")
    parser.add_argument("--json", default=None)
    parser.add_argument("--log", default=None, help="flight logs (default: a temporary folder)")
    args = parser.parse_args()

    load_before = os.getloadavg()
    tic = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(args.log) if args.log else Path(tmp) / "log"

        def progress(i, outcome, timing):
            misses = timing["deadline_misses"]
            print(f"episode {i}: {outcome['result']} after {outcome['steps']} steps;"
                  f" {misses} deadline misses", flush=True)  # fmt: skip

        summary = fly_policy(
            Path(args.run), episodes=args.episodes, seed=args.seed, realtime=args.realtime,
            transfer=args.transfer, log=log, export_to=Path(tmp) / "artifact",
            progress=progress,
        )  # fmt: skip
    flown_s = time.perf_counter() - tic
    load_after = os.getloadavg()
    report, results = evaluate_run(
        Path(args.run), episodes=args.episodes, seed=args.seed, transfer=args.transfer
    )
    evaluated = evaluation_results(report, results)
    rows = []
    for episode, (result, steps) in zip(summary["episodes"], evaluated, strict=True):
        rows.append(
            {
                "episode": episode["episode"],
                "sim": episode["result"],
                "sim_steps": episode["steps"],
                "evaluation": result,
                "evaluation_steps": steps,
                "deadline_misses": episode["timing"]["deadline_misses"],
            }
        )
    success = "landed" if summary["env"] != "pursuit_evasion" else "evader_win"
    names = sorted({r["sim"] for r in rows} | {r["evaluation"] for r in rows})
    out = {
        "run": args.run,
        "env": summary["env"],
        "level": summary["level"],
        "episodes": args.episodes,
        "seed": args.seed,
        "transfer": summary["transfer"],
        "realtime": args.realtime,
        "success": success,
        "sim_rate": sum(r["sim"] == success for r in rows) / len(rows),
        "evaluation_rate": sum(r["evaluation"] == success for r in rows) / len(rows),
        "sim_outcomes": {n: sum(r["sim"] == n for r in rows) for n in names},
        "evaluation_outcomes": {n: sum(r["evaluation"] == n for r in rows) for n in names},
        "same_result": sum(r["sim"] == r["evaluation"] for r in rows),
        "same_result_and_steps": sum(
            r["sim"] == r["evaluation"] and r["sim_steps"] == r["evaluation_steps"] for r in rows
        ),
        "per_episode": rows,
        "timing": summary["timing"],
        "flown_s": flown_s,
        "load_average_1_5_15min": {"before": load_before, "after": load_after},
        "cpu_count": os.cpu_count(),
    }
    t = out["timing"]
    print(
        f"{args.run}: sim {success} {out['sim_rate']:.0%}, evaluation"
        f" {out['evaluation_rate']:.0%} of {args.episodes}; same result in"
        f" {out['same_result']}, same result and length in {out['same_result_and_steps']}"
    )
    if t["period_s"] is not None:
        print(
            f"loop: {t['ticks']} ticks, period {1e3 * t['period_s']['mean']:.3f} ms"
            f" (std {1e3 * t['period_s']['std']:.3f}, max {1e3 * t['period_s']['max']:.1f}),"
            f" release lateness median / p99 {1e3 * t['release_lateness_s']['median']:.3f} /"
            f" {1e3 * t['release_lateness_s']['p99']:.3f} ms, compute median / p99"
            f" {1e3 * t['compute_s']['median']:.3f} / {1e3 * t['compute_s']['p99']:.3f} ms,"
            f" {t['deadline_misses']} deadline misses (longest streak"
            f" {t['longest_miss_streak']})"
        )
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
