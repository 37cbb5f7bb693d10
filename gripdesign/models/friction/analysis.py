"""The friction model's batched entry point, :func:`analyze_friction` (concrete inputs, host batches)."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from gripdesign.codes import ClosingStatus
from gripdesign.design import Design, validate
from gripdesign.models.complete.closing import default_start
from gripdesign.models.complete.options import CompleteOptions, check_options
from gripdesign.models.friction.batched import analyze_friction_host
from gripdesign.models.friction.pipeline import analyze_friction_point
from gripdesign.models.friction.result import FrictionAnalysis
from gripdesign.models.study.analysis import broadcast_inputs
from gripdesign.runtime.batching import bucket_size

#: Most points in one compiled batch of :func:`analyze_friction_vmapped`.
FRICTION_BATCH = 256


def check_friction_options(options: CompleteOptions) -> None:
    """The complete model's checks, and no finger-finger contact (its constraints carry no friction here)."""
    check_options(options)
    if options.finger_contact:
        raise ValueError("invalid finger_contact: the friction model takes finger_contact=False (finger-finger contacts are not frictional)")


@functools.partial(jax.jit, static_argnames=("options",))
def _batch(design, radius, start, options):
    def one(d, r, s):
        s = jnp.where(jnp.isnan(s), default_start(d, r), s)
        return analyze_friction_point(d, r, s, options)

    return jax.vmap(one)(design, radius, start)


def analyze_friction_vmapped(design: Design, radius, start, options: CompleteOptions) -> FrictionAnalysis:
    """:func:`analyze_friction_point` vmapped over n flat points (numpy, start NaN for the default)
    in one program per batch of FRICTION_BATCH: each batch runs as long as its slowest closing."""
    n = int(radius.shape[0])
    size = bucket_size(n, cap=FRICTION_BATCH)
    parts = []
    for lo in range(0, n, size):
        idx = np.minimum(np.arange(lo, lo + size), n - 1)  # the last batch padded with its last point
        out = _batch(Design(*(f[idx] for f in design)), radius[idx], start[idx], options)
        parts.append(jax.tree_util.tree_map(lambda a, m=min(size, n - lo): np.asarray(a)[:m], out))
    return jax.tree_util.tree_map(lambda *a: np.concatenate(a), *parts)


def analyze_friction(design: Design, radius, start=None, *, options: CompleteOptions | None = None, dtype=None, batched: bool = True) -> FrictionAnalysis:
    """Grasp of the friction model (docs/friction.md): the frictional closing from ``start``.

    As :func:`gripdesign.analyze_complete`: design fields, ``radius`` and ``start`` (..., 2)
    broadcast, ``None`` takes the default start; every leaf has the broadcast shape as its leading
    axes. Concrete inputs; for ``jit``/``vmap`` use :func:`analyze_friction_point`.

    ``batched``: the stages in task pools (:func:`~gripdesign.models.friction.batched.analyze_friction_host`);
    False: the kernel vmapped in one program per batch (:func:`analyze_friction_vmapped`), the
    reference the batched route is checked against (the same answers, many times slower)."""
    options = CompleteOptions() if options is None else options
    check_friction_options(options)
    validate(design, radius)
    if dtype is None and hasattr(radius, "dtype") and jnp.issubdtype(radius.dtype, jnp.floating):
        dtype = radius.dtype
    d, r, shape = broadcast_inputs(design, radius, dtype)
    given = start is not None
    s = np.asarray(start, dtype=float) if given else np.full(tuple(shape) + (2,), np.nan)
    if s.shape[-1:] != (2,) or (given and not np.all(np.isfinite(s))):
        raise ValueError(f"invalid start: must be finite numbers (x0, y0) on a last axis of length 2 (got shape {s.shape})")
    shape = tuple(jnp.broadcast_shapes(tuple(shape), s.shape[:-1]))
    n = int(np.prod(shape))
    flat_d = Design(*(np.broadcast_to(np.asarray(f), shape).reshape(n) for f in d))
    flat_r = np.broadcast_to(np.asarray(r), shape).reshape(n)
    flat_s = np.broadcast_to(s, shape + (2,)).reshape(n, 2).astype(flat_r.dtype)
    flat = jax.tree_util.tree_map(np.asarray, (analyze_friction_host if batched else analyze_friction_vmapped)(flat_d, flat_r, flat_s, options))
    if given:
        bad = np.flatnonzero(flat.closing_status == ClosingStatus.INVALID_START)
        if bad.size:
            x0, y0 = flat_s[bad[0]]
            raise ValueError(f"invalid start: the disc at ({x0:g}, {y0:g}) must clear the palm (y0 >= O_r) and the open fingers (distance >= O_r + t)")
    return jax.tree_util.tree_map(lambda a: jnp.asarray(a.reshape(shape + a.shape[1:])), flat)
