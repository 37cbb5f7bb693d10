"""The one chunk / pad / bucket / shard map of every batched driver (``analyze``, the complete
model, ``sweep``'s chunks, ``optimize``'s design batches).

A compiled batch program is expensive (a cold XLA compile costs 25-60 s on 2 cores), padding a
batch costs milliseconds: inputs are cut into chunks of a few fixed sizes, the last chunk padded
with its last row, and each chunk placed across the visible devices.
"""

from __future__ import annotations

import jax
import numpy as np

#: Smallest compiled batch: scalars and small batches all share one compilation.
MIN_BUCKET = 16
#: Largest compiled batch of :func:`gripdesign.analyze`; larger inputs run in chunks of this size.
MAX_BATCH = 4096
#: The batch sizes ``analyze`` compiles: every input pads to one of these, so a session meets at most four shapes.
BUCKETS = (MIN_BUCKET, 128, 1024, MAX_BATCH)


def bucket_size(n: int, cap: int | None = None) -> int:
    """Batch size to compile for ``n`` points: the smallest of :data:`BUCKETS` that holds them (beyond: the
    next power of two), at most ``cap``."""
    size = next((b for b in BUCKETS if b >= n), None)
    if size is None:  # beyond the buckets (a sweep with a larger --chunk-size): the next power of two
        size = 1 << max(n - 1, 0).bit_length()
    return size if cap is None else max(1, min(size, cap))


def padded_rows(start: int, size: int, n: int) -> np.ndarray:
    """Row indices of the chunk of ``size`` rows from ``start`` of ``n``: past the end, the last row again."""
    return np.minimum(np.arange(start, start + size), max(n - 1, 0))


def chunked_map(fn, n: int, size: int, *trees):
    """``fn`` over ``trees`` (leading axis: ``n`` rows) in chunks of exactly ``size`` rows, as numpy.

    Each chunk is padded with the last row (:func:`padded_rows`), so ``fn`` sees one shape and
    compiles once; the results are fetched to the host, cut to ``n`` rows and concatenated.
    """
    pieces = []
    for start in range(0, max(n, 1), size):
        take = padded_rows(start, size, n)
        out = fn(*(jax.tree_util.tree_map(lambda a, t=take: a[t], tree) for tree in trees))
        pieces.append(jax.tree_util.tree_map(lambda a, k=min(size, n - start): np.asarray(a)[:k], jax.device_get(out)))
    return pieces[0] if len(pieces) == 1 else jax.tree_util.tree_map(lambda *a: np.concatenate(a), *pieces)


def shard_batch(*trees):
    """Place arrays whose leading axis is the batch across every visible device (when it divides evenly).

    ``analyze`` and ``sweep`` both go through here, so equal batch sizes share one compilation.
    """
    devices = jax.devices()
    n = jax.tree_util.tree_leaves(trees)[0].shape[0]
    if n % len(devices):
        return trees
    mesh = jax.sharding.Mesh(np.asarray(devices), ("batch",))
    return jax.device_put(trees, jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("batch")))
