"""``marlmpc fly``: an exported policy in the real-time control loop
(``marlmpc.deploy.flight``)."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Literal

import tyro.conf

from marlmpc.cli.checks import at_least


def fly(
    policy: tyro.conf.Positional[Path],
    backend: Literal["sim", "cflib"] = "sim",
    episodes: int = 1,
    seed: int = 0,
    level: int | None = None,
    rate: float = 50.0,
    realtime: bool = True,
    transfer: bool = False,
    log: Path | None = None,
    lost_tracking_ms: float = 100.0,
    max_missed_deadlines: int = 5,
    uri: str = "radio://0/80/2M/E7E7E7E7E7",
    mocap_port: int = 51001,
    drone_body: str = "cf",
    rover_body: str = "rover",
    export_to: Path | None = None,
) -> None:
    """Fly an exported policy in the real-time control loop (50 Hz wall clock).

    sim: crazyflow as the plant, one world of the policy's env, episode i starting where
    `marlmpc eval` with the same seed starts its episode i. cflib: the landing task's drone
    on a Crazyflie over the radio, on motion-capture poses received over UDP (never flown;
    docs/deploying.md). Writes one .npz per episode and summary.json to LOG.

    Args:
        policy: an exported policy (a directory with model_card.json), or a run directory
            or shipped policy's name, exported first.
        backend: 'sim' (crazyflow) or 'cflib' (a Crazyflie; needs the cflib extra).
        episodes: sim: how many episodes (0..N-1 of the evaluation's at SEED).
        seed: sim: the evaluation seed whose episodes are flown.
        level: curriculum level (default: the level the policy was trained to).
        rate: loop rate in Hz (cflib: must be the policy's control rate; sim: a slower or
            faster wall clock, the simulated world still advances one control period per
            tick).
        realtime: pace the ticks on the wall clock; --no-realtime runs the sim as fast as
            it goes (deadlines unchecked).
        transfer: sim, landing only: the transfer world (latency, motion-capture noise and
            the drone's state estimator, mass, thrust and wheel errors).
        log: output folder (default flights/<policy>_<backend>_<time>).
        lost_tracking_ms: failsafe when the newest pose is older than this, ms.
        max_missed_deadlines: failsafe after this many deadline misses in a row.
        uri: cflib: the Crazyflie's radio URI.
        mocap_port: cflib: UDP port the motion-capture bridge sends poses to (JSON, see
            marlmpc.deploy.mocap).
        drone_body: cflib: the drone's rigid-body name in the pose stream.
        rover_body: cflib: the rover's (landing pad's) rigid-body name.
        export_to: where a run or shipped policy is exported (default: a temporary folder).
    """
    at_least(
        "fly", episodes=(episodes, 1), seed=(seed, 0), level=(level, 1),
        max_missed_deadlines=(max_missed_deadlines, 1), mocap_port=(mocap_port, 0),
    )  # fmt: skip
    if mocap_port > 65535:
        sys.exit(f"marlmpc fly: --mocap-port must be at most 65535, got {mocap_port}")
    for flag, value in (("--rate", rate), ("--lost-tracking-ms", lost_tracking_ms)):
        if not value > 0:
            sys.exit(f"marlmpc fly: {flag} must be positive, got {value:g}")
    from marlmpc.deploy.crazyflie import CflibMissing, LinkError, TrackingError
    from marlmpc.deploy.flight import fly_policy
    from marlmpc.deploy.loop import FlightAborted
    from marlmpc.deploy.runtime import ArtifactError

    def progress(i: int, outcome: dict, timing: dict) -> None:
        line = f"episode {i}: {outcome['result']} after {outcome.get('steps', '?')} steps"
        if timing["deadline_misses"] is not None:
            period, late = timing["period_s"], timing["release_lateness_s"]
            line += (
                f"; period {1e3 * period['mean']:.2f} +- {1e3 * period['std']:.2f} ms,"
                f" lateness p99 {1e3 * late['p99']:.2f} ms,"
                f" {timing['deadline_misses']} deadline misses"
            )
        line += f"; compute median {1e3 * timing['compute_s']['median']:.2f} ms"
        print(line, flush=True)

    try:
        summary = fly_policy(
            policy, backend, episodes, seed, level, rate, realtime, transfer, log,
            lost_tracking_ms, max_missed_deadlines, uri, mocap_port, drone_body, rover_body,
            export_to, progress,
        )  # fmt: skip
    except (
        ValueError, FileNotFoundError, FileExistsError, ArtifactError, CflibMissing,
        LinkError, TrackingError, KeyError, OSError,
    ) as err:  # fmt: skip
        message = err.args[0] if isinstance(err, KeyError) and err.args else err
        raise SystemExit(f"marlmpc fly: {message}") from None
    except FlightAborted as err:
        raise SystemExit(f"marlmpc fly: {err}; the failsafe ended it (logged)") from None
    print(f"outcomes {summary['outcomes']}; wrote {summary['log']}")
