r"""The derivative-free objectives of :func:`gripdesign.optimize`, and their compass search.

Some objectives are piecewise constant in the design: ``min-mu``, the smallest friction
coefficient at which the friction model holds every radius of ``radii``
(:func:`gripdesign.drivers.pad.smallest_mu`, a bisection on mu: its value moves in steps of the
bisection's tolerance, and the friction model carries no gradient for mu > 0). Gradient ascent
cannot climb such an objective; it is searched instead by the compass search of
:mod:`gripdesign.drivers.optimize.compass` in the box-normalized variables.

:data:`SEARCH_OBJECTIVES` maps (model name, objective name) to a score ``score(designs,
settings) -> values (S,)``, maximized, as :data:`~gripdesign.drivers.optimize.registry.EVALUATORS`
maps the gradient objectives: a model's name is a key, nothing branches on it.
"""

from __future__ import annotations

import numpy as np

from gripdesign.design import Design, validate
from gripdesign.models import FRICTION
from gripdesign.models.protocol import get_model
from gripdesign.drivers.pad import check_pad_args, smallest_mu
from gripdesign.drivers.optimize.compass import compass_search
from gripdesign.drivers.optimize.checks import check_positive_int, parse_bounds, parse_vary
from gripdesign.drivers.optimize.report import OptimizeResult

#: (model name, objective name) -> score(designs (fields (S,)), settings dict) -> (S,) values, maximized.
SEARCH_OBJECTIVES: dict = {}


def register_search_objective(model_name: str, objective: str, score) -> None:
    """Make ``optimize`` search ``objective`` (derivative-free) for the model registered as ``model_name``."""
    SEARCH_OBJECTIVES[(model_name, objective)] = score


def is_search_objective(objective) -> bool:
    """Whether ``objective`` (a name) is a derivative-free objective of some model."""
    return isinstance(objective, str) and any(name == objective for _, name in SEARCH_OBJECTIVES)


def check_search_model(model, objective):
    """(model object, score) of a search objective; ``ValueError`` naming ``model`` where it is not served."""
    m = get_model(model)
    score = SEARCH_OBJECTIVES.get((m.name, objective))
    if score is None:
        served = sorted(k for k, o in SEARCH_OBJECTIVES if o == objective)
        raise ValueError(f"invalid model: {objective} is served for the model{'s' if len(served) > 1 else ''} {', '.join(served)} (got {m.name})")
    return m, score


def min_mu_score(designs: Design, settings: dict) -> np.ndarray:
    """``min-mu``: minus the smallest mu holding every radius of ``settings["radii"]``; a design not
    held at ``mu_max`` scores -2 mu_max (below every design that is)."""
    mu_max = settings.get("mu_max", 2.0)
    res = smallest_mu(designs, settings["radii"], mu_max=mu_max, tol=settings.get("tol", 0.01), firm=settings.get("firm", False))
    return np.where(np.isfinite(res.mu), -res.mu, -2.0 * mu_max)


register_search_objective(FRICTION.name, "min-mu", min_mu_score)
#: How each search objective's maximized score reads as the value reported (min-mu: the needed mu).
REPORTED = {"min-mu": lambda score: -score}


def compass_optimize(objective: str, vary=("base", "rho"), bounds=None, *, design: Design | None = None, model="friction", starts: int = 4,
                     steps: int = 6, seed: int = 0, radii=(8.0,), mu_max: float = 2.0, tol: float = 0.01, firm: bool = False,
                     progress=None) -> OptimizeResult:
    """Search the derivative-free ``objective`` over ``vary`` in ``bounds`` (module docstring).

    ``vary``, ``bounds``, ``design``, ``starts``, ``steps``, ``seed``, ``progress(step, best, 0)`` as in
    :func:`gripdesign.optimize`; ``radii``, ``mu_max``, ``tol``, ``firm``: :func:`~gripdesign.drivers.pad.smallest_mu`'s.
    The result's ``value`` and ``history`` are the objective as named (min-mu: the needed mu, minimized);
    ``gradient`` is empty."""
    m, score = check_search_model(model, objective)
    vary = parse_vary(vary)
    box = parse_bounds([f"{k}={a}:{b}" for k, (a, b) in bounds.items()] if isinstance(bounds, dict) else bounds, vary)
    check_positive_int("starts", starts)
    check_positive_int("steps", steps, 0)
    check_positive_int("seed", seed, 0)
    settings = dict(radii=tuple(float(r) for r in check_pad_args(radii, mu_max, tol)), mu_max=float(mu_max), tol=float(tol), firm=bool(firm))
    design = Design() if design is None else design
    validate(design)
    lo, hi = (np.array([box[n][i] for n in vary], float) for i in (0, 1))
    read = REPORTED.get(objective, lambda s: s)

    def scores(us):
        x = lo + us * (hi - lo)
        return score(design._replace(**{n: x[:, i] for i, n in enumerate(vary)}), settings)

    c = compass_search(scores, len(vary), starts=starts, steps=steps, seed=seed,
                       progress=None if progress is None else lambda k, best, _: progress(k, float(read(best)), 0.0))
    i = int(np.argmax(c.best))
    x = lo + c.u[i] * (hi - lo)
    out = {n: None if v is None else float(v) for n, v in design._replace(**{n: float(x[j]) for j, n in enumerate(vary)})._asdict().items()}
    return OptimizeResult(objective=objective, design=out, value=float(read(c.best[i])), gradient={}, history=[float(read(v)) for v in c.history],
                          grad_norm=[], values=np.asarray([read(c.best)]), starts=lo + c.u0 * (hi - lo), final=lo + c.u * (hi - lo),
                          converged=c.converged, steps=c.steps, model=m.name, verification=None)
