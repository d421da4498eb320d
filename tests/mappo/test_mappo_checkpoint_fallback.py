"""Checkpoints keep the previous good one; unusable files fall back to it or fail clearly."""

import json
import subprocess
import sys
import zipfile

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from marlmpc.mappo import checkpoint as ckpt
from marlmpc.mappo.checkpoint import CHECKPOINT, META, PREVIOUS, PREVIOUS_META


def _state(iteration: int, width: int = 3) -> dict:
    """A small TrainState-like pytree: float and int leaves and a PRNG key."""
    return {
        "params": {"w": jnp.full((2, width), float(iteration)), "b": jnp.arange(width)},
        "key": jax.random.key(iteration),
        "iteration": jnp.asarray(iteration, jnp.int32),
    }


def _save(directory, iteration: int, width: int = 3) -> None:
    ckpt.save(directory, _state(iteration, width), {"iteration": iteration})


def _iteration(state) -> int:
    return int(state["iteration"])


def _truncate(path, keep: float = 0.5) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * keep)])


def test_save_keeps_the_previous_checkpoint_and_restores_exactly(tmp_path):
    _save(tmp_path, 1)
    assert not (tmp_path / PREVIOUS).exists()
    _save(tmp_path, 2)
    _save(tmp_path, 3)
    names = {p.name for p in tmp_path.iterdir()}
    assert names == {CHECKPOINT, META, PREVIOUS, PREVIOUS_META}  # no temporary files left
    assert json.loads((tmp_path / META).read_text())["iteration"] == 3
    assert json.loads((tmp_path / PREVIOUS_META).read_text())["iteration"] == 2
    state, meta = ckpt.load(tmp_path, _state(0))
    assert meta["iteration"] == 3 and meta["n_leaves"] == 4
    # A template of shapes alone (MAPPO.template()) restores the same state.
    shapes, _ = ckpt.load(tmp_path, jax.eval_shape(lambda: _state(0)))
    want = _state(3)
    for restored in (state, shapes):
        for x, y in zip(jax.tree.leaves(restored), jax.tree.leaves(want), strict=True):
            if jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key):
                assert jax.random.key_impl(x) == jax.random.key_impl(y)
                x, y = jax.random.key_data(x), jax.random.key_data(y)
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
            assert x.dtype == y.dtype
    rbg = {"key": jax.random.key(1, impl="rbg")}
    ckpt.save(tmp_path / "rbg", rbg, {"iteration": 1})
    key = ckpt.load(tmp_path / "rbg", jax.eval_shape(lambda: rbg))[0]["key"]
    assert str(jax.random.key_impl(key)) == "rbg"
    np.testing.assert_array_equal(jax.random.key_data(key), jax.random.key_data(rbg["key"]))


@pytest.mark.parametrize(
    "damage",
    ["truncated", "garbage", "empty", "missing", "missing_leaf", "bad_meta", "changed_leaf"],
)
def test_an_unusable_newest_checkpoint_falls_back_to_the_previous_one(tmp_path, damage):
    _save(tmp_path, 1)
    _save(tmp_path, 2)
    newest = tmp_path / CHECKPOINT
    if damage == "truncated":
        _truncate(newest)
    elif damage == "garbage":
        newest.write_bytes(b"not a checkpoint at all\n" * 40)
    elif damage == "empty":
        newest.write_bytes(b"")
    elif damage == "missing":  # a stop between the two renames of ``save``
        newest.unlink()
    else:
        with np.load(newest) as data:
            entries = {k: data[k] for k in data.files}
        if damage == "missing_leaf":
            del entries["leaf_00001"]
        elif damage == "bad_meta":
            entries["__meta__"] = np.frombuffer(b'{"iteration": 2, "n_lea', np.uint8)
        else:  # a leaf of another shape than the one recorded when it was saved
            entries["leaf_00001"] = np.zeros((2, 4))
        with zipfile.ZipFile(newest, "w") as z:  # rewrite in place, as np.savez would
            for name, array in entries.items():
                with z.open(name + ".npy", "w") as f:
                    np.lib.format.write_array(f, array)
    with pytest.warns(ckpt.CheckpointFallback) as record:
        state, meta = ckpt.load(tmp_path, _state(0))
    assert _iteration(state) == 1 and meta["iteration"] == 1
    (message,) = [str(w.message) for w in record if w.category is ckpt.CheckpointFallback]
    assert str(newest) in message and str(tmp_path / PREVIOUS) in message
    assert "\n" not in message


def test_no_usable_checkpoint_is_one_clear_error(tmp_path):
    _save(tmp_path, 1)
    _save(tmp_path, 2)
    _truncate(tmp_path / CHECKPOINT)
    (tmp_path / PREVIOUS).write_bytes(b"\x00" * 100)
    with pytest.raises(ckpt.CheckpointError) as err:
        ckpt.load(tmp_path, _state(0))
    message = str(err.value)
    assert "no usable checkpoint" in message and "\n" not in message
    assert str(tmp_path / CHECKPOINT) in message and str(tmp_path / PREVIOUS) in message
    assert "BadZipFile" in message
    with pytest.raises(FileNotFoundError, match="no checkpoint at"):
        ckpt.load(tmp_path / "empty", _state(0))


def test_a_checkpoint_of_another_config_is_an_error_not_a_fallback(tmp_path):
    _save(tmp_path, 1)
    _save(tmp_path, 2)
    shapes = r"leaf 2 has shape \(3,\), the run's state \(5,\)"
    with pytest.raises(ckpt.CheckpointMismatch, match=shapes):
        ckpt.load(tmp_path, _state(0, width=5))  # the previous one is intact but unused
    with pytest.raises(ckpt.CheckpointMismatch, match="has 4 arrays, the run's state 3"):
        ckpt.load(tmp_path, {"a": jnp.zeros(3), "b": jnp.zeros(3), "c": jnp.zeros(3)})


def test_a_corrupt_newest_checkpoint_never_replaces_the_previous_good_one(tmp_path):
    _save(tmp_path, 1)
    _save(tmp_path, 2)
    _truncate(tmp_path / CHECKPOINT)
    _save(tmp_path, 3)  # the broken iteration-2 file is overwritten, not demoted
    assert json.loads((tmp_path / PREVIOUS_META).read_text())["iteration"] == 1
    assert _iteration(ckpt.load(tmp_path, _state(0))[0]) == 3


def test_checkpoints_written_before_the_previous_generation_still_load(tmp_path):
    """The old layout: leaf_* entries only, metadata in checkpoint.json."""
    leaves = jax.tree.leaves(_state(7))
    arrays = [np.asarray(jax.random.key_data(x) if ckpt._is_key(x) else x) for x in leaves]
    np.savez(tmp_path / CHECKPOINT, **{f"leaf_{i:05d}": a for i, a in enumerate(arrays)})
    (tmp_path / META).write_text(json.dumps({"iteration": 7, "n_leaves": len(leaves)}))
    state, meta = ckpt.load(tmp_path, _state(0))
    assert _iteration(state) == 7 and meta["iteration"] == 7
    (tmp_path / META).write_text("{not json")
    with pytest.raises(ckpt.CheckpointError, match="checkpoint.npz is unreadable: JSONDecodeError"):
        ckpt.load(tmp_path, _state(0))


def _marlmpc(*args):
    code = "import sys; from marlmpc.cli import main; main(sys.argv[1:])"
    return subprocess.run(
        [sys.executable, "-c", code, *args], capture_output=True, text=True, timeout=300
    )


def test_cli_reports_unusable_checkpoints_in_one_line(tmp_path):
    """``train --resume`` and ``eval`` verify the checkpoint before building anything."""
    from marlmpc.mappo import run
    from marlmpc.mappo.config import TrainConfig

    run_dir = run.prepare_run_dir(TrainConfig(name="broken", env="toy"), tmp_path)
    _save(run_dir, 1)
    _save(run_dir, 2)
    (run_dir / CHECKPOINT).write_bytes(b"garbage")
    _truncate(run_dir / PREVIOUS)
    for args in (["train", "--resume", str(run_dir)], ["eval", str(run_dir)]):
        out = _marlmpc(*args)
        assert out.returncode != 0, args
        assert "Traceback" not in out.stderr, out.stderr[-2000:]
        lines = out.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("marlmpc"), out.stderr
        assert f"no usable checkpoint in {run_dir}" in lines[0]
        assert str(run_dir / CHECKPOINT) in lines[0] and str(run_dir / PREVIOUS) in lines[0]


def test_the_cli_prints_a_fallback_as_one_warning_line(monkeypatch):
    import io

    from marlmpc.cli import app as cli

    out = io.StringIO()
    warning = ckpt.CheckpointFallback("a.npz is missing; using the previous checkpoint b.npz")
    cli._show_warning(warning, ckpt.CheckpointFallback, "x.py", 1, file=out)
    assert out.getvalue() == f"marlmpc: warning: {warning}\n"
    shown = []
    monkeypatch.setattr(cli, "_python_show_warning", lambda *args: shown.append(args))
    cli._show_warning(UserWarning("other"), UserWarning, "x.py", 1, file=out)
    assert len(shown) == 1 and str(shown[0][0]) == "other"  # others as Python shows them
