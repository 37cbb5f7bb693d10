"""Design parameters of the two-fingered, tendon-driven hand (docs/model.md section 1).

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
      rho_slope   slope of the distal torque-ratio profile, 1/rad: rho(th2) = rho + rho_slope*th2
                  (0: the study's constant rho); rho(th2) > 0 on [0, pi] is required
      l1_right, l2_right, rho_right, rho_slope_right, k_a_right, k_b_right
                  the right finger's values, ``None`` (or NaN) = the same as the left finger's
      mu          Coulomb friction coefficient of the finger contacts (>= 0; 0: frictionless,
                  the study's assumption); read by the friction model only (docs/friction.md)
      mu_palm     friction coefficient of the palm contact (>= 0), ``None`` (or NaN) = ``mu``

    ``rho``, ``rho_slope``, ``l1``, ``l2``, ``k_a``, ``k_b`` are the left finger's, and both
    fingers' where the ``*_right`` field is None; read a finger through :func:`finger`.

    A stop enforces theta1 >= theta_lim (docs/model.md section 4): the proximal link
    cannot be pushed open past it and becomes a fixed wall there.

    The distal pulley's effective radius is r2(th2) = rho(th2) r1, so the distal joint
    torque is rho(th2) (units of T r1) and the tendon's potential term is
    R2(th2) = int_0^th2 rho = rho th2 + rho_slope th2^2 / 2.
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
    rho_slope: Any = 0.0
    l1_right: Any = None
    l2_right: Any = None
    rho_right: Any = None
    rho_slope_right: Any = None
    k_a_right: Any = None
    k_b_right: Any = None
    mu: Any = 0.0
    mu_palm: Any = None


_POSITIVE = ("base", "rho", "l1", "l2")
_NONNEGATIVE = ("thickness", "k_a", "k_b")
_STOPS = ("stop_left", "stop_right")
#: The per-finger fields, left (= both fingers') name and right name.
FINGER_FIELDS = ("l1", "l2", "rho", "rho_slope", "k_a", "k_b")
RIGHT_FIELDS = tuple(f"{f}_right" for f in FINGER_FIELDS)
#: Sentinel stored in a normalized :class:`Design` for "the right finger's value is the left's".
SAME_AS_LEFT = math.nan
#: The friction fields (docs/friction.md); ``mu_palm`` None (NaN once normalized) means ``mu``.
FRICTION_FIELDS = ("mu", "mu_palm")
#: th2 range over which a torque-ratio profile must stay positive (rad).
PROFILE_RANGE = (0.0, math.pi)


class Finger(NamedTuple):
    """One finger's parameters (fields as in :class:`Design`)."""

    l1: Any
    l2: Any
    rho: Any
    rho_slope: Any
    k_a: Any
    k_b: Any


def finger(design: Design, side: int) -> Finger:
    """The parameters of finger ``side`` (0 = left, 1 = right) of ``design``.

    A right field that is ``None`` or NaN (:data:`SAME_AS_LEFT`) takes the left value;
    the selection is a ``jnp.where``, so gradients flow to whichever field is used.
    """
    left = [getattr(design, f) for f in FINGER_FIELDS]
    if side == 0:
        return Finger(*left)
    if side != 1:
        raise ValueError(f"invalid side: must be 0 (left) or 1 (right) (got {side!r})")
    out = []
    for lv, name in zip(left, RIGHT_FIELDS):
        rv = getattr(design, name)
        out.append(lv if rv is None else jnp.where(jnp.isnan(rv), lv, rv))
    return Finger(*out)


def is_symmetric(design: Design) -> bool:
    """True if the right finger equals the left one (every right field None, NaN or equal).

    For concrete designs only; a traced right field counts as asymmetric (it may vary).
    Stops are not compared: they act only as constraints and never move a free equilibrium.
    """
    for lname, rname in zip(FINGER_FIELDS, RIGHT_FIELDS):
        rv = getattr(design, rname)
        if rv is None:
            continue
        lv = getattr(design, lname)
        if not (_is_concrete(rv) and _is_concrete(lv)):
            return False
        r = np.asarray(rv, dtype=float)
        if not np.all(np.isnan(r) | (r == np.asarray(lv, dtype=float))):
            return False
    return True


def _finger_value(design: Design, name: str, side: int):
    """One finger's concrete value of ``name`` as a float array (numpy: no XLA work for validation)."""
    left = np.asarray(getattr(design, name), dtype=float)
    if side == 0:
        return left
    right = getattr(design, f"{name}_right")
    if right is None:
        return left
    right = np.asarray(right, dtype=float)
    return np.where(np.isnan(right), left, right)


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


def _validate_friction(design: Design) -> None:
    for name in FRICTION_FIELDS:
        v = getattr(design, name)
        if v is None or not _is_concrete(v):
            continue
        a = np.asarray(v, dtype=float)
        # a normalized mu_palm's NaN means "the same as mu"; an explicit NaN mu is refused
        ok = np.isfinite(a) & (a >= 0)
        if name == "mu_palm":
            ok = ok | np.isnan(a)
        _check(name, v, ok, "a finite number >= 0" + (" (or None for mu's value)" if name == "mu_palm" else ""))


def palm_friction(design: Design):
    """The palm's friction coefficient: ``mu_palm`` where set, else ``mu``."""
    if design.mu_palm is None:
        return design.mu
    return jnp.where(jnp.isnan(design.mu_palm), design.mu, design.mu_palm)


def validate(design: Design, radius=None) -> None:
    """Raise ``ValueError`` naming the first parameter outside its allowed range.

    Tracers (inside ``jit``/``grad``) are skipped: validation is for concrete inputs.
    """
    if isinstance(radius, tuple) and hasattr(radius, "_fields"):  # an object shape (gripdesign.objects) where a disc radius is due
        raise ValueError(f"invalid radius: must be a finite number > 0, a disc radius: this model takes discs only, an object shape "
                         f"goes to the complete model, gd.analyze_complete(design, shape) (got {type(radius).__name__})")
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
    v = design.rho_slope
    if _is_concrete(v):
        _check("rho_slope", v, np.isfinite(np.asarray(v, dtype=float)), "a finite number")
    for name in RIGHT_FIELDS:
        v = getattr(design, name)
        if v is None or not _is_concrete(v):
            continue
        a = np.asarray(v, dtype=float)
        left = name[: -len("_right")]
        rule = {"rho_slope": "a finite number", "k_a": "a finite number >= 0", "k_b": "a finite number >= 0"}.get(left, "a finite number > 0")
        ok = {"rho_slope": np.isfinite(a), "k_a": np.isfinite(a) & (a >= 0), "k_b": np.isfinite(a) & (a >= 0)}.get(left, np.isfinite(a) & (a > 0))
        _check(name, v, np.isnan(a) | ok, rule + " (or None for the left finger's value)")
    _validate_friction(design)
    for side, suffix in ((0, ""), (1, "_right")):
        if not all(_is_concrete(getattr(design, k)) for k in ("rho", "rho_slope", "rho_right", "rho_slope_right")):
            continue
        rho, slope = (_finger_value(design, k, side) for k in ("rho", "rho_slope"))
        # rho(th2) is linear, so it is positive on [0, pi] iff it is at both ends
        end = rho + slope * PROFILE_RANGE[1]
        _check(
            "rho_slope" + suffix,
            slope,
            end > 0,
            f"> -rho{suffix}/pi, so that the torque ratio rho{suffix} + rho_slope{suffix}*th2 stays > 0 for th2 in [0, pi]",
        )


def normalize(design: Design, dtype=None) -> Design:
    """Fill ``None`` stops with :data:`NO_STOP`, ``None`` right-finger fields with
    :data:`SAME_AS_LEFT` (NaN), and cast every field to ``dtype``.

    ``None`` ``mu_palm`` becomes NaN ("the same as mu", :func:`palm_friction`).
    Every normalized design has the same pytree structure. A right field stays "the
    left's" rather than a copy of its value, so ``normalize(d)._replace(rho=...)`` still
    changes both fingers of a symmetric design; :func:`finger` resolves it.

    ``dtype=None`` takes the JAX default float type of the inputs (float64 with x64).
    """
    fields = {}
    for name, v in design._asdict().items():
        if v is None:
            v = SAME_AS_LEFT if name in RIGHT_FIELDS or name == "mu_palm" else NO_STOP
        fields[name] = v
    if dtype is None:
        dtype = jnp.result_type(*[jnp.asarray(v).dtype if hasattr(v, "dtype") else float for v in fields.values()])
        if not jnp.issubdtype(dtype, jnp.floating):
            dtype = jnp.result_type(float)
    return Design(**{k: jnp.asarray(v, dtype=dtype) for k, v in fields.items()})


def has_stop(stop):
    """True where a finite stop angle is set."""
    return jnp.isfinite(stop)


def any_stop(*stops) -> bool:
    """Whether a batch's stop angles ``stops`` (arrays, scalars or None) set any stop, on the host
    (no jnp op: each would compile a program); a traced one counts as set."""
    for s in stops:
        if s is None:
            continue
        if isinstance(s, jax.core.Tracer) or np.any(np.isfinite(np.asarray(s, dtype=float))):
            return True
    return False


def safe_stop(stop):
    """The stop angle where set, 0 elsewhere (keeps arithmetic and gradients finite)."""
    return jnp.where(has_stop(stop), stop, 0.0)
