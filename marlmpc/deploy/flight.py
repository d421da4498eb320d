"""Flying an exported policy in the real-time control loop, on the ``sim`` or the ``cflib``
backend (``marlmpc.deploy.loop``, ``.sim``, ``.crazyflie``): :func:`fly_policy` does the
work and returns the summary it writes (``marlmpc fly`` is ``marlmpc.cli.fly.fly``).
"""

from __future__ import annotations

import dataclasses
import datetime
import math
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

BACKENDS = ("sim", "cflib")


def resolve_artifact(policy: Path, export_to: Path | None = None) -> Path:
    """The artifact directory of ``policy``: itself if it holds a model card, else the run
    directory or shipped policy of that name exported to ``export_to`` (default: a new
    temporary directory).

    Raises:
        FileNotFoundError: neither an artifact, a run directory nor a shipped policy.
    """
    from marlmpc.deploy.runtime import CARD

    policy = Path(policy)
    if (policy / CARD).is_file():
        return policy
    from marlmpc.resources import resolve_run, shipped_policies

    try:
        run = resolve_run(policy)
    except FileNotFoundError:
        raise FileNotFoundError(
            f"{policy} is not an exported policy (no {CARD} in it), a run directory or a"
            f" shipped policy (shipped: {', '.join(shipped_policies())})"
        ) from None
    from marlmpc.deploy.export import export_run

    out = Path(tempfile.mkdtemp(prefix="marlmpc-fly-")) if export_to is None else export_to
    return export_run(run, out)


def _check(backend: str, episodes: int, rate: float, realtime: bool, transfer: bool) -> None:
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; backends: {', '.join(BACKENDS)}")
    if episodes < 1:
        raise ValueError(f"episodes must be positive, got {episodes}")
    if not rate > 0:
        raise ValueError(f"rate must be positive (Hz), got {rate}")
    if backend == "cflib":
        if episodes != 1:
            raise ValueError("the cflib backend flies one episode per call")
        if not realtime:
            raise ValueError("the cflib backend flies in real time only (drop --no-realtime)")
        if transfer:
            raise ValueError("--transfer is the simulated transfer world; cflib flies the real one")


def fly_policy(
    policy: Path,
    backend: str = "sim",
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
    progress: Callable[[int, dict, dict], None] | None = None,
) -> dict[str, Any]:
    """Fly ``policy`` and write its log; the arguments are ``marlmpc.cli.fly.fly``'s, plus
    ``progress(index, outcome, timing)`` called after each episode.

    Returns:
        The summary written to ``<log>/summary.json`` (its path under ``"log"``).

    Raises:
        loop.FlightAborted: an error or Ctrl-C inside the loop, after the failsafe; the
            episodes up to it and the aborted one are logged.
        Exception: bad input or no flight (ValueError, FileNotFoundError,
            ``runtime.ArtifactError``, ``crazyflie.CflibMissing``, ``crazyflie.LinkError``,
            ``crazyflie.TrackingError``); the message says why.
    """
    from marlmpc.deploy import flight_log
    from marlmpc.deploy.loop import FlightAborted, LoopConfig, timing_summary
    from marlmpc.deploy.runtime import load

    _check(backend, episodes, rate, realtime, transfer)
    artifact = resolve_artifact(policy, export_to)
    deployed = load(artifact)
    card = deployed.card
    trained_hz = 1.0 / card["control_period_s"]
    if backend == "cflib" and not math.isclose(rate, trained_hz, rel_tol=1e-6):
        raise ValueError(f"the policy acts at {trained_hz:g} Hz; the cflib backend must too")
    config = LoopConfig(
        rate_hz=rate,
        realtime=realtime,
        lost_tracking_s=lost_tracking_ms / 1000.0,
        max_missed_deadlines=max_missed_deadlines,
    )
    if log is None:
        stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
        log = Path("flights") / f"{Path(card['source']).name}_{backend}_{stamp}"
    log = Path(log)
    episodes_out: list[dict[str, Any]] = []
    flights = []

    def record(i: int, outcome: dict, flight) -> None:
        timing = timing_summary(flight)
        path = flight_log.write_flight(log / f"episode_{i:03d}.npz", flight)
        episodes_out.append({**outcome, "log": path.name, "timing": timing})
        flights.append(flight)
        if progress is not None:
            progress(i, outcome, timing)

    world = None
    aborted = None
    try:
        if backend == "sim":
            from marlmpc.deploy.sim import fly_sim
            from marlmpc.envs.landing.transfer import TransferConfig

            world = TransferConfig() if transfer else None
            fly_sim(deployed, episodes, seed, level, world, config, on_episode=record)
        else:
            plant_args = (level, config, uri, mocap_port, drone_body, rover_body)
            record(0, *_fly_cflib(deployed, *plant_args))
    except FlightAborted as err:
        aborted = err
        index = len(episodes_out)
        outcome = {"episode": index, "result": "aborted", "reason": str(err)}
        record(index, {**outcome, "steps": err.flight.ticks}, err.flight)
    results = [e["result"] for e in episodes_out]
    summary = {
        "artifact": str(artifact),
        "source": card["source"],
        "env": card["env"],
        "level": card["training"]["level"] if level is None else level,
        "backend": backend,
        "seed": seed if backend == "sim" else None,
        "transfer": None if world is None else dataclasses.asdict(world),
        "loop": dataclasses.asdict(config),
        "outcomes": {r: results.count(r) for r in sorted(set(results))},
        "timing": timing_summary(flights),
        "episodes": episodes_out,
        "log": str(log / "summary.json"),
    }
    flight_log.write_summary(log / "summary.json", summary)
    if aborted is not None:
        raise aborted
    return summary


def _fly_cflib(deployed, level, config, uri, mocap_port, drone_body, rover_body):
    """(outcome, flight) of one flight on a Crazyflie."""
    from marlmpc.deploy.crazyflie import CrazyfliePlant, open_crazyflie
    from marlmpc.deploy.loop import run_loop
    from marlmpc.deploy.mocap import UdpPoseSource
    from marlmpc.deploy.sim import card_env
    from marlmpc.envs.landing.env import LandingEnv

    env = card_env(deployed.card, 1, level)
    if not isinstance(env, LandingEnv):
        raise ValueError(
            f"the cflib backend flies the landing task's drone, not {deployed.card['env']}"
        )
    poses = UdpPoseSource(mocap_port)
    link = None
    try:
        link = open_crazyflie(uri)
        plant = CrazyfliePlant(env, link, poses, drone_body, rover_body, config.rate_hz)
        flight = run_loop(deployed, plant, config)
    finally:
        if link is not None:
            link.close()
        poses.close()
    outcome = {"episode": 0, **(plant.outcome or {"result": flight.ended_by})}
    return outcome, flight
