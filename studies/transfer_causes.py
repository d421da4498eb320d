"""Which of the transfer world's perturbations makes a landing policy fail: each alone.

``marlmpc eval RUN --transfer`` draws every error of ``TransferConfig()`` at once (drone
mass, thrust coefficient, one step of latency, motion-capture noise, rover wheel speeds).
This evaluates a run on the same seeded trials in the nominal world, in each perturbation
alone and in all of them (observation noise both raw and through the drone's state
estimator, which ``--transfer`` uses), and prints the landing rate and the crashes by
primary cause.

Run: ``python studies/transfer_causes.py RUN... [--episodes 200 --level L --seed 1
--json OUT]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

from marlmpc.envs.landing.transfer import HARSH, NONE, TransferConfig
from marlmpc.eval.evaluate import evaluate_run

_FULL = TransferConfig()
_NOISE = ("position_noise", "attitude_noise", "velocity_noise", "heading_noise", "yaw_rate_noise")
# One world per perturbation group: the full world's errors of that group, the rest zero.
# The noise is tried raw (as before the estimator existed) and through the estimator.
WORLDS = {
    "mass": dataclasses.replace(NONE, mass_error=_FULL.mass_error),
    "thrust": dataclasses.replace(NONE, thrust_error=_FULL.thrust_error),
    "latency": dataclasses.replace(NONE, latency_steps=_FULL.latency_steps),
    "observation noise, raw": dataclasses.replace(NONE, **{k: getattr(_FULL, k) for k in _NOISE}),
    "observation noise, estimator": dataclasses.replace(
        NONE,
        accel_noise=_FULL.accel_noise,
        estimator=_FULL.estimator,
        **{k: getattr(_FULL, k) for k in _NOISE},
    ),
    "wheel speeds": dataclasses.replace(NONE, wheel_speed_error=_FULL.wheel_speed_error),
    "all, raw observations": dataclasses.replace(_FULL, estimator=None),
    "all (--transfer)": _FULL,
    "harsh (transfer.HARSH)": HARSH,
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", help="landing run directories")
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--level", type=int, default=None, help="default: the run's level")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--json", default=None, help="also write the results here")
    args = parser.parse_args()
    results = []
    for run in args.runs:
        for name, world in {"nominal": False, **WORLDS}.items():
            report, _ = evaluate_run(run, args.episodes, args.level, args.seed, transfer=world)
            t = report["table"]
            causes = {k: v for k, v in t["crash_causes"].items() if v}
            results.append(
                {"run": run, "level": report["level"], "world": name, "landing_rate":
                 t["landing_rate"], "crashed": t["crashed"], "crash_causes": causes}
            )  # fmt: skip
            print(
                f"{run} level {report['level']} {name:29s} landed {t['landed']:3d}/"
                f"{t['episodes']} ({100 * t['landing_rate']:5.1f} %)  crashes {t['crashed']:3d}"
                f" {causes}",
                flush=True,
            )
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
