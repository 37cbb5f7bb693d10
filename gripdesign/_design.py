"""Design parameters of the two-fingered, tendon-driven hand (MODEL.md section 1).

All quantities are non-dimensional: lengths in units of the proximal pulley radius
r1, joint stiffnesses in units of T*r1, angles in radians.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

#: Sentinel stored in a :class:`Design` for "this finger has no proximal stop".
NO_STOP = -math.inf


class Design(NamedTuple):
    """A hand design: a pytree whose every field may be a scalar or an array.

    Fields (defaults are the study's):
      base        b_r, palm width = distance between the proximal joints (> 0)
      rho         torque ratio r2/r1 (> 0)
      l1, l2      proximal / distal link lengths (> 0)
      thickness   t, offset of the contact surface from the joint line (>= 0)
      k_a, k_b    proximal / distal joint spring stiffness, units T*r1/rad (>= 0)
      stop_left   theta_lim_L in [0, pi/2), or ``None`` / ``-inf`` for no stop
      stop_right  theta_lim_R in [0, pi/2), or ``None`` / ``-inf`` for no stop

    A stop enforces theta1 >= theta_lim (MODEL.md section 4): the proximal link
    cannot be pushed open past it and becomes a fixed wall there.
    """

    base: Any = 6.0
    rho: Any = 1.0
    l1: Any = 12.0
    l2: Any = 12.0
    thickness: Any = 0.5
    k_a: Any = 0.0
    k_b: Any = 0.0
    stop_left: Any = None
    stop_right: Any = None


_POSITIVE = ("base", "rho", "l1", "l2")
_NONNEGATIVE = ("thickness", "k_a", "k_b")
_STOPS = ("stop_left", "stop_right")


def _is_concrete(x) -> bool:
    return not isinstance(x, jax.core.Tracer)


def _check(name: str, value, ok, rule: str) -> None:
    if not bool(np.all(ok)):
        raise ValueError(f"invalid {name}: must be {rule} (got {_show(value)})")


def _show(value) -> str:
    arr = np.asarray(value)
    if arr.ndim == 0:
        return repr(arr.item())
    return f"array of shape {arr.shape}"


def validate(design: Design, radius=None) -> None:
    """Raise ``ValueError`` naming the first parameter outside its allowed range.

    Tracers (inside ``jit``/``grad``) are skipped: validation is for concrete inputs.
    """
    if radius is not None and _is_concrete(radius):
        r = np.asarray(radius, dtype=float)
        _check("radius", radius, np.isfinite(r), "a finite number > 0")
        _check("radius", radius, r > 0, "a finite number > 0")
    for name in _POSITIVE:
        v = getattr(design, name)
        if _is_concrete(v):
            a = np.asarray(v, dtype=float)
            _check(name, v, np.isfinite(a) & (a > 0), "a finite number > 0")
    for name in _NONNEGATIVE:
        v = getattr(design, name)
        if _is_concrete(v):
            a = np.asarray(v, dtype=float)
            _check(name, v, np.isfinite(a) & (a >= 0), "a finite number >= 0")
    for name in _STOPS:
        v = getattr(design, name)
        if v is None or not _is_concrete(v):
            continue
        a = np.asarray(v, dtype=float)
        ok = (a == NO_STOP) | (np.isfinite(a) & (a >= 0) & (a < math.pi / 2))
        _check(name, v, ok, "in [0, pi/2) rad (or None for no stop)")


def normalize(design: Design, dtype=None) -> Design:
    """Fill ``None`` stops with the :data:`NO_STOP` sentinel and cast every field to ``dtype``.

    ``dtype=None`` takes the JAX default float type of the inputs (float64 with x64).
    """
    fields = {}
    for name, v in design._asdict().items():
        if v is None:
            v = NO_STOP
        fields[name] = v
    if dtype is None:
        dtype = jnp.result_type(*[jnp.asarray(v).dtype if hasattr(v, "dtype") else float for v in fields.values()])
        if not jnp.issubdtype(dtype, jnp.floating):
            dtype = jnp.result_type(float)
    return Design(**{k: jnp.asarray(v, dtype=dtype) for k, v in fields.items()})


def has_stop(stop):
    """True where a finite stop angle is set."""
    return jnp.isfinite(stop)


def safe_stop(stop):
    """The stop angle where set, 0 elsewhere (keeps arithmetic and gradients finite)."""
    return jnp.where(has_stop(stop), stop, 0.0)
