"""Saving and restoring a whole TrainState (params, optimizer state, worlds, curriculum
level, RNG key, iteration) as one ``.npz`` of its leaves plus a JSON side file.

Restoring needs a template of the state's structure (``MAPPO.template()``), so the file
holds only arrays and no pickled code. The metadata (iteration, world-steps, ...) is stored
inside the ``.npz`` too (entry ``__meta__``, UTF-8 JSON bytes), so a file is complete on its
own; ``checkpoint.json`` mirrors it for people and scripts.

Two generations are kept: ``checkpoint.npz`` (newest) and ``checkpoint.prev.npz`` (the one
before it, each with its ``.json``). Every file is written to a temporary name and renamed,
and a newest file is demoted to ``.prev`` only if it reads back intact, so ``.prev`` always
holds a good checkpoint once two have been written.

Loading tells two failures apart:

* a file that cannot be read back intact (truncated or garbage zip, CRC error, missing
  leaf, unreadable metadata, leaf shapes that differ from those recorded when it was
  written) is *corrupt*: ``read`` warns (:class:`CheckpointFallback`) and uses the previous
  checkpoint, or raises :class:`CheckpointError` when neither file is usable;
* an intact file whose leaves do not fit the run's state raises :class:`CheckpointMismatch`
  without falling back: both generations of a run share its config, so an older one would
  not fit either, and the cause (an edited config.yaml, another marlmpc version) should be
  named, not hidden.
"""

from __future__ import annotations

import hashlib
import json
import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jax
import numpy as np

from marlmpc.errors import MarlmpcError

CHECKPOINT = "checkpoint.npz"
META = "checkpoint.json"
PREVIOUS = "checkpoint.prev.npz"
PREVIOUS_META = "checkpoint.prev.json"
_META_ENTRY = "__meta__"
_ZIP_MAGIC = b"PK\x03\x04"  # how every .npz (a zip archive) begins


class CheckpointError(MarlmpcError, ValueError):
    """No usable checkpoint: the message names the file(s) and what is wrong with them."""


class CheckpointMismatch(CheckpointError):
    """An intact checkpoint that does not fit the run's state (another config or version)."""


class CheckpointFallback(UserWarning):
    """The newest checkpoint was unusable; the previous one was loaded instead."""


@dataclass(frozen=True)
class Saved:
    """One checkpoint file read back intact.

    Attributes:
        path: the file read.
        leaves: the state's leaves as saved (PRNG keys as their raw key data).
        meta: its metadata (iteration, world_steps, level, n_leaves, ...).
    """

    path: Path
    leaves: list[np.ndarray]
    meta: dict[str, Any]


def _is_key(x: Any) -> bool:
    return hasattr(x, "dtype") and jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key)


def _key_layout(key: Any) -> tuple[tuple[int, ...], Any]:
    """(shape of its data, PRNG implementation) of a key array or a key ``ShapeDtypeStruct``."""
    impl = []

    def data(k: jax.Array) -> jax.Array:
        impl.append(jax.random.key_impl(k))
        return jax.random.key_data(k)

    return jax.eval_shape(data, key).shape, impl[0]


def _side(path: Path) -> Path:
    """The JSON side file of a checkpoint file (checkpoint.npz -> checkpoint.json)."""
    return path.with_suffix(".json")


def _signature(arrays: list[np.ndarray]) -> str:
    """Digest of the leaves' shapes and dtypes: tells corruption from another config."""
    text = ";".join(f"{a.shape}{a.dtype.str}" for a in arrays)
    return hashlib.sha1(text.encode()).hexdigest()[:16]


def save(directory: Path, state: Any, meta: dict[str, Any]) -> Path:
    """Write ``state`` and ``meta`` to ``directory/checkpoint.npz`` atomically (temporary
    file, then rename), first demoting an intact newest checkpoint to ``checkpoint.prev.npz``.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    leaves = jax.tree.leaves(state)
    arrays = [np.asarray(jax.random.key_data(x) if _is_key(x) else x) for x in leaves]
    meta = {**meta, "n_leaves": len(arrays), "signature": _signature(arrays)}
    text = json.dumps(meta, indent=2)
    entries = {f"leaf_{i:05d}": a for i, a in enumerate(arrays)}
    entries[_META_ENTRY] = np.frombuffer(text.encode(), np.uint8)
    newest, previous = directory / CHECKPOINT, directory / PREVIOUS
    tmp = directory / (CHECKPOINT + ".tmp.npz")
    np.savez(tmp, **entries)
    tmp_meta = directory / (META + ".tmp")
    tmp_meta.write_text(text)
    if newest.exists() and _intact(newest):
        os.replace(newest, previous)
        if _side(newest).exists():
            os.replace(_side(newest), _side(previous))
        else:
            _side(previous).unlink(missing_ok=True)
    os.replace(tmp, newest)
    os.replace(tmp_meta, directory / META)
    return newest


def _intact(path: Path) -> bool:
    try:
        _read_file(path)
    except CheckpointError:
        return False
    return True


def _read_file(path: Path) -> Saved:
    """Every leaf and the metadata of one checkpoint file; CheckpointError if not intact
    (a file that is no ``.npz`` archive at all is named as not a marlmpc checkpoint)."""
    try:
        with open(path, "rb") as file:
            head = file.read(4)
    except OSError as err:
        raise CheckpointError(f"{path} is unreadable: {err}") from err
    if head != _ZIP_MAGIC:  # a truncated archive of ours still starts as one: corrupt
        raise CheckpointError(f"{path} is not a marlmpc checkpoint (not an .npz archive)")
    try:
        with open(path, "rb") as file, np.load(file, allow_pickle=False) as data:
            names = set(data.files)
            if _META_ENTRY not in names and not any(n.startswith("leaf_") for n in names):
                raise CheckpointError(
                    f"{path} is not a marlmpc checkpoint (an .npz archive without its entries)"
                )
            if _META_ENTRY in names:
                meta = json.loads(bytes(data[_META_ENTRY]).decode())
            else:  # written before the metadata moved into the .npz
                meta = json.loads(_side(path).read_text())
            n = int(meta.get("n_leaves", sum(name.startswith("leaf_") for name in names)))
            missing = [f"leaf_{i:05d}" for i in range(n) if f"leaf_{i:05d}" not in names]
            if missing:
                raise KeyError(f"{len(missing)} of its {n} leaves are missing ({missing[0]}, ...)")
            leaves = [data[f"leaf_{i:05d}"] for i in range(n)]
    except CheckpointError:
        raise
    except Exception as err:  # any failure to read a file back means it is corrupt
        reason = " ".join(str(err).split())  # one line, whatever the library said
        raise CheckpointError(f"{path} is unreadable: {type(err).__name__}: {reason}") from err
    if "signature" in meta and _signature(leaves) != meta["signature"]:
        raise CheckpointError(f"{path} is corrupt: its leaves differ from those it was saved with")
    return Saved(path=Path(path), leaves=leaves, meta=meta)


def exists(directory: Path) -> bool:
    """Whether ``directory`` holds a checkpoint file (newest or previous), intact or not."""
    return any((Path(directory) / name).exists() for name in (CHECKPOINT, PREVIOUS))


def read(directory: Path) -> Saved:
    """The newest intact checkpoint of ``directory``: ``checkpoint.npz``, else (warning
    with :class:`CheckpointFallback`, naming both files) ``checkpoint.prev.npz``.

    Raises:
        FileNotFoundError: neither file exists.
        CheckpointError: no file is intact; the message names each file and its fault.
    """
    directory = Path(directory)
    newest, previous = directory / CHECKPOINT, directory / PREVIOUS
    if not exists(directory):
        raise FileNotFoundError(f"no checkpoint at {newest}")
    faults = []
    for path in (newest, previous):
        if not path.exists():
            faults.append(f"{path} is missing")
            continue
        try:
            saved = _read_file(path)
        except CheckpointError as err:
            faults.append(str(err))
            continue
        if path == previous:
            warnings.warn(
                f"{faults[0]}; using the previous checkpoint {previous}"
                f" (iteration {saved.meta.get('iteration', '?')}) instead",
                CheckpointFallback,
                stacklevel=2,
            )
        return saved
    raise CheckpointError(f"no usable checkpoint in {directory}: " + "; ".join(faults))


def restore(saved: Saved, template: Any) -> Any:
    """``saved`` rebuilt on the structure, dtypes and key types of ``template`` (arrays or
    ``jax.ShapeDtypeStruct`` leaves).

    Raises:
        CheckpointMismatch: the leaves do not fit the template (another config or version).
    """
    leaves, treedef = jax.tree.flatten(template)
    if len(saved.leaves) != len(leaves):
        raise CheckpointMismatch(
            f"checkpoint {saved.path} has {len(saved.leaves)} arrays, the run's state"
            f" {len(leaves)}: it was written with a different config or marlmpc version"
        )
    restored = []
    for i, (new, old) in enumerate(zip(saved.leaves, leaves, strict=True)):
        expected, impl = _key_layout(old) if _is_key(old) else (np.shape(old), None)
        if new.shape != expected:
            raise CheckpointMismatch(
                f"checkpoint {saved.path} leaf {i} has shape {new.shape}, the run's state"
                f" {expected}: it was written with a different config or marlmpc version"
            )
        if impl is not None:
            restored.append(jax.random.wrap_key_data(new, impl=impl))
        else:
            restored.append(jax.numpy.asarray(new, dtype=old.dtype))
    return jax.tree.unflatten(treedef, restored)


def load(directory: Path, template: Any) -> tuple[Any, dict[str, Any]]:
    """The state saved in ``directory`` (see ``read``), rebuilt on ``template``, and its meta.

    Raises:
        FileNotFoundError: no checkpoint in ``directory``.
        CheckpointError: neither file is intact.
        CheckpointMismatch: the checkpoint does not match the template (another config).
    """
    saved = read(directory)
    return restore(saved, template), saved.meta
