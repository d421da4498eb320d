"""Shared pytest set-up: a persistent JAX compilation cache under the project, and each
pytest-xdist worker pinned to its own CPU core (``marlmpc.hostcpu``: XLA runs faster on one
core than spread over several, and the workers then do not compete), and XLA's optimizations
off (``jax_disable_most_optimizations``), in the test process and in the commands it runs
as subprocesses.

Why the last: CI starts from a clean clone, so every program is compiled cold, and most tests
spend most of their time in XLA's compiler: two MPC tests took 634 s cold, 101 s warm, and
344 s cold with the optimizations off; the whole suite 2,834 s, then 2,377 s (2 workers;
per test: docs/results/test_durations.txt). Tests that mostly
run compiled code (a training, policy evaluations) can be slower; the suite is faster, and
the same tests pass with the flag on or off. A test marked ``optimized`` (one that mostly
runs compiled code, such as a training) compiles with the optimizations on.

Files run longest first (their seconds in ``tests/durations.txt``, written by
``tests/durations.py``; files not listed there last): with ``--dist loadfile
--no-loadscope-reorder`` the two workers take files in this order, so a long file does not
end the run alone on one worker while the other idles.
"""

import os
from pathlib import Path

import pytest

from marlmpc import hostcpu

_worker = os.environ.get("PYTEST_XDIST_WORKER", "")
if _worker.startswith("gw") and _worker[2:].isdigit():
    _cores = sorted(os.sched_getaffinity(0))
    if len(_cores) > 1:
        try:
            hostcpu.set_affinity({_cores[int(_worker[2:]) % len(_cores)]})
        except OSError:  # a host that forbids it: the workers share the cores
            pass

import jax  # noqa: E402 - after the affinity, so that XLA's threads inherit it

# Two CPU devices, as ``marlmpc train`` makes on a 2-core host: the world-split tests need
# them; everything else runs on the first.
jax.config.update("jax_num_cpu_devices", 2)

_CACHE = Path(__file__).resolve().parents[1] / ".cache" / "jax"
_CACHE.mkdir(parents=True, exist_ok=True)
_JAX = {
    "jax_compilation_cache_dir": str(_CACHE),
    "jax_persistent_cache_min_compile_time_secs": 0.5,
    "jax_persistent_cache_min_entry_size_bytes": 0,
    "jax_disable_most_optimizations": True,
}
for _name, _value in _JAX.items():
    jax.config.update(_name, _value)
    # The same for the commands that tests run as subprocesses (JAX reads JAX_<NAME>).
    os.environ[_name.upper()] = str(_value).lower() if isinstance(_value, bool) else str(_value)


_DURATIONS = Path(__file__).with_name("durations.txt")


def _seconds_per_file() -> dict[str, float]:
    """{test file: measured seconds of its tests} from tests/durations.txt (empty if absent)."""
    seconds: dict[str, float] = {}
    if not _DURATIONS.exists():
        return seconds
    for line in _DURATIONS.read_text().splitlines():
        if line.strip() and not line.lstrip().startswith("#"):
            value, nodeid = line.split(maxsplit=1)
            path = nodeid.split("::")[0]
            seconds[path] = seconds.get(path, 0.0) + float(value)
    return seconds


def pytest_collection_modifyitems(config, items):
    """Order the files by measured seconds, longest first; keep the order within a file."""
    seconds = _seconds_per_file()
    path = lambda item: item.nodeid.split("::")[0]  # noqa: E731
    first = {}
    for i, item in enumerate(items):
        first.setdefault(path(item), i)
    items.sort(key=lambda item: (-seconds.get(path(item), 0.0), first[path(item)]))


@pytest.fixture(autouse=True)
def _optimized_compilation(request):
    """XLA's optimizations on while a test marked ``optimized`` runs (the flag is read at
    each compilation, and it is part of the persistent cache's key)."""
    if request.node.get_closest_marker("optimized") is None:
        yield
        return
    jax.config.update("jax_disable_most_optimizations", False)
    try:
        yield
    finally:
        jax.config.update("jax_disable_most_optimizations", True)
