r"""The optimization loop: :func:`optimize`, a projected gradient ascent of many starts at once (optax).

The variables are box-normalized, $u = (x - lo)/(hi - lo) \in [0, 1]$; every start takes its step,
is projected back onto the box, and a step that falls off a cliff of the objective is undone
(:func:`_ascend`, its settings in :class:`_Stopping`).
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from gripdesign.design import RIGHT_FIELDS, Design, normalize, validate
from gripdesign.models.study.equilibria import SolverOptions
from gripdesign.drivers.metrics import VERIFY_STEP
from gripdesign.drivers.robust import Tolerance, parse_tolerance
from gripdesign.drivers.optimize.radius import RadiusSearch
from gripdesign.drivers.optimize.objectives import Objective, parse_objective
from gripdesign.drivers.optimize.registry import check_model, evaluate
from gripdesign.drivers.optimize.checks import (
    check_dist, check_positive_int, check_profile_box, check_radii, make_optimizer, parse_bounds, parse_vary,
)
from gripdesign.drivers.optimize.report import OptimizeResult, verified_best
from gripdesign.drivers.optimize.search import compass_optimize, is_search_objective


@functools.lru_cache(maxsize=None)
def _update_fn(optimizer_name: str, learning_rate: float, steps: int, decay: float):
    import optax

    lr = learning_rate if decay >= 1 else optax.cosine_decay_schedule(learning_rate, max(steps, 1), alpha=decay)
    opt = make_optimizer(optimizer_name, lr)

    def update(u, state, gu, scale):
        updates, state = opt.update(-gu, state, u)  # maximize
        return jnp.clip(u + scale * updates, 0.0, 1.0), state

    return opt, jax.jit(jax.vmap(update))


def _evaluate_u(u, lo, hi, template, vary, objective):
    """Objective (S,) and gradient in box-normalized units (S, n_vars) at u (S, n_vars)."""
    x = lo[None, :] + np.asarray(u) * (hi - lo)[None, :]
    s = x.shape[0]
    fields = {k: jnp.broadcast_to(v, (s,)) for k, v in template._asdict().items()}
    fields.update({n: jnp.asarray(x[:, i]) for i, n in enumerate(vary)})
    v, g = evaluate(Design(**fields), objective)
    gu = np.stack([np.asarray(getattr(g, n)) for n in vary], axis=1) * (hi - lo)[None, :]
    return np.asarray(v), np.where(np.isfinite(gu), gu, 0.0)


def optimize(
    objective="max-radius", vary=("base", "rho"), bounds=None, *, design: Design | None = None, starts: int = 16, steps: int = 40,
    learning_rate: float = 0.03, decay: float = 0.1, optimizer: str = "adam", radii=(8.0,), log: bool = False, penalty: float = 1.0,
    search: RadiusSearch = RadiusSearch(), options: SolverOptions = SolverOptions(), range_radii=(4.0, 12.0, 41), dist=(6.0, 10.0, 8),
    log_floor: float = math.log(1e-4), tol=Tolerance(radius=0.2), samples: int = 16, robust_seed: int = 0, per_finger: bool = True,
    model="study", include_fragile: bool = False, verify_step: float = VERIFY_STEP, seed: int = 0, init=None, gtol: float = 1e-4,
    ftol: float = 1e-6, patience: int = 5, backtrack: bool = True, drop: float = 0.01, progress=None,
) -> OptimizeResult:
    """Maximize ``objective`` over the variables ``vary`` in the box ``bounds``.

    objective   name or weighted sum (``"max-radius"``, ``"stiffness:1,holding:2"``)
    vary        variables (subset of :data:`VARIABLES`), tuple or comma-separated string
    bounds      {name: (lo, hi)} or a list of ``"name=lo:hi"`` strings; missing -> :data:`DEFAULT_BOUNDS`
    design      the fixed parameters (default :class:`Design`\\ ()); varying a stop needs no stop set here
    starts      number of starts (uniform random in the box, ``seed``), or pass ``init`` (starts, n_vars)
    steps       step limit; convergence: every start's projected gradient norm < ``gtol`` or its
                objective changed by < ``ftol`` (relative) for ``patience`` steps
    learning_rate   optax step size in box-normalized units; ``decay`` < 1: cosine decay to
                ``decay * learning_rate`` over ``steps`` (settles at kinks and cliff edges)
    backtrack   undo a step whose objective drops by more than ``drop`` (relative) and halve that start's step (cliffs of max-radius); the step recovers by 1.25x per good step
    progress    callable(step, best, grad_norm) called after every step (the CLI prints to stderr)
    include_fragile  count grasps within ``FRAGILE_MARGIN`` of a link end (default: they fail)
    verify_step every start's best design is checked on a dense radius grid of this step over the
                search window (:func:`gripdesign.drivers.metrics.verify_many`; 0: no check). For the radius
                objectives (``max-radius``, ``max-radius-any``, ``grasp-range`` alone) the design
                reported is the start whose *verified* value is best, so a gap narrower than the
                scan step cannot make an optimum
    model       a :class:`gripdesign.GraspModel` or its name, "study" or "complete" (docs/model.md section 9; objectives ``max-radius``
                (:func:`~gripdesign.drivers.optimize.model_objectives.model_max_radius`), ``stiffness``, ``holding`` and
                ``immobilized-range``, in :mod:`gripdesign.drivers.optimize.model_objectives`)
    dist, log_floor     radius distribution (a, b, n) and log Q_k floor of ``mean-log-qk``
    tol, samples, robust_seed, per_finger   tolerances (:class:`~gripdesign.drivers.robust.Tolerance` or
                ``"radius=0.2,base=0.05"``), Monte-Carlo samples, their seed and per-finger errors
                of ``robust-success`` / ``robust-immobilized`` (at the radii ``radii``)

    Varying a right-finger field (``*_right``) turns on ``options.asymmetric`` (the fingers
    are then no mirror images, so free equilibria are searched off the x = 0 axis too), as
    does ``per_finger`` with a robust objective. A box in which the torque-ratio profile
    rho + rho_slope * th2 could reach 0 on th2 in [0, pi] is refused (``ValueError`` naming rho_slope).
    """
    if is_search_objective(objective):  # piecewise constant: the compass search (drivers/optimize/search.py)
        return compass_optimize(objective, vary, bounds, design=design, model=model, starts=starts, steps=steps, seed=seed, radii=radii, progress=progress)
    terms = parse_objective(objective) if isinstance(objective, str) else tuple(objective)
    vary = parse_vary(vary)
    model = check_model(model, terms)
    box = parse_bounds([f"{k}={lo}:{hi}" for k, (lo, hi) in bounds.items()] if isinstance(bounds, dict) else bounds, vary)
    if init is None:
        check_positive_int("starts", starts)
    check_positive_int("steps", steps, 0)
    if not (isinstance(learning_rate, (int, float)) and math.isfinite(learning_rate) and learning_rate > 0):
        raise ValueError(f"invalid learning_rate: must be a finite number > 0 (got {learning_rate!r})")
    radii = check_radii(radii, terms)
    design = Design() if design is None else design
    validate(design)
    check_profile_box(design, box)
    tol = parse_tolerance(tol)
    check_positive_int("samples", samples)
    dist = check_dist(dist) if any(n == "mean-log-qk" for n, _ in terms) else tuple(dist)
    robust = any(n.startswith("robust-") for n, _ in terms)
    if (any(n in RIGHT_FIELDS for n in vary) or (robust and per_finger)):
        options = options._replace(asymmetric=True)
    # a varied stop must exist in the template
    template = normalize(design._replace(**{n: 0.5 * (box[n][0] + box[n][1]) for n in vary}))
    lo = np.asarray([box[n][0] for n in vary], dtype=float)
    hi = np.asarray([box[n][1] for n in vary], dtype=float)
    u0 = _initial_points(init, starts, seed, vary, lo, hi)
    obj = Objective(
        terms=terms, radii=radii, log=bool(log), penalty=float(penalty), range_radii=tuple(range_radii), search=search, options=options,
        dist=dist, log_floor=float(log_floor), tol=tol, samples=int(samples), seed=int(robust_seed), per_finger=bool(per_finger),
        model=model, include_fragile=bool(include_fragile), vary=tuple(vary),
    )
    if not (isinstance(verify_step, (int, float)) and math.isfinite(verify_step) and verify_step >= 0):
        raise ValueError(f"invalid verify-step: must be a finite number >= 0 (got {verify_step!r})")
    opt, update = _update_fn(optimizer, float(learning_rate), int(steps), float(decay))
    run = _ascend(u0, lo, hi, template, vary, obj, opt, update, _Stopping(int(steps), gtol, ftol, patience, backtrack, drop), progress)
    best = (run.best_v, run.best_u, run.best_g)
    verification = None
    if verify_step > 0 and model.verifiable:
        *best, verification = verified_best(obj, design, vary, lo, hi, run.start_v, run.start_u, run.start_g, best, float(verify_step))
    return _result(model, terms, design, vary, lo, hi, u0, run, best, verification)


def _initial_points(init, starts, seed, vary, lo, hi):
    """Start points in box-normalized units (starts, n_vars): ``init`` checked, or a Latin hypercube from ``seed``."""
    if init is not None:
        x0 = np.atleast_2d(np.asarray(init, dtype=float))
        if x0.shape[1] != len(vary):
            raise ValueError(f"invalid init: must have {len(vary)} columns (got shape {x0.shape})")
        if np.any(x0 < np.asarray(lo)) or np.any(x0 > np.asarray(hi)):
            raise ValueError("invalid init: start points must lie inside the bounds")
        return (x0 - np.asarray(lo)) / np.asarray(hi - lo)
    rng = np.random.default_rng(seed)
    # stratified (Latin hypercube) starts
    return np.stack([(rng.permutation(starts) + rng.uniform(size=starts)) / starts for _ in vary], axis=1)


class _Stopping(NamedTuple):
    """Step limit, convergence test and cliff backtracking of :func:`_ascend` (see :func:`optimize`)."""

    steps: int
    gtol: float
    ftol: float
    patience: int
    backtrack: bool
    drop: float


class _Ascent(NamedTuple):
    """What :func:`_ascend` found: the best point over all starts and steps, each start's best, the traces."""

    best_v: float
    best_u: np.ndarray
    best_g: np.ndarray
    start_v: np.ndarray
    start_u: np.ndarray
    start_g: np.ndarray
    history: list
    grad_norm: list
    values: list
    converged: bool
    done: int
    u: np.ndarray


def _ascend(u0, lo, hi, template, vary, obj, opt, update, stop: _Stopping, progress) -> _Ascent:
    """Projected gradient ascent of every start at once (box-normalized units), with cliff backtracking."""
    u = jnp.asarray(u0, dtype=jnp.float64)
    state = jax.vmap(opt.init)(u)
    n = u.shape[0]
    best_v, best_u, best_g = -np.inf, np.asarray(u[0]), np.zeros(len(vary))
    start_v, start_u, start_g = np.full(n, -np.inf), np.asarray(u).copy(), np.zeros((n, len(vary)))
    history, grad_norm, values = [], [], []
    calm, scale, prev, converged, done = np.zeros(n, dtype=int), np.ones(n), None, False, 0
    keep_u, keep_state, keep_v, keep_g = None, None, None, None
    for k in range(stop.steps + 1):
        u_now = np.asarray(u)
        v, gu = _evaluate_u(u_now, lo, hi, template, vary, obj)
        v = np.where(np.isfinite(v), v, -np.inf)
        if keep_u is not None and stop.backtrack:
            # a step that falls off a cliff (the objective drops by more than ``drop``) is
            # undone and that start's step size halved: iterates settle on the cliff edge
            fell = v < keep_v - stop.drop * (1 + np.abs(keep_v))
            scale = np.where(fell, 0.5 * scale, np.minimum(1.0, 1.25 * scale))
            u_now, v, gu = np.where(fell[:, None], keep_u, u_now), np.where(fell, keep_v, v), np.where(fell[:, None], keep_g, gu)
            state = jax.tree_util.tree_map(lambda a, b: jnp.where(fell.reshape((-1,) + (1,) * (a.ndim - 1)), a, b), keep_state, state)
            u = jnp.asarray(u_now)
        # projected gradient: components pushing out of the box at an active bound vanish
        pg = np.where(((u_now <= 0) & (gu < 0)) | ((u_now >= 1) & (gu > 0)), 0.0, gu)
        pgn = np.linalg.norm(pg, axis=1)
        i = int(np.argmax(v))
        if v[i] > best_v:
            best_v, best_u, best_g = float(v[i]), u_now[i], gu[i]
        better = v > start_v
        start_v, start_u, start_g = np.where(better, v, start_v), np.where(better[:, None], u_now, start_u), np.where(better[:, None], gu, start_g)
        if k == stop.steps:  # the last iterate is scored, not updated
            break
        values.append(v)
        history.append(float(np.max(v)))
        grad_norm.append(float(pgn[i]))
        done = k + 1
        if progress is not None:
            progress(k + 1, float(best_v), float(pgn[i]))
        if prev is not None:
            calm = np.where(np.abs(v - prev) <= stop.ftol * (1 + np.abs(v)), calm + 1, 0)
        prev = v
        if np.all((pgn < stop.gtol) | (calm >= stop.patience) | (scale < 1e-3)):
            converged = True
            break
        keep_u, keep_state, keep_v, keep_g = u_now, state, v, gu
        u, state = update(u, state, jnp.asarray(gu), jnp.asarray(scale)[:, None])
    return _Ascent(best_v, best_u, best_g, start_v, start_u, start_g, history, grad_norm, values, converged, done, np.asarray(u))


def _result(model, terms, design, vary, lo, hi, u0, run: _Ascent, best, verification) -> OptimizeResult:
    """The :class:`OptimizeResult` of the best point ``best`` = (value, u, gradient in u)."""
    v_best, best_u, best_g = best
    x_best = np.asarray(lo) + best_u * np.asarray(hi - lo)
    g_x = np.asarray(best_g) / np.asarray(hi - lo)
    final_design = design._replace(**{nm: float(x_best[j]) for j, nm in enumerate(vary)})
    out = {name: None if val is None else float(val) for name, val in final_design._asdict().items()}
    name = ",".join(f"{a}:{b:g}" if len(terms) > 1 or b != 1 else a for a, b in terms)
    return OptimizeResult(
        model=model.name, objective=name, design=out, value=float(v_best), gradient={nm: float(g_x[j]) for j, nm in enumerate(vary)},
        history=run.history, grad_norm=run.grad_norm, values=np.asarray(run.values).reshape(len(run.values), len(u0)),
        starts=np.asarray(lo) + u0 * np.asarray(hi - lo), final=np.asarray(lo) + run.u * np.asarray(hi - lo),
        converged=run.converged, steps=run.done, verification=verification,
    )

