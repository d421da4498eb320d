"""The real-time control loop: exported policies between a state source and a command sink.

Every control period (``1 / rate_hz`` s of wall-clock time, 20 ms at the default 50 Hz) the
loop reads one :class:`Reading` from the plant (each agent's observation vector and MPC
initial state, laid out as the model card says), runs every agent's exported policy
(``DeployedPolicy.act``, each agent's ``memory`` carried from call to call), and sends the
physical commands back to the plant. The plant is the backend: ``marlmpc.deploy.sim`` (a
crazyflow world) or ``marlmpc.deploy.crazyflie`` (a Crazyflie through cflib).

Timing. Tick k is released at ``t0 + k * period``; the loop sleeps until then (the last
``spin_s`` busy-waiting, for a precise release). A tick whose work (read, policies, send)
ends after the next release misses its deadline; the loop then starts the next tick at
once and drops the releases it overran (``skipped``), it never runs ticks back to back to
catch up. With ``realtime=False`` the loop does not wait at all (tests, fast simulation):
timings are still measured, deadlines are not.

Failsafes, checked every tick: a reading older than ``lost_tracking_s`` (no fresh
motion-capture pose) or ``max_missed_deadlines`` misses in a row hand over to
``plant.failsafe(reason)`` (the backend's controlled descent / stop) and end the loop.

This module imports only the standard library and numpy (the policy brings JAX).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np


@dataclass(frozen=True)
class Reading:
    """What the plant reports at one tick.

    Attributes:
        obs: {agent: (obs_dim,) float32} observation vectors.
        mpc_x0: {agent: (nx,) float32} MPC initial states.
        age_s: age of the oldest measurement the reading was built from, s (0 in
            simulation).
    """

    obs: dict[str, np.ndarray]
    mpc_x0: dict[str, np.ndarray]
    age_s: float = 0.0


class Plant(Protocol):
    """A backend of the loop (state source and command sink in one)."""

    def start(self) -> None:
        """Prepare to fly (compile, connect, wait for tracking); motors stay off."""

    def arm(self) -> None:
        """Arm the motors; called once, right before the first release."""

    def read(self) -> Reading:
        """The state now."""

    def send(self, commands: dict[str, np.ndarray]) -> None:
        """Apply ``commands`` {agent: (act_dim,) physical command}."""

    def finished(self) -> bool:
        """Whether the episode is over, asked after each :meth:`read` (the loop then calls
        :meth:`stop` instead of acting on that reading)."""

    def stop(self) -> None:
        """End a flight that finished normally."""

    def failsafe(self, reason: str) -> None:
        """End a flight that a failsafe stopped (``reason`` says which)."""

    def record(self) -> dict[str, np.ndarray]:
        """Backend values to log at this tick (true state in simulation), or {}."""


class FlightAborted(RuntimeError):
    """An exception (or Ctrl-C) inside the loop, after the failsafe ran; ``flight`` is the
    record up to it, the cause is chained."""

    def __init__(self, flight: Flight, cause: BaseException):
        super().__init__(f"flight aborted by {type(cause).__name__}: {cause}")
        self.flight = flight


@dataclass(frozen=True)
class LoopConfig:
    """Settings of the loop.

    Attributes:
        rate_hz: control rate, Hz (the policies were trained at the env's control
            frequency; the model card's ``control_period_s``).
        realtime: wait for each tick's release on the wall clock; False runs ticks back to
            back (deadlines are then not checked).
        max_ticks: most ticks to run (None: until the plant says the episode is over).
        lost_tracking_s: a reading older than this triggers the failsafe, s.
        max_missed_deadlines: this many deadline misses in a row trigger the failsafe.
        spin_s: the last part of each wait spent busy-waiting instead of sleeping, s.
    """

    rate_hz: float = 50.0
    realtime: bool = True
    max_ticks: int | None = None
    lost_tracking_s: float = 0.1
    max_missed_deadlines: int = 5
    spin_s: float = 0.0005

    def __post_init__(self):
        if not self.rate_hz > 0:
            raise ValueError(f"rate_hz must be positive, got {self.rate_hz}")
        if self.max_missed_deadlines < 1:
            raise ValueError(f"max_missed_deadlines must be >= 1, got {self.max_missed_deadlines}")
        if not self.lost_tracking_s > 0:
            raise ValueError(f"lost_tracking_s must be positive, got {self.lost_tracking_s}")

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz


@dataclass
class Flight:
    """The record of one flight (T ticks).

    Attributes:
        agents: agent names.
        release_s: (T,) scheduled release of each tick, s since the first release.
        start_s: (T,) actual start of each tick, s.
        end_s: (T,) end of each tick's work (after the send), s.
        compute_s: (T, n_agents) each agent's policy call, s.
        missed: (T,) bool, the tick's work ended after the next release.
        skipped: (T,) int, releases dropped after the tick (it overran them).
        obs, mpc_x0, action, command: {agent: (T, dim)} what went in and came out.
        plant: {name: (T, ...)} the backend's own record.
        ended_by: "finished" (the plant's episode ended), "max_ticks", or the failsafe's
            reason ("lost tracking", "deadline misses", "error: ...").
        realtime: whether the ticks were paced on the wall clock.
        period_s: the control period, s.
    """

    agents: tuple[str, ...]
    realtime: bool
    period_s: float
    release_s: list[float] = field(default_factory=list)
    start_s: list[float] = field(default_factory=list)
    end_s: list[float] = field(default_factory=list)
    compute_s: list[list[float]] = field(default_factory=list)
    missed: list[bool] = field(default_factory=list)
    skipped: list[int] = field(default_factory=list)
    obs: dict[str, list] = field(default_factory=dict)
    mpc_x0: dict[str, list] = field(default_factory=dict)
    action: dict[str, list] = field(default_factory=dict)
    command: dict[str, list] = field(default_factory=dict)
    plant: dict[str, list] = field(default_factory=dict)
    ended_by: str = "finished"

    @property
    def ticks(self) -> int:
        return len(self.start_s)

    def arrays(self) -> dict[str, np.ndarray]:
        """Every per-tick record as an array, keyed ``name`` or ``name/agent``."""
        out = {
            "release_s": np.asarray(self.release_s, np.float64),
            "start_s": np.asarray(self.start_s, np.float64),
            "end_s": np.asarray(self.end_s, np.float64),
            "compute_s": np.asarray(self.compute_s, np.float64).reshape(-1, len(self.agents)),
            "missed": np.asarray(self.missed, bool),
            "skipped": np.asarray(self.skipped, np.int64),
        }
        for name in ("obs", "mpc_x0", "action", "command", "plant"):
            for key, rows in getattr(self, name).items():
                out[f"{name}/{key}"] = np.asarray(rows)
        return out


def timing_summary(flights: Flight | Sequence[Flight]) -> dict[str, Any]:
    """Loop period, release lateness (jitter), compute and work times (s) and deadline
    misses of one flight or of several together (periods within each flight); deadline
    figures are None when the ticks were not paced in real time.

    ``period_s``: time between consecutive tick starts. ``release_lateness_s``: tick start
    minus its release. ``compute_s``: all agents' policy calls of a tick. ``work_s``: read,
    policies and send of a tick."""
    flights = [flights] if isinstance(flights, Flight) else list(flights)
    if not flights:
        raise ValueError("no flights")
    agents, paced = flights[0].agents, all(f.realtime for f in flights)

    def cat(fn) -> np.ndarray:
        return np.concatenate([np.asarray(fn(f), np.float64).ravel() for f in flights])

    start = [np.asarray(f.start_s) for f in flights]
    periods = np.concatenate([np.diff(s) for s in start])
    late = cat(lambda f: np.asarray(f.start_s) - np.asarray(f.release_s))
    work = cat(lambda f: np.asarray(f.end_s) - np.asarray(f.start_s))
    compute = np.concatenate(
        [np.asarray(f.compute_s, np.float64).reshape(-1, len(agents)) for f in flights]
    )
    missed = np.concatenate([np.asarray(f.missed, bool) for f in flights])
    longest = 0
    for f in flights:
        streak = 0
        for m in f.missed:
            streak = streak + 1 if m else 0
            longest = max(longest, streak)

    def stats(x: np.ndarray) -> dict[str, float] | None:
        if x.size == 0:
            return None
        return {
            "mean": float(np.mean(x)),
            "std": float(np.std(x)),
            "median": float(np.median(x)),
            "p99": float(np.percentile(x, 99)),
            "max": float(np.max(x)),
        }

    return {
        "flights": len(flights),
        "ticks": int(missed.size),
        "realtime": paced,
        "period_target_s": flights[0].period_s,
        "period_s": stats(periods) if paced else None,
        "release_lateness_s": stats(late) if paced else None,
        "compute_s": stats(compute.sum(axis=1)),
        "compute_per_agent_s": {a: stats(compute[:, i]) for i, a in enumerate(agents)},
        "work_s": stats(work),
        "deadline_misses": int(missed.sum()) if paced else None,
        "longest_miss_streak": longest if paced else None,
        "skipped_releases": int(sum(np.sum(f.skipped) for f in flights)) if paced else None,
        "ended_by": sorted({f.ended_by for f in flights}),
    }


def _wait_until(
    t: float, clock: Callable[[], float], sleep: Callable[[float], None], spin_s: float
) -> None:
    remaining = t - clock()
    if remaining > spin_s:
        sleep(remaining - spin_s)
    while clock() < t:
        pass


def run_loop(
    policy: Any,
    plant: Plant,
    config: LoopConfig = LoopConfig(),
    clock: Callable[[], float] = time.perf_counter,
    sleep: Callable[[float], None] = time.sleep,
) -> Flight:
    """Fly ``policy`` (a ``marlmpc.deploy.runtime.DeployedPolicy``) on ``plant`` until the
    plant's episode ends, ``config.max_ticks`` ticks ran, or a failsafe fires.

    Before arming, every agent's policy is called twice on the first reading (the runtime
    compiles on its first call; the second call takes the memory the first returned) and
    the results are discarded, so compilation does not land in the first ticks. An
    exception (or Ctrl-C) after the start hands over to ``plant.failsafe("error: ...")``,
    then raises :class:`FlightAborted`, which carries the flight so far.

    ``clock`` (s, monotonic) and ``sleep`` are the wall clock's; tests pass a fake one.

    Returns:
        The flight's record (:class:`Flight`).
    """
    agents = tuple(policy.agents)
    flight = Flight(agents=agents, realtime=config.realtime, period_s=config.period_s)
    for name in ("obs", "mpc_x0", "action", "command"):
        setattr(flight, name, {a: [] for a in agents})
    memory = {a: policy.initial_memory(a) for a in agents}
    plant.start()
    first = plant.read()
    for a in agents:
        _, _, warm = policy.act(a, first.obs[a], first.mpc_x0[a], memory[a])
        _, command, _ = policy.act(a, first.obs[a], first.mpc_x0[a], warm)
        np.asarray(command)
    period = config.period_s
    k = 0
    streak = 0
    try:
        plant.arm()
        t0 = clock()
        while True:
            if config.max_ticks is not None and flight.ticks >= config.max_ticks:
                flight.ended_by = "max_ticks"
                break
            release = t0 + k * period
            if config.realtime:
                _wait_until(release, clock, sleep, config.spin_s)
            start = clock()
            if not config.realtime:
                release = start
            reading = plant.read()
            if plant.finished():
                break
            if reading.age_s > config.lost_tracking_s:
                flight.ended_by = "lost tracking"
                break
            commands, actions, times = {}, {}, []
            for a in agents:
                c0 = clock()
                action, command, memory[a] = policy.act(
                    a, reading.obs[a], reading.mpc_x0[a], memory[a]
                )
                commands[a] = np.asarray(command, np.float64)[0]
                times.append(clock() - c0)
                actions[a] = np.asarray(action, np.float32)[0]
            plant.send(commands)
            end = clock()
            # A tick is recorded once its command is out, so every record has one row per
            # tick even when a tick fails half-way.
            for a in agents:
                flight.obs[a].append(np.asarray(reading.obs[a], np.float32))
                flight.mpc_x0[a].append(np.asarray(reading.mpc_x0[a], np.float32))
                flight.action[a].append(actions[a])
                flight.command[a].append(commands[a])
            for key, value in plant.record().items():
                flight.plant.setdefault(key, []).append(np.asarray(value))
            deadline = release + period
            missed = config.realtime and end > deadline
            skipped = int((end - deadline) // period) if missed else 0
            flight.release_s.append(release - t0)
            flight.start_s.append(start - t0)
            flight.end_s.append(end - t0)
            flight.compute_s.append(times)
            flight.missed.append(bool(missed))
            flight.skipped.append(skipped)
            k += 1 + skipped
            streak = streak + 1 if missed else 0
            if streak >= config.max_missed_deadlines:
                flight.ended_by = "deadline misses"
                break
    except BaseException as err:
        flight.ended_by = f"error: {type(err).__name__}: {err}"
        plant.failsafe(flight.ended_by)
        raise FlightAborted(flight, err) from err
    if flight.ended_by in ("finished", "max_ticks"):
        plant.stop()
    else:
        plant.failsafe(flight.ended_by)
    return flight
