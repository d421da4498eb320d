"""Saving and restoring a whole TrainState (params, optimizer state, worlds, curriculum
level, RNG key, iteration) as one ``.npz`` of its leaves plus a JSON side file.

Restoring needs a template state of the same structure (``MAPPO.init()``), so the file
holds only arrays and no pickled code.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import jax
import numpy as np

CHECKPOINT = "checkpoint.npz"
META = "checkpoint.json"


def _is_key(x: Any) -> bool:
    return hasattr(x, "dtype") and jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key)


def save(directory: Path, state: Any, meta: dict[str, Any]) -> Path:
    """Write ``state`` and ``meta`` to ``directory`` atomically (temp file, then rename)."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    leaves = jax.tree.leaves(state)
    arrays = {
        f"leaf_{i:05d}": np.asarray(jax.random.key_data(x) if _is_key(x) else x)
        for i, x in enumerate(leaves)
    }
    tmp = directory / (CHECKPOINT + ".tmp.npz")
    np.savez(tmp, **arrays)
    os.replace(tmp, directory / CHECKPOINT)
    tmp_meta = directory / (META + ".tmp")
    tmp_meta.write_text(json.dumps({**meta, "n_leaves": len(leaves)}, indent=2))
    os.replace(tmp_meta, directory / META)
    return directory / CHECKPOINT


def load(directory: Path, template: Any) -> tuple[Any, dict[str, Any]]:
    """The state saved in ``directory``, rebuilt on the structure of ``template``.

    Raises:
        FileNotFoundError: no checkpoint in ``directory``.
        ValueError: the checkpoint does not match the template (another config).
    """
    directory = Path(directory)
    path = directory / CHECKPOINT
    if not path.exists():
        raise FileNotFoundError(f"no checkpoint at {path}")
    meta = json.loads((directory / META).read_text())
    leaves, treedef = jax.tree.flatten(template)
    with np.load(path) as data:
        saved = [data[f"leaf_{i:05d}"] for i in range(len(data.files))]
    if len(saved) != len(leaves):
        raise ValueError(
            f"checkpoint {path} has {len(saved)} arrays, the run's state {len(leaves)}:"
            " it was written with a different config"
        )
    restored = []
    for i, (new, old) in enumerate(zip(saved, leaves, strict=True)):
        if _is_key(old):
            restored.append(jax.random.wrap_key_data(new, impl=jax.random.key_impl(old)))
            continue
        if new.shape != np.shape(old):
            raise ValueError(f"checkpoint leaf {i} has shape {new.shape}, expected {np.shape(old)}")
        restored.append(jax.numpy.asarray(new, dtype=old.dtype))
    return jax.tree.unflatten(treedef, restored), meta
