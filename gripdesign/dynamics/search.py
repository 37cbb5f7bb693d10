"""``optimize --objective safe-closing``: a derivative-free search for the design that tolerates the fastest closing.

The objective is :func:`~gripdesign.dynamics.safe.safe_closing`'s margin, log10(hi / f_safe) at
one radius: piecewise constant (the bisection's grid of factors) and discontinuous where the
end state changes, so it has no useful gradient and the gradient ascent of
:func:`gripdesign.drivers.optimize.optimize` cannot climb it. It is searched instead by the
compass search of :mod:`gripdesign.drivers.optimize.compass` in the box-normalized variables
(each step's new designs closed in one batch, none closed twice). A design that no speed saves
scores -inf, one the quasi-static model does not hold -inf too.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from gripdesign.drivers.optimize.compass import compass_search, point_key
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
    found: dict = {}

    def scores(us):
        """Margins of the box points ``us`` (k, n), closed in one batch; their factors and statuses kept."""
        x = a + us * (b - a)
        fields = {k: np.full(len(us), float(v)) for k, v in design._asdict().items() if v is not None}
        fields.update({n: x[:, i] for i, n in enumerate(vary)})
        res = safe_closing(Design(**fields), float(radius), dynamics=dynamics, knob=knob, lo=lo, hi=hi, iterations=iterations, limits=limits)
        for j, u in enumerate(us):
            found[point_key(u)] = (float(res.margin[j]), float(res.factor[j]), SAFE_STATUSES[int(res.status[j])])
        return _score(res.margin)

    c = compass_search(scores, len(vary), starts=starts, steps=steps, seed=seed, step=step, min_step=min_step, progress=progress)
    i = int(np.argmax(c.best))
    margin, factor, status = found[point_key(c.u[i])]
    x = a + c.u[i] * (b - a)
    out = design._replace(**{n: float(x[j]) for j, n in enumerate(vary)})
    return SafeSearch(out, margin, factor, status, c.evaluations, [float(v) for v in c.best])
