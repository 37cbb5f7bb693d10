"""``optimize --objective safe-closing``: a derivative-free search for the design that tolerates the fastest closing.

The objective is :func:`~gripdesign.dynamics.safe.safe_closing`'s margin, log10(hi / f_safe) at
one radius: piecewise constant (the bisection's grid of factors) and discontinuous where the
end state changes, so it has no useful gradient and the gradient ascent of
:func:`gripdesign.drivers.optimize.optimize` cannot climb it. It is searched instead by a
compass (coordinate pattern) search in the box-normalized variables u in [0, 1]^n: from each
of ``starts`` random points (seed ``seed``), every step closes the 2n neighbours u +- h e_i of
every start in one batch, moves a start to its best neighbour when that is strictly better, and
halves its h otherwise (h starts at ``step``). A design that no speed saves scores -inf, one the
quasi-static model does not hold -inf too. The search stops after ``steps`` steps or when every
h is below ``min_step``; each evaluated design is cached, so a point is never closed twice.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from gripdesign.dynamics.closing import RestCriteria
from gripdesign.dynamics.params import QUASI_STATIC
from gripdesign.dynamics.safe import KNOB_RANGES, SAFE_STATUSES, check_knob, check_range, safe_closing


class SafeSearch(NamedTuple):
    """The best design of :func:`optimize_safe_closing`: its ``design`` (a Design of floats), ``margin``
    (decades of speed-up over ``hi``), the knob's fastest safe value ``factor`` (a damping factor or a rise time) and the search's ``status``
    name, the number of designs closed (``evaluations``), and every start's best margin (``start_margins``)."""

    design: object
    margin: float
    factor: float
    status: str
    evaluations: int
    start_margins: list


def _score(margin):
    m = np.asarray(margin, float)
    return np.where(np.isfinite(m), m, -np.inf)


def optimize_safe_closing(radius: float, vary=("base", "rho"), bounds=None, *, design=None, starts: int = 4, steps: int = 6, step: float = 0.25,
                          min_step: float = 0.03, seed: int = 0, dynamics=QUASI_STATIC, knob: str = "damping", lo: float | None = None,
                          hi: float | None = None, iterations: int = 4, limits: RestCriteria = RestCriteria(), progress=None) -> SafeSearch:
    """Maximize the safe-closing margin at ``radius`` over ``vary`` in the box ``bounds`` (module docstring).

    ``vary``, ``bounds`` and ``design`` as in :func:`gripdesign.drivers.optimize.optimize` (the
    study's box by default; the fixed fields from ``design``); ``dynamics``, ``lo``, ``hi``,
    ``knob``, ``lo``, ``hi`` (default the knob's range), ``iterations``, ``limits``: those of
    :func:`~gripdesign.dynamics.safe.safe_closing`.
    ``progress(step, best_margin, evaluations)`` after every step. ``ValueError`` naming a bad argument.
    """
    from gripdesign.design import Design, validate
    from gripdesign.drivers.optimize.checks import check_positive_int, parse_bounds, parse_vary

    vary = parse_vary(vary)
    if "rho_slope" in vary or "rho_slope_right" in vary:
        raise ValueError("invalid vary: safe-closing simulates a fixed tendon (constant moment arms); rho_slope cannot vary")
    box = parse_bounds([f"{k}={a}:{b}" for k, (a, b) in bounds.items()] if isinstance(bounds, dict) else bounds, vary)
    check_positive_int("starts", starts)
    check_positive_int("steps", steps, 0)
    for name, v in (("step", step), ("min_step", min_step)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and 0 < v <= 1):
            raise ValueError(f"invalid {name}: must be a number in (0, 1] (box-normalized units) (got {v!r})")
    if isinstance(radius, bool) or not isinstance(radius, (int, float)) or not (math.isfinite(radius) and radius > 0):
        raise ValueError(f"invalid radius: must be a finite number > 0 (got {radius!r})")
    check_knob(knob)
    lo, hi = (KNOB_RANGES[knob][k] if v is None else v for k, v in ((0, lo), (1, hi)))
    check_range(lo, hi, iterations, "damping factor" if knob == "damping" else "rise time")
    design = Design() if design is None else design
    validate(design)
    a = np.array([box[n][0] for n in vary], float)
    b = np.array([box[n][1] for n in vary], float)
    cache: dict = {}

    def evaluate(us):
        """Margins (and factors, statuses) of the box points ``us`` (k, n); new points closed in one batch."""
        keys = [tuple(np.round(u, 9)) for u in us]
        new = sorted({k for k in keys if k not in cache})
        if new:
            x = a + np.array(new) * (b - a)
            fields = {k: np.full(len(new), float(v)) for k, v in design._asdict().items() if v is not None}
            fields.update({n: x[:, i] for i, n in enumerate(vary)})
            res = safe_closing(Design(**fields), float(radius), dynamics=dynamics, knob=knob, lo=lo, hi=hi, iterations=iterations,
                               limits=limits)
            for j, k in enumerate(new):
                cache[k] = (float(res.margin[j]), float(res.factor[j]), SAFE_STATUSES[int(res.status[j])])
        return np.array([cache[k][0] for k in keys])

    u = np.random.default_rng(seed).uniform(size=(starts, len(vary)))
    best = _score(evaluate(u))
    h = np.full(starts, float(step))
    eye = np.eye(len(vary))
    for k in range(steps):
        live = np.flatnonzero(h >= min_step)
        if live.size == 0:
            break
        nb = np.clip(u[live, None, :] + h[live, None, None] * np.concatenate([eye, -eye])[None], 0.0, 1.0)  # (s, 2n, n)
        vals = _score(evaluate(nb.reshape(-1, len(vary)))).reshape(live.size, -1)
        j = np.argmax(vals, axis=1)
        better = vals[np.arange(live.size), j] > best[live]
        u[live[better]] = nb[better, j[better]]
        best[live[better]] = vals[better, j[better]]
        h[live[~better]] *= 0.5
        if progress is not None:
            progress(k + 1, float(np.max(best)), len(cache))
    i = int(np.argmax(best))
    margin, factor, status = cache[tuple(np.round(u[i], 9))]
    x = a + u[i] * (b - a)
    out = design._replace(**{n: float(x[j]) for j, n in enumerate(vary)})
    return SafeSearch(out, margin, factor, status, len(cache), [float(v) for v in best])
