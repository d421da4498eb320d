"""Pinning the process to one CPU core (``marlmpc.hostcpu``) and the CLI's ``--cpu``."""

import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from marlmpc import hostcpu
from marlmpc.cli import main

MULTI = pytest.mark.skipif((os.cpu_count() or 1) < 2, reason="needs 2+ cores")


def _python(code: str) -> list[str]:
    """stdout lines of ``code`` run by a fresh Python interpreter."""
    run = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120
    )
    return run.stdout.strip().splitlines()


def _thread_cores(tid: int) -> str:
    for line in Path(f"/proc/self/task/{tid}/status").read_text().splitlines():
        if line.startswith("Cpus_allowed_list:"):
            return line.split(":", 1)[1].strip()
    raise AssertionError("no Cpus_allowed_list")


def test_bad_values_name_the_problem():
    allowed = sorted(os.sched_getaffinity(0))
    with pytest.raises(ValueError, match="'all', 'auto', 'phased' or a core index, got 'fast'"):
        hostcpu.pin("fast")
    missing = max(allowed) + 1
    with pytest.raises(ValueError, match=f"core {missing} is not available.*{allowed}"):
        hostcpu.pin(str(missing))
    assert sorted(os.sched_getaffinity(0)) == allowed  # nothing changed


def test_all_leaves_the_affinity():
    before = os.sched_getaffinity(0)
    assert hostcpu.pin("all") is None
    assert os.sched_getaffinity(0) == before


@MULTI
def test_pin_moves_every_thread_in_a_subprocess():
    """Threads started before and after the pin end up on the chosen core."""
    code = (
        "import threading, time, os\n"
        "from pathlib import Path\n"
        "from marlmpc import hostcpu\n"
        "os.sched_setaffinity(0, range(os.cpu_count()))\n"  # as if started unpinned
        "ev = threading.Event(); t = threading.Thread(target=ev.wait); t.start()\n"
        "core = hostcpu.pin('auto')\n"
        "t2 = threading.Thread(target=ev.wait); t2.start(); time.sleep(0.1)\n"
        "cores = set()\n"
        "for task in Path('/proc/self/task').iterdir():\n"
        "    for line in (task / 'status').read_text().splitlines():\n"
        "        if line.startswith('Cpus_allowed_list:'): cores.add(line.split(':')[1].strip())\n"
        "ev.set(); print(core, sorted(cores))\n"
    )
    out = _python(code)[-1]
    core, cores = out.split(" ", 1)
    assert cores == f"['{core}']", out


def test_auto_counts_processes_pinned_elsewhere():
    core = hostcpu.choose_core()
    before = hostcpu._pinned_elsewhere().get(core, 0)
    sleeper = subprocess.Popen(
        [
            sys.executable,
            "-c",
            f"import os, time; os.sched_setaffinity(0, {{{core}}}); time.sleep(60)",
        ]
    )
    try:
        for _ in range(50):
            if hostcpu._pinned_elsewhere().get(core, 0) == before + 1:
                break
            time.sleep(0.1)
        assert hostcpu._pinned_elsewhere().get(core, 0) == before + 1
    finally:
        sleeper.kill()
        sleeper.wait()


def test_set_affinity_reaches_running_threads():
    before = os.sched_getaffinity(0)
    core = min(before)
    ev = threading.Event()
    t = threading.Thread(target=ev.wait)
    t.start()
    try:
        hostcpu.set_affinity({core})
        assert _thread_cores(t.native_id) == str(core)
    finally:
        hostcpu.set_affinity(before)
        ev.set()
        t.join()


def test_cli_rejects_a_bad_cpu(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        main(["train", "landing_mlp", "--cpu", "99", "--runs", str(tmp_path)])
    assert "--cpu: cpu core 99 is not available" in str(e.value)
    assert not any(tmp_path.iterdir())  # no run directory was made


def test_placement_values():
    assert not hostcpu.Placement.of("all").moves
    core = min(os.sched_getaffinity(0))
    p = hostcpu.Placement.of(str(core))
    assert p.rollout_cores == p.update_cores == frozenset({core})
    with pytest.raises(ValueError, match="got 'two'"):
        hostcpu.Placement.of("two")


def test_placement_phases_move_the_threads_and_restore_them():
    before = os.sched_getaffinity(0)
    core = min(before)
    p = hostcpu.Placement(frozenset({core}), frozenset(before))
    with p.rollout():
        assert os.sched_getaffinity(0) == {core}
    assert os.sched_getaffinity(0) == before
    with p.update():
        assert os.sched_getaffinity(0) == before
    with hostcpu.Placement().rollout():  # None: unchanged
        assert os.sched_getaffinity(0) == before


@MULTI
def test_auto_and_phased_placements_in_a_subprocess():
    """auto: both phases on one core; phased: the rollout on one, the update on all."""
    code = (
        "import os\n"
        "os.sched_setaffinity(0, range(os.cpu_count()))\n"
        "from marlmpc import hostcpu\n"
        "for cpu in ('auto', 'phased'):\n"
        "    p = hostcpu.Placement.of(cpu)\n"
        "    print(sorted(p.rollout_cores), sorted(p.update_cores),"
        " sorted(os.sched_getaffinity(0)))\n"
    )
    lines = _python(code)[-2:]
    for cpu, line in zip(("auto", "phased"), lines, strict=True):
        roll, upd, allowed = line.split("] [")
        assert len(roll.strip("[]").split(",")) == 1, line
        want = roll if cpu == "auto" else allowed
        assert upd.strip("[]") == want.strip("[]"), line


def test_an_iteration_is_the_same_under_any_placement():
    """The placement moves threads only: the numbers do not change."""
    import jax
    import numpy as np

    # The toy task lives beside the MAPPO tests; this file runs alone too.
    sys.path.insert(0, str(Path(__file__).with_name("mappo")))
    from toy_env import ToyEnv, toy_config

    from marlmpc.mappo.trainer import MAPPO

    env, config = ToyEnv(n_worlds=8), toy_config("mlp")
    before = frozenset(os.sched_getaffinity(0))
    plain = MAPPO(env, config)
    placed = MAPPO(env, config, hostcpu.Placement(frozenset({min(before)}), before))
    a, ma = plain.iteration(plain.init())
    b, mb = placed.iteration(placed.init())
    for x, y in zip(jax.tree.leaves((a.params, ma)), jax.tree.leaves((b.params, mb)), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    assert os.sched_getaffinity(0) == before


@MULTI
def test_a_second_training_process_takes_the_other_core():
    """A process with a phased placement is unpinned during its updates; its claim still
    steers the next process to another core."""
    code = (
        "import os, sys, time\n"
        "os.sched_setaffinity(0, range(os.cpu_count()))\n"
        "from marlmpc import hostcpu\n"
        "p = hostcpu.Placement.of('phased')\n"
        "print(min(p.rollout_cores), flush=True)\n"
        "time.sleep(60)\n"
    )
    first = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        core = int(first.stdout.readline())
        assert hostcpu._pinned_elsewhere().get(core, 0) >= 1
        taken = hostcpu._pinned_elsewhere()
        assert hostcpu.choose_core() == min(
            sorted(os.sched_getaffinity(0)), key=lambda c: (taken.get(c, 0), c)
        )
    finally:
        first.kill()
        first.wait()
