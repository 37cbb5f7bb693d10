r"""The pad a hand needs: :func:`smallest_mu`, the smallest friction coefficient at which a design holds a radius range.

For a design $\xi$ and radii $r_1..r_R$ let $h(\mu) = 1$ when the friction model
(docs/friction.md) holds every $r_j$ with the finger friction $\mu$ (and the palm's
``mu_palm`` where the design sets it, else $\mu$ too): outcome not ``failed`` and, with
``firm=True``, $H_{min} > 0$ (held against every push up to $H_{min}$). The pad a hand
needs is

    $\mu^*(\xi) = \min\{\mu \in [0, \mu_{max}] : h(\mu) = 1\}$.

With friction the grasp reached depends on the closing's path, so $h$ need not be monotone
in $\mu$: a stickier finger can jam before it wraps. :func:`smallest_mu` therefore first
evaluates $h$ at 0, at the ``probes`` and at $\mu_{max}$, then bisects the first bracket
(failed at $\mu_{lo}$, held at $\mu_{hi}$, no held probe below) to ``tol``. The status
(:class:`PadStatus`) says what was found:

- ``found``: $h(\mu^*) = 1$ and $h(\mu^* - \text{tol}) = 0$ (the last bracket), and the
  probes are monotone (failed up to the bracket, held from it on);
- ``held_frictionless``: $h(0) = 1$, $\mu^* = 0$;
- ``not_held_at_mu_max``: no probe holds, $\mu^*$ is NaN;
- ``not_monotone``: some probe holds and a larger one fails (held, failed, held...). $\mu^*$ is
  still the bisection of the first bracket, the smallest $\mu$ of the first held interval the
  probes found, but a larger $\mu$ is not sure to hold.

Every evaluation analyses all designs x all radii in one batch of the same shape (one
compilation). The cost is (2 + len(probes) + ceil(log2(bracket/tol))) batches of S R closings.
"""

from __future__ import annotations

import math
from enum import IntEnum
from typing import NamedTuple

import numpy as np

from gripdesign.codes import Outcome
from gripdesign.design import Design, normalize, validate
from gripdesign.models.protocol import get_model


class PadStatus(IntEnum):
    """What :func:`smallest_mu` found for one design (module docstring)."""

    FOUND = 0
    HELD_FRICTIONLESS = 1
    NOT_HELD_AT_MU_MAX = 2
    NOT_MONOTONE = 3


#: Status names, indexed by :class:`PadStatus` code.
PAD_STATUSES = tuple(s.name.lower() for s in PadStatus)
#: Probes of mu between 0 and mu_max (those below mu_max are used), before the bisection.
PROBES = (0.125, 0.25, 0.5, 1.0)
#: Column of H_min in a friction result's ``friction_holding``.
_H_MIN = 4


class SmallestMu(NamedTuple):
    """:func:`smallest_mu` per design (arrays of the designs' batch shape).

    mu        the smallest mu found (0: held frictionless; NaN: not held at mu_max)
    lower     the largest mu of the last bracket that fails (NaN where none: held frictionless, not held)
    status    :class:`PadStatus` codes
    probes    the mu values probed (P,), and ``probe_held`` (..., P) whether each held
    evaluations  batches of S R closings run
    """

    mu: np.ndarray
    lower: np.ndarray
    status: np.ndarray
    probes: np.ndarray
    probe_held: np.ndarray
    evaluations: int


def check_pad_args(radii, mu_max, tol) -> np.ndarray:
    """The radii as a 1-D float array; ``ValueError`` naming radii, mu_max or tol when out of range."""
    r = np.atleast_1d(np.asarray(radii, dtype=float))
    if r.ndim != 1 or r.size == 0 or not np.all(np.isfinite(r) & (r > 0)):
        raise ValueError(f"invalid radii: must be one or more finite numbers > 0 (got {radii!r})")
    if isinstance(mu_max, bool) or not isinstance(mu_max, (int, float)) or not (math.isfinite(mu_max) and mu_max > 0):
        raise ValueError(f"invalid mu_max: must be a finite number > 0 (got {mu_max!r})")
    if isinstance(tol, bool) or not isinstance(tol, (int, float)) or not (math.isfinite(tol) and 0 < tol < mu_max):
        raise ValueError(f"invalid tol: must be a finite number in (0, mu_max) (got {tol!r})")
    return r


def holds(design: Design, radii, mu, *, firm: bool = False, model="friction", options=None) -> np.ndarray:
    """h(mu) of the module docstring: whether each design (fields of shape (S,)) holds every radius at its mu (S,).

    All S x R points are analysed in one call of ``model.analyze`` (the design's ``mu`` replaced
    by ``mu``; ``mu_palm`` as the design gives it)."""
    m = get_model(model)
    r = np.asarray(radii, dtype=float)
    s = np.asarray(mu).shape[0]
    fields = {k: np.repeat(np.asarray(v, dtype=float)[:, None], r.size, axis=1).ravel() for k, v in design._asdict().items()}
    fields["mu"] = np.repeat(np.asarray(mu, dtype=float)[:, None], r.size, axis=1).ravel()
    a = m.analyze(Design(**fields), np.tile(r, s), options=options)
    ok = np.asarray(a.outcome) != Outcome.FAILED
    if firm:
        ok &= np.asarray(a.friction_holding)[:, _H_MIN] > 0
    return ok.reshape(s, r.size).all(axis=1)


def smallest_mu(design: Design, radii, *, mu_max: float = 2.0, tol: float = 0.01, probes=PROBES, firm: bool = False, model="friction",
                options=None) -> SmallestMu:
    """The smallest finger friction coefficient at which ``design`` holds every radius of ``radii`` (module docstring).

    design   a :class:`~gripdesign.Design`, fields scalars or arrays (broadcast: a batch of designs);
             its ``mu`` is ignored, its ``mu_palm`` kept where set (None: the palm's mu follows mu)
    radii    the radii (1-D) that must all be held
    mu_max   the search's upper end; ``tol`` the bisection's final bracket width
    probes   the mu values in (0, mu_max) checked before the bisection (and for monotonicity)
    firm     held means also H_min > 0 (held against every push up to H_min)
    model    a model whose results carry ``outcome`` (and ``friction_holding`` with ``firm``), default the friction model
    """
    r = check_pad_args(radii, mu_max, tol)
    validate(design, r)
    shape = tuple(np.broadcast_shapes(*(np.shape(v) for v in design if v is not None)))
    n = int(np.prod(shape))
    flat = Design(*(np.broadcast_to(np.asarray(v, dtype=float), shape).reshape(n) for v in normalize(design)))
    grid = np.array([0.0] + sorted(float(p) for p in probes if 0 < p < mu_max) + [float(mu_max)])
    held = np.stack([holds(flat, r, np.full(n, g), firm=firm, model=model, options=options) for g in grid], axis=1)  # (n, P)
    evaluations = grid.size
    first = np.where(held.any(axis=1), np.argmax(held, axis=1), -1)
    after = np.arange(grid.size)[None, :] > first[:, None]
    monotone = ~np.any(after & ~held, axis=1)
    status = np.where(first == 0, PadStatus.HELD_FRICTIONLESS, np.where(first < 0, PadStatus.NOT_HELD_AT_MU_MAX,
                                                                      np.where(monotone, PadStatus.FOUND, PadStatus.NOT_MONOTONE)))
    search = first > 0
    hi = np.where(search, grid[np.maximum(first, 0)], np.nan)
    lo = np.where(search, grid[np.maximum(first - 1, 0)], np.nan)
    while search.any() and np.nanmax(np.where(search, hi - lo, 0.0)) > tol:
        live = search & (hi - lo > tol)
        mid = np.where(live, 0.5 * (lo + hi), np.where(search, hi, 0.0))  # settled designs re-run a known point: one shape
        ok = holds(flat, r, mid, firm=firm, model=model, options=options)
        evaluations += 1
        hi = np.where(live & ok, mid, hi)
        lo = np.where(live & ~ok, mid, lo)
    mu = np.where(status == PadStatus.HELD_FRICTIONLESS, 0.0, hi)
    return SmallestMu(mu.reshape(shape), lo.reshape(shape), status.astype(np.int32).reshape(shape), grid,
                      held.reshape(shape + (grid.size,)), evaluations)


def pad_map(radii, bases, rhos, *, design: Design | None = None, **kwargs):
    """:func:`smallest_mu` over the (b_r, rho) grid ``bases`` x ``rhos``: a DataFrame with columns base, rho, mu, lower, status (name).

    ``design`` gives the fixed fields (default :class:`~gripdesign.Design`\\ ()); ``kwargs``: smallest_mu's."""
    import pandas as pd

    b, p = np.meshgrid(np.asarray(bases, float), np.asarray(rhos, float), indexing="ij")
    base = Design() if design is None else design
    res = smallest_mu(base._replace(base=b.ravel(), rho=p.ravel()), radii, **kwargs)
    return pd.DataFrame(dict(base=b.ravel(), rho=p.ravel(), mu=res.mu, lower=res.lower, status=np.asarray(PAD_STATUSES)[res.status]))

