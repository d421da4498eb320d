"""SIGTERM and SIGINT stop a run cleanly: the last completed iteration is checkpointed and
the process exits with 128 + signal number; ``--resume`` continues from there."""

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import pytest
from flax import struct

from marlmpc.mappo import checkpoint, run
from marlmpc.mappo.config import TrainConfig

TIMING = ("iteration_s", "world_steps_per_s")


@struct.dataclass
class _Curriculum:
    level: jax.Array


@struct.dataclass
class _State:
    w: jax.Array
    curriculum: _Curriculum
    iteration: jax.Array


class CountingAlgo:
    """Stands in for MAPPO in ``run_training``: an iteration adds 1 to ``w`` and counts."""

    def __init__(self, config: TrainConfig):
        self.config = config

    def init(self, key=None) -> _State:
        return _State(jnp.zeros(3), _Curriculum(jnp.asarray(1)), jnp.zeros((), jnp.int32))

    def template(self) -> _State:
        return jax.eval_shape(self.init)

    @staticmethod
    def place(state: _State) -> _State:
        return state

    def iteration(self, state: _State) -> tuple[_State, dict]:
        new = state.replace(w=state.w + 1, iteration=state.iteration + 1)
        return new, {"loss": jnp.asarray(0.5), "success_rate": jnp.asarray(0.0)}


def _setup(tmp_path, name):
    """A 10-iteration config, its CountingAlgo and run directory."""
    config = TrainConfig(name=name, checkpoint_every=100)
    config = dataclasses.replace(config, total_world_steps=10 * config.world_steps_per_iteration)
    algo = CountingAlgo(config)
    return config, algo, run.prepare_run_dir(config, tmp_path)


def _signal_at(iteration: int, *signums: int):
    """A progress_fn that sends ``signums`` to this process after ``iteration``."""

    def progress(step, row):
        if row["iteration"] == iteration:
            for s in signums:
                os.kill(os.getpid(), s)
                time.sleep(0.05)  # the handler runs here, in the main thread

    return progress


def _checkpoint_iteration(run_dir: Path) -> int:
    return json.loads((run_dir / checkpoint.META).read_text())["iteration"]


@pytest.fixture(autouse=True)
def _sigint_as_in_a_terminal():
    """pytest-xdist workers ignore SIGINT (which ``stop_requests`` respects, as it does under
    nohup); these tests need it as in a terminal."""
    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, before)


def test_stop_requests_asks_first_raises_second_and_restores_handlers():
    before = {s: signal.getsignal(s) for s in run.STOP_SIGNALS}
    with pytest.raises(run.Stopped) as err:
        with run.stop_requests() as stop:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.05)
            assert stop == [signal.SIGTERM]
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(1.0)
    assert err.value.signum == signal.SIGINT and err.value.exit_code == 130
    assert isinstance(err.value, KeyboardInterrupt)
    assert {s: signal.getsignal(s) for s in run.STOP_SIGNALS} == before
    assert run.Stopped(signal.SIGTERM).exit_code == 143


def test_sigterm_finishes_the_iteration_and_checkpoints_it(tmp_path):
    config, algo, run_dir = _setup(tmp_path, "term")
    with pytest.raises(run.Stopped) as err:
        run.run_training(config, run_dir, algo=algo, progress_fn=_signal_at(3, signal.SIGTERM))
    assert err.value.exit_code == 143
    assert _checkpoint_iteration(run_dir) == 3 and len(run.read_metrics(run_dir)) == 3
    assert not (run_dir / checkpoint.PREVIOUS).exists()  # written once, not twice
    state, meta = checkpoint.load(run_dir, algo.init())
    assert int(state.iteration) == 3 and float(state.w[0]) == 3.0 and meta["iteration"] == 3
    # Resuming continues from it to the end, with the metrics rows in one sequence.
    res = run.run_training(config, run_dir, resume=True, algo=algo)
    assert int(res.state.iteration) == 10 and float(res.state.w[0]) == 10.0
    assert [r["iteration"] for r in run.read_metrics(run_dir)] == list(range(1, 11))
    assert json.loads((run_dir / checkpoint.PREVIOUS_META).read_text())["iteration"] == 3


def test_a_second_signal_abandons_the_iteration_but_still_checkpoints(tmp_path):
    config, algo, run_dir = _setup(tmp_path, "twice")
    progress = _signal_at(2, signal.SIGINT, signal.SIGINT)
    with pytest.raises(run.Stopped) as err:  # raised inside progress_fn, after iteration 2
        run.run_training(config, run_dir, algo=algo, progress_fn=progress)
    assert err.value.exit_code == 130 and _checkpoint_iteration(run_dir) == 2


def test_a_completed_run_writes_each_iteration_once(tmp_path):
    config, algo, run_dir = _setup(tmp_path, "done")
    config = dataclasses.replace(config, checkpoint_every=5)
    res = run.run_training(config, run_dir, algo=CountingAlgo(config))
    assert res.stopped == "done" and _checkpoint_iteration(run_dir) == 10
    # Iteration 10 was saved by the periodic checkpoint only: the previous one is 5.
    assert json.loads((run_dir / checkpoint.PREVIOUS_META).read_text())["iteration"] == 5


_SCRIPT = """
import sys
sys.path.insert(0, {tests!r})
from marlmpc.cli import main  # importing marlmpc installs its third-party filter
from toy_env import ToyEnv
from marlmpc.envs import register
register("toy")(ToyEnv)
main(sys.argv[1:])
"""


def _start(tmp_path, *args):
    """``marlmpc`` in a subprocess, with the toy env registered (it compiles in seconds)."""
    env = {**os.environ, "JAX_COMPILATION_CACHE_DIR": str(Path(__file__).parents[2] / ".cache/jax")}
    code = _SCRIPT.format(tests=str(Path(__file__).parent))
    return subprocess.Popen(
        [sys.executable, "-c", code, *args],
        cwd=tmp_path,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        # pytest-xdist workers ignore SIGINT, and an ignored SIGINT would be inherited (and
        # respected by marlmpc, as under nohup): give the child a terminal's disposition.
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )


def _rows(run_dir):
    if not (run_dir / run.METRICS).exists():
        return []
    return [{k: v for k, v in r.items() if k not in TIMING} for r in run.read_metrics(run_dir)]


def _stop_after(proc, run_dir, iterations: int, signum: int, timeout: float = 60.0):
    """Wait until metrics.csv has ``iterations`` rows, send ``signum``, wait for the exit."""
    deadline = time.monotonic() + timeout
    while len(_rows(run_dir)) < iterations:
        assert proc.poll() is None, proc.communicate()[1][-3000:]
        assert time.monotonic() < deadline, "no iteration logged in time"
        time.sleep(0.05)
    proc.send_signal(signum)
    out, err = proc.communicate(timeout=timeout)
    return proc.returncode, out, err


@pytest.mark.slow
@pytest.mark.integration
def test_marlmpc_train_survives_sigterm_and_resumes(tmp_path):
    small = ["--ppo.n-worlds", "8", "--ppo.rollout-length", "16", "--ppo.minibatches", "2"]
    small += ["--ppo.epochs", "1", "--actor.hidden", "16", "16", "--critic.hidden", "16", "16"]
    args = ["train", "landing_mlp", "--name", "sig", "--env", "toy", *small]
    args += ["--total-world-steps", str(10**9), "--checkpoint-every", "100000"]
    args += ["--runs", str(tmp_path)]
    run_dir = tmp_path / "sig"

    code, out, err = _stop_after(_start(tmp_path, *args), run_dir, 1, signal.SIGTERM)
    assert code == 143, err[-3000:]
    assert out.startswith("run directory: "), out[:500]  # no third-party noise before it
    assert "stopped by SIGTERM" in out and "Traceback" not in err
    first = _rows(run_dir)
    # The iteration running when the signal came was finished, logged and checkpointed.
    assert _checkpoint_iteration(run_dir) == int(first[-1]["iteration"]) >= 1

    resumed = _start(tmp_path, "train", "--resume", str(run_dir))
    code, out, err = _stop_after(resumed, run_dir, len(first) + 1, signal.SIGINT)
    assert code == 130, err[-3000:]
    rows = _rows(run_dir)
    assert rows[: len(first)] == first  # rows of the first part kept, then continued
    assert [int(r["iteration"]) for r in rows] == list(range(1, len(rows) + 1))
    assert _checkpoint_iteration(run_dir) == len(rows) > len(first)

    # A truncated newest checkpoint: resuming falls back to the previous one, saying so.
    newest = run_dir / checkpoint.CHECKPOINT
    newest.write_bytes(newest.read_bytes()[:100])
    # Rows past the previous checkpoint go (as resuming drops them), so a new row shows
    # that the third run is training.
    lines = (run_dir / run.METRICS).read_text().splitlines(keepends=True)
    (run_dir / run.METRICS).write_text("".join(lines[: len(first) + 1]))
    again = _start(tmp_path, "train", "--resume", str(run_dir))
    code, out, err = _stop_after(again, run_dir, len(first) + 1, signal.SIGTERM)
    assert code == 143, err[-3000:]
    assert f"marlmpc: warning: {newest} is unreadable: BadZipFile" in err, err[-3000:]
    assert f"using the previous checkpoint {run_dir / checkpoint.PREVIOUS}" in err
    rows = _rows(run_dir)
    assert rows[: len(first)] == first  # continued from the previous (first) checkpoint
    assert [int(r["iteration"]) for r in rows] == list(range(1, len(rows) + 1))
