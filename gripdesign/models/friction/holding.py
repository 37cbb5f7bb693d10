r"""Holding forces with friction (docs/friction.md, "Holding forces"): one small LP per load direction.

At the rest configuration q (fixed), a load $s\,e$ on the disc ($e$ a unit force direction in the
plane, or a unit torque) is resisted where forces in the cones and the stop torques balance the
tendon with it:

    B a + e s = grad V(q),   a >= 0,   a_k = 0 on the rays of contacts not in contact

with B the rays' rows (:func:`~gripdesign.models.friction.contacts.ray_rows`, over
$(\theta_1..\theta_4, x, y, \phi)$) and the stops' rows. The holding force in $e$ is the largest
such s: an LP in (a, s), solved by qpax's primal-dual interior point method (vmapped over the
directions). It is an upper bound of the statically indeterminate problem: the LP picks the most
favourable force distribution. The balance is kept to ``BALANCE_TOL`` (1 + |grad V|), the rest
state's own accuracy; an s below ``ZERO_TOL`` reads as 0 (a load the contacts cannot take at all
still finds s of order the tolerance), and s reaching ``H_CAP`` reads as unbounded (inf).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

from gripdesign.design import Design
from gripdesign.models.complete.constraints import constraint_derivatives, potential_q
from gripdesign.models.complete.options import CompleteOptions
from gripdesign.models.friction.contacts import FRICTION_CONTACTS, contact_friction, ray_rows, tangential_jacobian

#: Force directions of the holding LP, at angles 2 pi k / HOLD_DIRECTIONS from +x: k = 0, 8, 16, 24
#: are +x, +y, -x, -y; the minimum over all of them is within 1 / cos(pi / 32) - 1 = 0.5% above
#: the minimum over every direction (the resisted loads form a convex set).
HOLD_DIRECTIONS = 32
#: The largest load the LP looks for (T, and T r1 for the torque), and its bound on every ray's
#: multiplier: a holding force at the cap is reported as unbounded.
H_CAP = 1e3
BALANCE_TOL, ZERO_TOL = 1e-7, 1e-5
#: qpax's interior-point iterations per LP (all of them run: its own flag never holds, see :func:`_largest_load`).
LP_ITERATIONS = 60

#: Names of :class:`FrictionHolding`'s entries, in order.
FRICTION_HOLDING_NAMES = ("+x", "-x", "+y", "-y", "min", "torque")


class HoldingLP(NamedTuple):
    """The data of the holding LP at a rest state: B (7, 12) the rays' and stops' rows (columns of
    rays not in contact are 0), target (7,) = grad V with 0 for phi, and the load rows (n_dir, 7)."""

    rows: jnp.ndarray
    target: jnp.ndarray
    loads: jnp.ndarray


def holding_lp(q, active, design: Design, radius, options: CompleteOptions = CompleteOptions()) -> HoldingLP:
    """The :class:`HoldingLP` at the rest state q (6,) with the constraints ``active`` (7,) in contact:
    HOLD_DIRECTIONS force directions, then the torques +1 and -1."""
    dtype = q.dtype
    n = FRICTION_CONTACTS
    mu = contact_friction(design).astype(dtype)
    jac = constraint_derivatives(q, design, radius, options).jac
    jt, _ = tangential_jacobian(q, design, radius)
    rows, rows_phi = ray_rows(jac, jt, mu, radius)
    allowed = jnp.concatenate([active[:n], active[n:n + 2], active[:n] & (mu > 0)])
    b = jnp.concatenate([rows, rows_phi[:, None]], axis=1).T * allowed[None, :]
    target = jnp.concatenate([jax.grad(potential_q)(q, design), jnp.zeros(1, dtype)])
    ang = 2 * math.pi * jnp.arange(HOLD_DIRECTIONS, dtype=dtype) / HOLD_DIRECTIONS
    forces = jnp.zeros((HOLD_DIRECTIONS, 7), dtype).at[:, 4].set(jnp.cos(ang)).at[:, 5].set(jnp.sin(ang))
    torques = jnp.zeros((2, 7), dtype).at[0, 6].set(1.0).at[1, 6].set(-1.0)
    return HoldingLP(b, target, jnp.concatenate([forces, torques]))


def lp_inequalities(lp: HoldingLP, load):
    r"""(c, G, h) of the LP  min c.x  s.t.  G x <= h  in x = (a (12), s): the balance to
    BALANCE_TOL (1 + |grad V|) both ways, 0 <= a <= 10 H_CAP, 0 <= s <= H_CAP."""
    m = lp.rows.shape[1]
    dtype = lp.rows.dtype
    full = jnp.concatenate([lp.rows, load[:, None]], axis=1)  # (7, 13)
    tol = BALANCE_TOL * (1.0 + jnp.max(jnp.abs(lp.target)))
    eye = jnp.eye(m + 1, dtype=dtype)
    g = jnp.concatenate([full, -full, -eye, eye])
    caps = jnp.full(m + 1, 10 * H_CAP, dtype).at[m].set(H_CAP)
    h = jnp.concatenate([lp.target + tol, tol - lp.target, jnp.zeros(m + 1, dtype), caps])
    c = jnp.zeros(m + 1, dtype).at[m].set(-1.0)
    return c, g, h


def _largest_load(lp: HoldingLP, load):
    """(s, converged) of one direction's LP by qpax's interior point method (a 1e-12 regularisation in
    place of the LP's zero Hessian). Converged: the constraints hold to 1e-9 (1 + max |target| + s) and the
    stationarity c + G^T z = 0 to 1e-7 with z >= 0 (qpax's own flag also asks for s z ~ 0, which
    its floor of s and z at eps^0.5 keeps from reaching a tolerance this small)."""
    import qpax  # here, not at import: ``import gripdesign`` stays as fast without the friction model

    c, g, h = lp_inequalities(lp, load)
    n = c.shape[0]
    x, _, z, _, _, _ = qpax.solve_qp(1e-12 * jnp.eye(n, dtype=c.dtype), c, jnp.zeros((0, n), c.dtype), jnp.zeros(0, c.dtype), g, h,
                                     solver_tol=1e-9, max_iter=LP_ITERATIONS)
    # the balance rows' terms are of size |target| and s (the load a unit vector): a load at the cap
    # H_CAP leaves a residual of the cap's rounding, not of a failed solve
    primal = jnp.max(g @ x - h) <= 1e-9 * (1.0 + jnp.max(jnp.abs(lp.target)) + jnp.abs(x[-1]))
    dual = (jnp.max(jnp.abs(c + g.T @ z)) <= 1e-7) & jnp.all(z >= 0)
    return x[-1], primal & dual


def friction_holding(q, active, held, design: Design, radius, options: CompleteOptions = CompleteOptions()):
    """(6,) holding forces of the rest state: H(+x), H(-x), H(+y), H(-y), the minimum over the
    HOLD_DIRECTIONS force directions (T), and the smaller of the torques +-M (T r1) it resists;
    0 where not held, inf where unbounded, NaN where an LP did not converge (or no balance exists)."""
    lp = holding_lp(q, active, design, radius, options)
    s, converged = jax.vmap(lambda e: _largest_load(lp, e))(lp.loads)
    s = jnp.where(s < ZERO_TOL, 0.0, jnp.where(s > (1 - 1e-6) * H_CAP, jnp.inf, s))
    s = jnp.where(converged, s, jnp.nan)
    quarter = HOLD_DIRECTIONS // 4
    out = jnp.stack([s[0], s[2 * quarter], s[quarter], s[3 * quarter], jnp.min(s[:HOLD_DIRECTIONS]), jnp.minimum(s[-2], s[-1])])
    return jnp.where(held, out, 0.0)
