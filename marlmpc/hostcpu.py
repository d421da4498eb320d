"""Which CPU cores each phase of training runs on (XLA on a small CPU host).

Measured on the project's 2-core CPU (``python benchmarks/train.py --cpu all pinned
phased``): which placement of one process is fastest varies
between tasks and between runs (every core, one core, or the rollout on one core and the
update on every core were each fastest somewhere, by up to 20 %), so the default leaves the
affinity alone. What holds in every measurement: two processes pinned to different cores
each run at about full speed, so two runs (seeds) side by side use both cores;
``Placement.of("auto")`` puts a run on a core no other pinned or claimed process uses.
"""

from __future__ import annotations

import atexit
import contextlib
import os
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path


def _allowed() -> list[int]:
    return sorted(os.sched_getaffinity(0))


_CLAIMS = Path(tempfile.gettempdir()) / "marlmpc-cpu"
"""Folder of per-process files naming the rollout core each training process chose: a
process with a phased placement is pinned only during its rollouts, so its affinity alone
does not show which core it uses."""


def _pinned_elsewhere() -> dict[int, int]:
    """{core: number of other processes pinned to exactly that one core or having claimed
    it for their rollouts}."""
    holders: dict[int, set[int]] = {}
    me = os.getpid()
    for status in Path("/proc").glob("[0-9]*/status"):
        try:
            if int(status.parent.name) == me:
                continue
            for line in status.read_text().splitlines():
                if line.startswith("Cpus_allowed_list:"):
                    cores = line.split(":", 1)[1].strip()
                    if cores.isdigit():
                        holders.setdefault(int(cores), set()).add(int(status.parent.name))
                    break
        except (OSError, ValueError):
            continue
    for claim in _CLAIMS.glob("[0-9]*") if _CLAIMS.is_dir() else ():
        try:
            pid, core = int(claim.name), int(claim.read_text())
        except (OSError, ValueError):
            continue
        if pid != me and Path(f"/proc/{pid}").exists():
            holders.setdefault(core, set()).add(pid)
    return {core: len(pids) for core, pids in holders.items()}


def _claim(core: int) -> None:
    """Record that this process runs its rollouts on ``core`` (best effort)."""
    path = _CLAIMS / str(os.getpid())
    with contextlib.suppress(OSError):
        _CLAIMS.mkdir(parents=True, exist_ok=True)
        path.write_text(str(core))
        atexit.register(lambda: path.unlink(missing_ok=True))


def choose_core() -> int:
    """The allowed core that the fewest other processes are pinned to or have claimed
    (ties: the lowest index)."""
    taken = _pinned_elsewhere()
    return min(_allowed(), key=lambda c: (taken.get(c, 0), c))


@dataclass(frozen=True)
class Placement:
    """Cores of the rollout and of the update phase (None: leave the affinity alone)."""

    rollout_cores: frozenset[int] | None = None
    update_cores: frozenset[int] | None = None

    @classmethod
    def of(cls, cpu: str = "all") -> Placement:
        """``all``: every phase as the process started; ``auto``: every phase on one free
        core (:func:`choose_core`); ``phased``: the rollout on one free core, the update on
        every allowed core; a core index: every phase on that core. ``auto`` and
        ``phased`` change nothing with one allowed core or off the CPU backend.

        Raises:
            ValueError: ``cpu`` is none of these (or not an allowed core index).
        """
        allowed = _allowed()
        if cpu == "all":
            return cls()
        if cpu in ("auto", "phased"):
            if len(allowed) == 1 or not _cpu_backend():
                return cls()
            core = choose_core()
            _claim(core)
            one = frozenset({core})
            return cls(one, frozenset(allowed) if cpu == "phased" else one)
        core = _core_index(cpu, allowed)
        return cls(frozenset({core}), frozenset({core}))

    @property
    def moves(self) -> bool:
        return self.rollout_cores is not None or self.update_cores is not None

    def describe(self) -> str:
        fmt = lambda c: "as started" if c is None else ",".join(map(str, sorted(c)))  # noqa: E731
        return (
            f"rollout on CPU core(s) {fmt(self.rollout_cores)}, update on {fmt(self.update_cores)}"
        )

    @contextlib.contextmanager
    def rollout(self) -> Iterator[None]:
        with _on(self.rollout_cores):
            yield

    @contextlib.contextmanager
    def update(self) -> Iterator[None]:
        with _on(self.update_cores):
            yield


@contextlib.contextmanager
def _on(cores: frozenset[int] | None) -> Iterator[None]:
    """Run the block with every thread on ``cores`` (None: unchanged); restore after."""
    if cores is None:
        yield
        return
    before = set(os.sched_getaffinity(0))
    try:
        set_affinity(set(cores))
    except OSError:  # the host forbids changing the affinity: run as started
        yield
        return
    try:
        yield
    finally:
        with contextlib.suppress(OSError):
            set_affinity(before)


def _core_index(cpu: str, allowed: list[int]) -> int:
    try:
        core = int(cpu)
    except ValueError:
        raise ValueError(
            f"cpu must be 'all', 'auto', 'phased' or a core index, got {cpu!r}"
        ) from None
    if core not in allowed:
        raise ValueError(f"cpu core {core} is not available; this process may use {allowed}")
    return core


def pin(cpu: str = "auto") -> int | None:
    """Pin every thread of this process (and the threads it starts later) to one core
    (evaluation, sweeps: work that is all rollouts, so ``phased`` means ``auto``).

    Args:
        cpu: ``"auto"`` or ``"phased"`` (a free core, see :func:`choose_core`; nothing
            happens with a single allowed core or when JAX's default backend is not the
            CPU), ``"all"`` (leave the affinity as it is) or a core index.

    Returns:
        The core pinned to, or None when nothing changed (also where the host does not let
        a process change its affinity).

    Raises:
        ValueError: ``cpu`` is neither ``auto``, ``all`` nor an allowed core index.
    """
    allowed = _allowed()
    if cpu == "all":
        return None
    if cpu in ("auto", "phased"):
        if len(allowed) == 1 or not _cpu_backend():
            return None
        core = choose_core()
    else:
        core = _core_index(cpu, allowed)
    try:
        set_affinity({core})
    except OSError:  # the host forbids changing the affinity: run as started
        return None
    return core


def set_affinity(cores: set[int]) -> None:
    """Restrict every current thread of this process to ``cores`` (new threads inherit it)."""
    for task in Path("/proc/self/task").iterdir():
        try:
            os.sched_setaffinity(int(task.name), cores)
        except (OSError, ValueError):  # a thread that ended meanwhile
            continue
    os.sched_setaffinity(0, cores)


def _cpu_backend() -> bool:
    import jax

    return jax.default_backend() == "cpu"
