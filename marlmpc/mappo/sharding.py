"""The rollout split over devices by worlds: each device runs its own share of the worlds.

With D devices and W worlds, every device runs the whole rollout (env steps, actors,
critics, MPC solves) on W / D worlds of its own, with no communication until the
rollout ends: one ``shard_map`` over a one-axis mesh ``"worlds"``. Inside it the env is
the same environment built for W / D worlds (``marlmpc.envs.base.with_worlds``); which
state leaves carry worlds is read off the shapes of the two envs' states (a leaf whose
world axis has W entries in one and W / D in the other is split, a leaf of equal shape
is shared, e.g. the curriculum level or the simulator's parameters). Device d draws its
randomness from ``fold_in(key, d)``, so its worlds are independent of the others' and the
rollout is the same in distribution as on one device (not bit for bit: the draws differ).

On a CPU host the devices are the host's cores (``jax_num_cpu_devices``, set by the CLI
before JAX starts): XLA runs one device's small per-world kernels on one core, so splitting
the worlds is how a rollout uses more than one core.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

AXIS = "worlds"


@dataclass(frozen=True)
class WorldLayout:
    """How a pytree built for W worlds maps onto its per-device shards of W / D worlds.

    The two trees have the same leaves in the same order but may differ in static node
    data (crazyflow's ``SimCore`` records its world count), so shards travel as leaf lists.

    Attributes:
        full: treedef of the W-world tree.
        shard: treedef of the (W / D)-world tree.
        specs: PartitionSpec per leaf: split on the world axis or shared.
    """

    full: Any
    shard: Any
    specs: tuple[PartitionSpec, ...]

    @classmethod
    def of(cls, full: Any, shard: Any, n_full: int, n_shard: int, axis: int = 0) -> WorldLayout:
        """Layout from the same pytree (arrays or ShapeDtypeStructs) built for ``n_full``
        and for ``n_shard`` worlds; ``axis`` is the world axis of the leaves.

        Raises:
            ValueError: a leaf whose shapes differ other than by the world count on ``axis``.
        """
        split = PartitionSpec(*([None] * axis), AXIS)
        paths, full_def = jax.tree_util.tree_flatten_with_path(full)
        leaves, shard_def = jax.tree_util.tree_flatten(shard)
        if len(paths) != len(leaves):
            raise ValueError(
                f"{len(paths)} leaves with {n_full} worlds but {len(leaves)} with {n_shard}"
            )
        specs = []
        for (path, a), b in zip(paths, leaves, strict=True):
            expect = a.shape[:axis] + (n_shard,) + a.shape[axis + 1 :]
            if a.shape == b.shape:
                specs.append(PartitionSpec())
            elif len(a.shape) > axis and a.shape[axis] == n_full and b.shape == expect:
                specs.append(split)
            else:
                raise ValueError(
                    f"leaf {jax.tree_util.keystr(path)} has shape {a.shape} with {n_full} worlds"
                    f" but {b.shape} with {n_shard}: not split on axis {axis}"
                )
        return cls(full_def, shard_def, tuple(specs))

    def leaves(self, tree: Any) -> list:
        return jax.tree_util.tree_leaves(tree)

    def as_shard(self, leaves: list) -> Any:
        return jax.tree_util.tree_unflatten(self.shard, leaves)

    def as_full(self, leaves: list) -> Any:
        return jax.tree_util.tree_unflatten(self.full, leaves)


class WorldSplit:
    """Runs a function of (replicated inputs, per-world pytree, key) on every device's worlds.

    Attributes:
        devices: the D devices, in mesh order.
        mesh: the one-axis mesh ``"worlds"`` over them.
    """

    def __init__(self, devices: Sequence[jax.Device]):
        if len(devices) < 2:
            raise ValueError(f"splitting worlds needs at least 2 devices, got {len(devices)}")
        self.devices = tuple(devices)
        self.mesh = Mesh(np.array(self.devices), (AXIS,))

    @property
    def size(self) -> int:
        return len(self.devices)

    def run(
        self,
        fn: Callable[..., tuple[Any, Any]],
        shared: Any,
        worlds: Any,
        key: jax.Array,
        layout: WorldLayout,
        rest_spec: Any,
    ) -> tuple[Any, Any]:
        """``fn(shared, worlds_shard, key_d) -> (worlds_shard, rest)`` on every device.

        ``worlds`` (W worlds) is cut into shards by ``layout`` and the returned shards are
        joined back into a W-world tree; ``rest`` is joined by ``rest_spec`` (a pytree prefix
        of PartitionSpecs). ``shared`` is the same on every device; ``key_d = fold_in(key, d)``.
        """

        def local(shared, leaves, key):
            key = jax.random.fold_in(key, jax.lax.axis_index(AXIS))
            out, rest = fn(shared, layout.as_shard(leaves), key)
            return layout.leaves(out), rest

        mapped = jax.shard_map(
            local,
            mesh=self.mesh,
            in_specs=(PartitionSpec(), list(layout.specs), PartitionSpec()),
            out_specs=(list(layout.specs), rest_spec),
            # Shared outputs (the level, simulator parameters) are the same on every device
            # by construction; the check cannot see it through the env's updates.
            check_vma=False,
        )
        leaves, rest = mapped(shared, layout.leaves(worlds), key)
        return layout.as_full(leaves), rest

    def replicated(self) -> NamedSharding:
        return NamedSharding(self.mesh, PartitionSpec())


def choose_devices(count: int | str, n_worlds: int, one_core: bool = False) -> list[jax.Device]:
    """The devices to split ``n_worlds`` worlds over.

    Args:
        count: ``"auto"``: the most devices of the default backend that divide
            ``n_worlds`` (on a CPU host, one per core the process may use), or one device
            when ``one_core``; an int: the first ``count`` devices (1: no split).
        one_core: the run's threads are pinned to one core (``--cpu auto|phased|K``).

    Raises:
        ValueError: an unknown ``count``, more devices than the backend has, or a count
            that does not divide ``n_worlds``.
    """
    devices = jax.devices()
    if count == "auto":
        if one_core:
            return devices[:1]
        n = max(d for d in range(1, len(devices) + 1) if n_worlds % d == 0)
        return devices[:n]
    try:
        n = int(count)
    except ValueError:
        raise ValueError(f"devices must be 'auto' or a count, got {count!r}") from None
    if not 1 <= n <= len(devices):
        raise ValueError(
            f"asked for {n} devices; the {devices[0].platform} backend has {len(devices)}"
            " (on a CPU host the CLI makes one device per core the process may use)"
        )
    if n_worlds % n:
        raise ValueError(f"{n_worlds} worlds do not split over {n} devices")
    return devices[:n]


def cpu_devices_flag() -> int | None:
    """Make JAX's CPU backend one device per core this process may use; returns that
    count, or None where XLA_FLAGS already sets it or JAX has already computed something
    (its backends then exist and keep their devices)."""
    import os

    if "xla_force_host_platform_device_count" in os.environ.get("XLA_FLAGS", ""):
        return None
    n = len(os.sched_getaffinity(0))
    try:
        jax.config.update("jax_num_cpu_devices", n)
    except RuntimeError:  # "should be updated before backends are initialized"
        return None
    return n
