"""``gd.safe_closing``: the lightest damping, or the shortest rise time, at which a dynamic closing still ends in the quasi-static grasp.

The default knob (``knob="damping"``) is a factor f on the damping of a
:class:`~gripdesign.dynamics.params.Dynamics` (``scaled_damping(f)``: both the joints' and the disc's). With the tension's step, an
overdamped finger turns at about T r1 / c (c its damping), so 1/f is the closing speed relative
to the reference hand; the complete model's closing does not change with f (its metric is the
ratio of the disc's damping to a joint's, which the scaling keeps). A closing at f is *safe*
when it ends in the complete model's grasp from the same start (``matches_complete``) and the
complete model holds the disc.

For every case, the factors are searched on a log scale between ``lo`` (fast) and ``hi``
(slow): f = hi is closed first (unsafe: no speed in the range saves it), then f = lo (safe:
every tested speed is safe), then ``iterations`` bisections of log f between an unsafe and a
safe factor. Every stage is one batch of :func:`~gripdesign.dynamics.closing.simulate_closing`
closings (one model per running case), and the complete model's closings are run once. The
outcome need not be monotone in f: the factor found is a boundary between a safe and an unsafe
factor, with both ends of the range checked. The margin is log10(hi / f_safe), the decades of
speed-up over the slowest closing that the design tolerates.

The other knob (``knob="rise_time"``) is the rise time t_r of the tension's ramp
T(t) = T min(1, t / t_r) at the damping of ``dynamics`` as given (t0): a longer ramp closes more
slowly, so the search is the same with t_r in place of f (safe at ``hi``, the slowest ramp; the
shortest safe t_r between ``lo`` and ``hi``), and ``limits.t_max`` is lengthened by t_r.
"""

from __future__ import annotations

import math
from enum import IntEnum
from typing import NamedTuple

import numpy as np

from gripdesign.dynamics.closing import (
    ClosingOutcome, RestCriteria, check_inputs, close_cases, compare_complete, complete_closings, prepare_cases,
)
from gripdesign.dynamics.engines import DEFAULT_ENGINE
from gripdesign.dynamics.params import QUASI_STATIC


class SafeStatus(IntEnum):
    """How the search of a case ended."""

    FOUND = 0  # a safe factor and an unsafe one below it, ``iterations`` bisections apart
    EVERY_SPEED_SAFE = 1  # safe at ``lo``, the fastest tested closing
    NO_SPEED_SAVES = 2  # not safe even at ``hi``, the slowest tested closing
    NO_GRASP = 3  # the complete (quasi-static) model holds no disc here: nothing to keep


SAFE_STATUSES = tuple(s.name.lower() for s in SafeStatus)


#: The knobs :func:`safe_closing` searches, and the range (lo, hi) each searches by default: a factor on the
#: damping of ``dynamics``, or the rise time of the tension's ramp (t0) at that damping.
KNOB_RANGES = {"damping": (0.01, 1.0), "rise_time": (0.1, 100.0)}
KNOBS = tuple(KNOB_RANGES)


class SafeClosing(NamedTuple):
    """Results of :func:`safe_closing`, each with the broadcast shape of design and radius.

    status         :class:`SafeStatus` codes (int)
    factor         the knob's fastest value found safe: the lightest damping factor, or the shortest rise time (t0)
                   (``lo`` where every speed is safe; NaN where none is, or no grasp)
    unsafe_factor  the slowest value tested below it that was not safe (NaN where every speed is safe, or no grasp)
    margin         log10(hi / factor): decades of speed-up tolerated (-inf where no speed saves it; NaN: no grasp)
    complete_outcome  the complete model's outcome name from the default start
    """

    status: np.ndarray
    factor: np.ndarray
    unsafe_factor: np.ndarray
    margin: np.ndarray
    complete_outcome: np.ndarray


def check_range(lo, hi, iterations, what: str = "damping factor"):
    for name, v in (("lo", lo), ("hi", hi)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
            raise ValueError(f"invalid {name}: must be a finite {what} > 0 (got {v!r})")
    if not lo < hi:
        raise ValueError(f"invalid lo: must be below hi (got lo {lo!r}, hi {hi!r})")
    if isinstance(iterations, bool) or not isinstance(iterations, int) or not 0 <= iterations <= 30:
        raise ValueError(f"invalid iterations: must be an integer in [0, 30] (got {iterations!r})")


def check_knob(knob):
    if not isinstance(knob, str) or knob not in KNOBS:
        raise ValueError(f"invalid knob: must be one of {', '.join(KNOBS)} (got {knob!r})")


def safe_closing(design, radius, *, dynamics=QUASI_STATIC, knob: str = "damping", lo: float | None = None, hi: float | None = None,
                 iterations: int = 5, open_angle: float = 0.05, limits: RestCriteria = RestCriteria(), engine=DEFAULT_ENGINE,
                 threads: int | None = None) -> SafeClosing:
    """The fastest closing of ``design`` on ``radius`` that is still safe: the lightest damping factor on ``dynamics``
    (``knob="damping"``), or the shortest rise time of the tension's ramp at the damping of ``dynamics`` (``"rise_time"``, t0).

    ``design`` fields and ``radius`` broadcast (one search per case); ``lo`` < ``hi``: the range
    searched (default :data:`KNOB_RANGES`: damping factors 0.01 .. 1 of the validation's hand, rise
    times 0.1 .. 100 t0); ``iterations``: bisections of the log of the knob (the value is found
    within (hi/lo)^(1/2^iterations)); ``limits.t_max`` is stretched by f where f > 1 (a closing's
    time grows with its damping), lengthened by the rise time for the rise-time knob. The disc
    starts where the complete model's closing starts. Module docstring for the method.
    ``ValueError`` (before any simulation) for a bad knob, range, dynamics, design or radius.
    """
    check_knob(knob)
    lo = KNOB_RANGES[knob][0] if lo is None else lo
    hi = KNOB_RANGES[knob][1] if hi is None else hi
    check_range(lo, hi, iterations, "damping factor" if knob == "damping" else "rise time")
    check_inputs(dynamics, open_angle, limits)
    designs, radii, shape, starts = prepare_cases(design, radius, None, open_angle)
    n = len(designs)
    complete = _take(complete_closings(designs, radii, starts, dynamics), np.arange(n))
    names = compare_complete(designs, radii, starts, dynamics, np.zeros((n, 2)), np.zeros((n, 4)), np.full(n, "", object), np.zeros(n, bool), complete)[0]
    grasp = names != "failed"

    def safe(idx, values):
        """Whether the closings of cases ``idx`` at the knob's ``values`` end in the complete model's grasp."""
        sub = lambda a: [a[i] for i in idx]  # noqa: E731
        if knob == "damping":
            factors, rise, lim = values, None, limits._replace(t_max=limits.t_max * max(1.0, float(np.max(values))))
        else:
            factors, rise, lim = np.ones(idx.size), values, limits._replace(t_max=limits.t_max + float(np.max(values)))
        e = close_cases(sub(designs), radii[idx], starts[idx], dynamics, factors, open_angle, lim, engine, threads, rise)
        held = e.status == ClosingOutcome.HELD
        part = _take(complete, idx)
        return compare_complete(sub(designs), radii[idx], starts[idx], dynamics, e.position, e.theta, e.contact_mode, held, part)[1] & held

    status = np.where(grasp, int(SafeStatus.FOUND), int(SafeStatus.NO_GRASP))
    good, bad = np.full(n, np.nan), np.full(n, np.nan)
    idx = np.flatnonzero(grasp)
    if idx.size:
        ok = safe(idx, np.full(idx.size, float(hi)))
        status[idx[~ok]] = SafeStatus.NO_SPEED_SAVES
        good[idx[ok]] = hi
        idx = idx[ok]
    if idx.size:
        ok = safe(idx, np.full(idx.size, float(lo)))
        status[idx[ok]] = SafeStatus.EVERY_SPEED_SAFE
        good[idx[ok]] = lo
        bad[idx[~ok]] = lo
        idx = idx[~ok]
    for _ in range(iterations if idx.size else 0):
        mid = np.sqrt(good[idx] * bad[idx])
        ok = safe(idx, mid)
        good[idx[ok]] = mid[ok]
        bad[idx[~ok]] = mid[~ok]
    margin = np.where(status == SafeStatus.NO_SPEED_SAVES, -np.inf, np.log10(hi / good))
    margin = np.where(status == SafeStatus.NO_GRASP, np.nan, margin)
    return SafeClosing(status.reshape(shape), good.reshape(shape), bad.reshape(shape), margin.reshape(shape), names.reshape(shape))


class _Ends(NamedTuple):
    """The fields of a complete-model result that :func:`~gripdesign.dynamics.closing.compare_complete` reads."""

    outcome: np.ndarray
    position: np.ndarray
    theta: np.ndarray
    active: np.ndarray
    ends: np.ndarray


def _take(analysis, idx):
    """The rows ``idx`` of a batched complete-model result (the case its leading axis)."""
    return _Ends(*(np.asarray(getattr(analysis, k))[idx] for k in _Ends._fields))
