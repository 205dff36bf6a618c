"""Device sharding: one rollout batch split over the local devices of a process.

:func:`shard_vmap` turns a per-rollout function into one jitted program whose batch
axis is split over a 1-D :class:`jax.sharding.Mesh` of the process's devices (axis
:data:`BATCH_AXIS`): every batched input gets ``NamedSharding(mesh, P('batch'))``, every
unbatched one is replicated, and each device runs the vmapped function on its own slice
(``jax.shard_map``: no communication between devices; plain ``jit`` with these
shardings lets XLA's partitioner insert all-reduces into MJX steps).
`mjx_landing.sim.runner.ChunkRunner` uses it whenever it is given more than one device.
The rows equal one device's up to float32 rounding: XLA compiles a partitioned program
a little differently (last-bit differences from contact onset, which a closed loop can
amplify; see docs/cluster.md).

JAX is imported inside the functions, so that the command line can validate device
options before anything heavy is imported.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

__all__ = [
    "BATCH_AXIS",
    "batch_mesh",
    "batch_shardings",
    "resolve_devices",
    "round_up",
    "shard_vmap",
]

#: Name of the mesh axis the rollout batch is split over.
BATCH_AXIS = "batch"

# --------------------------------------------------------------------------- devices


def resolve_devices(devices: Any = None) -> list:
    """The devices to shard over: None = every local device, an int k = the first k local
    devices, or an explicit sequence of devices (each addressable by this process)."""
    import jax

    local = jax.local_devices()
    if devices is None:
        return list(local)
    if isinstance(devices, int) and not isinstance(devices, bool):
        if not 1 <= devices <= len(local):
            raise ValueError(
                f"devices={devices} but this process has {len(local)} local device(s); "
                f"use 1..{len(local)} or None for all of them."
            )
        return list(local[:devices])
    out = list(devices)
    if not out:
        raise ValueError("devices is an empty list; give at least one device or None.")
    if len({d.id for d in out}) != len(out):
        raise ValueError(f"devices lists a device twice: {out}.")
    bad = [d for d in out if d not in local]
    if bad:
        raise ValueError(f"devices {bad} are not local to this process (local: {local}).")
    return out


def round_up(n: int, k: int) -> int:
    """The smallest multiple of ``k`` that is >= ``n`` (``n`` >= 1)."""
    return -(-int(n) // int(k)) * int(k)


def batch_mesh(devices: Sequence) -> Any:
    """A 1-D mesh over ``devices`` whose only axis is :data:`BATCH_AXIS`."""
    import numpy as np
    from jax.sharding import Mesh

    return Mesh(np.asarray(list(devices), dtype=object), (BATCH_AXIS,))


def _specs(in_axes: Any) -> Any:
    """vmap ``in_axes`` (a pytree prefix of the arguments, leaves 0 or None) as
    PartitionSpecs: 0 -> P('batch'), None -> P() (replicated)."""
    import jax
    from jax.sharding import PartitionSpec as P

    def spec(ax):
        if ax is None:
            return P()
        if ax == 0:
            return P(BATCH_AXIS)
        raise ValueError(f"only in_axes 0 or None can be sharded, got {ax!r}.")

    return jax.tree_util.tree_map(spec, in_axes, is_leaf=lambda x: x is None)


def batch_shardings(in_axes: Any, mesh: Any) -> Any:
    """``NamedSharding``s for arguments with vmap ``in_axes`` (a pytree prefix of them):
    ``P('batch')`` on the batched ones, replicated on the rest. Use with
    ``jax.device_put(args, batch_shardings(in_axes, mesh))``."""
    import jax
    from jax.sharding import NamedSharding, PartitionSpec

    return jax.tree_util.tree_map(
        lambda s: NamedSharding(mesh, s),
        _specs(in_axes),
        is_leaf=lambda x: isinstance(x, PartitionSpec),
    )


def shard_vmap(fn: Callable, in_axes: tuple, mesh: Any) -> Callable:
    """``jit(vmap(fn, in_axes))`` with the batch split over ``mesh``'s devices.

    ``in_axes``: one entry per positional argument, each 0, None or a pytree of them
    (e.g. `terrain.batch_model`'s for an ``mjx.Model``). Every output gets the batch
    axis 0, sharded the same way. The batch size must be a multiple of the mesh size.
    Arguments must already have :func:`batch_shardings` (``jax.device_put``) when the
    compiled program is called.
    """
    import jax
    from jax.sharding import NamedSharding
    from jax.sharding import PartitionSpec as P

    in_axes = tuple(in_axes)
    local = jax.vmap(fn, in_axes=in_axes)
    sharded = jax.shard_map(
        local,
        mesh=mesh,
        in_specs=_specs(in_axes),
        out_specs=P(BATCH_AXIS),
        check_vma=False,
    )
    return jax.jit(
        sharded,
        in_shardings=batch_shardings(in_axes, mesh),
        out_shardings=NamedSharding(mesh, P(BATCH_AXIS)),
    )
