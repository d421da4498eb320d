"""Shared pytest set-up: a persistent JAX compilation cache under the project, and each
pytest-xdist worker pinned to its own CPU core (``marlmpc.hostcpu``: XLA runs faster on one
core than spread over several, and the workers then do not compete), and XLA's optimizations
off (``jax_disable_most_optimizations``).

Why the last: CI starts from a clean clone, so every program is compiled cold, and most tests
spend most of their time in XLA's compiler: two MPC tests took 634 s cold, 101 s warm, and
344 s cold with the optimizations off; the whole suite 2,834 s, then 2,377 s (2026-12-17,
2 workers; per test: docs/results/test_durations.txt). Tests that mostly
run compiled code (a training, policy evaluations) can be slower; the suite is faster, and
the same tests pass with the flag on or off.
"""

import os
from pathlib import Path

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
jax.config.update("jax_compilation_cache_dir", str(_CACHE))
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
jax.config.update("jax_disable_most_optimizations", True)
