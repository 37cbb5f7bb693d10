r"""A shape's solved rest state as an equilibrium: stability, outcome, $K_g$ (3 x 3) and holding
(docs/objects.md, "Stability", "Grasp stiffness", "Holding"), with implicit derivatives.

The constructions are the disc model's (:mod:`.stiffness`) in the object's three coordinates
$(x, y, \phi)$; a round object (``turn`` False) keeps the disc's two, and its rotation entries
are NaN.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from gripdesign.codes import ContactEnd, Outcome
from gripdesign.models.complete.constraints import link_segments, potential_q
from gripdesign.models.complete.shape_constraints import N_COORDS, layout, shape_constraints, shape_contacts
from gripdesign.models.complete.shape_kkt import shape_kkt
from gripdesign.models.complete.stiffness import gauss_solve, margin_of
from gripdesign.models.study.equilibria import tolerances
from gripdesign.numerics import det2, implicit_root, safe_norm, solve_dense

#: The holding directions of a shape's load (f_x, f_y, tau): +x, -x, +y (T), +tau, -tau (T r1).
SHAPE_HOLDING_DIRECTIONS = ("+x", "-x", "+y", "+tau", "-tau")


class ShapeEquilibrium(NamedTuple):
    """A solved rest state of a shape (docs/objects.md).

    q (7,) th1..th4 (rad), x, y (r1), phi (rad); active, multipliers (m,) per constraint row
    (:mod:`.shape_constraints`); link_forces (4,) each link's total contact force (T); palm_force
    (T); stop_torques (2,) (T r1); ends (4,) ContactEnd of each link's contact (INSIDE, NEAR_END:
    its joint end, FAR_END: its tip or knuckle); features (5,) active rows per link and on the
    palm (2: an edge lying flat); outcome (COMPLETE_OUTCOMES); stable, converged, residual,
    stability_margin; stiffness (3, 3) K_g in (x, y, phi) (T/r1, T/rad, T r1/rad), Q_k the
    determinant of its translational block; immobilized; holding_force (6,) for +x, -x, +y (T),
    +tau, -tau (T r1) and the minimum over force directions (T); potential (T r1).
    """

    q: jnp.ndarray
    active: jnp.ndarray
    multipliers: jnp.ndarray
    link_forces: jnp.ndarray
    palm_force: jnp.ndarray
    stop_torques: jnp.ndarray
    ends: jnp.ndarray
    features: jnp.ndarray
    outcome: jnp.ndarray
    stable: jnp.ndarray
    converged: jnp.ndarray
    residual: jnp.ndarray
    stability_margin: jnp.ndarray
    stiffness: jnp.ndarray
    Q_k: jnp.ndarray
    immobilized: jnp.ndarray
    holding_force: jnp.ndarray
    potential: jnp.ndarray


def shape_stiffness(q, lam, active, design, obj, turn: bool = True):
    r"""$K_g$ (3, 3) of the object at a KKT point and whether it is defined: the disc model's
    :func:`~gripdesign.models.complete.stiffness.grasp_stiffness` with the object's coordinates
    $(x, y, \phi)$. The fingers follow the object on their active link rows; with the link forces
    $\tilde\lambda$ that balance the tendon alone ($A_\theta^T\tilde\lambda = \nabla_\theta V$) and
    $H = \nabla^2 V - \sum_j \tilde\lambda_j \nabla^2 g_j$, one KKT solve gives
    $X = d\theta/d(x, y, \phi)$ and $K_g = [X; I]^T H [X; I]$. NaN where not defined (the link
    rows cannot balance the tendon, or more independent link rows than angles lock the fingers)."""
    dtype = q.dtype
    n = N_COORDS if turn else N_COORDS - 1
    lay = layout(obj)
    follow = active & jnp.asarray(lay.owner() < 4)
    gfun = lambda w: shape_constraints(w, design, obj)[0]  # noqa: E731
    jac = jax.jacfwd(gfun)(q)[:, :n] * follow[:, None]
    a_th, a_p = jac[:, :4], jac[:, 4:]
    dv = jax.grad(potential_q)(q, design)[:4]
    off = jnp.diag(jnp.where(follow, 0.0, 1.0).astype(dtype))
    lam_t = gauss_solve(a_th @ a_th.T + off, a_th @ dv)
    balance = jnp.max(jnp.abs(a_th.T @ lam_t - dv))
    h = (jax.hessian(potential_q)(q, design) - jax.hessian(lambda w: jnp.where(follow, lam_t, 0.0) @ gfun(w))(q))[:n, :n]
    h = 0.5 * (h + h.T)
    kkt = jnp.block([[h[:4, :4], a_th.T], [a_th, off]])
    rhs = -jnp.concatenate([h[:4, 4:], a_p])
    sol = gauss_solve(kkt, rhs)
    err = jnp.max(jnp.abs(kkt @ sol - rhs))
    ok = jnp.all(jnp.isfinite(sol)) & (err < 1e-8 * (1.0 + jnp.max(jnp.abs(rhs)))) & (balance < 1e-8 * (1.0 + jnp.max(jnp.abs(dv))))
    proj = jnp.concatenate([jnp.where(ok, sol[:4], 0.0), jnp.eye(n - 4, dtype=dtype)])
    k = proj.T @ h @ proj
    k = jnp.where(ok, 0.5 * (k + k.T), jnp.nan)
    return (k if turn else jnp.full((3, 3), jnp.nan, dtype).at[:2, :2].set(k)), ok


def shape_holding(q, lam, active, design, obj, turn: bool = True):
    r"""(immobilized, H (6,)): the disc model's :func:`~gripdesign.models.complete.stiffness.holding_forces`
    with a load $w = (f_x, f_y, \tau)$ on the object. $\nabla V = G\lambda + E w$,
    $E = (0_{4\times3}; I_3)$; immobilized where every load is balanced with positive multipliers
    ($E$ in the range of $G$, $G$ of full column rank); then $\lambda(w) = \lambda_0 + S w$,
    $S = -(G^TG)^{-1}G^TE$, and $H(d) = \min_{j: S_j d < 0} \lambda_{0j}/(-S_j d)$ for d = +x, -x,
    +y, +tau, -tau; the last entry is the minimum over force directions (no torque),
    $\min_j \lambda_{0j}/|S_{j,xy}|$. 0 unless immobilized; ``inf``: that load never breaks it."""
    dtype = q.dtype
    n = N_COORDS if turn else N_COORDS - 1
    m = active.shape[0]
    jac = jax.jacfwd(lambda w: shape_constraints(w, design, obj)[0])(q)[:, :n]
    g = (jac * active[:, None]).T
    e = jnp.concatenate([jnp.zeros((4, n - 4), dtype), jnp.eye(n - 4, dtype=dtype)])
    gram = g.T @ g + jnp.diag(jnp.where(active, 0.0, 1.0).astype(dtype))
    finite = jnp.all(jnp.isfinite(gram))
    sens = -gauss_solve(jnp.where(finite, gram, jnp.eye(m, dtype=dtype)), jnp.where(finite, g.T @ e, 0.0))
    full_rank = finite & jnp.all(jnp.isfinite(sens)) & (jnp.max(jnp.abs(jnp.where(jnp.isfinite(sens), sens, 0.0))) < 1e6)
    sens = jnp.where(full_rank, sens, 0.0)
    in_range = jnp.max(jnp.abs(g @ sens + e)) < 1e-8
    lam = jnp.where(active, lam, 0.0)
    immobilized = full_rank & in_range & jnp.all(jnp.where(active, lam > 0, True)) & jnp.any(active)
    sens = jnp.where(immobilized & active[:, None], sens, 0.0)
    dirs = jnp.asarray([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, 0, 1], [0, 0, -1]], dtype)[:, : n - 4]
    rate = sens @ dirs.T
    binding = rate < -1e-12
    h_dir = jnp.min(jnp.where(binding, lam[:, None] / jnp.where(binding, -rate, 1.0), jnp.inf), axis=0)
    if not turn:
        h_dir = h_dir.at[3:].set(jnp.nan)
    size = jax.vmap(safe_norm)(sens[:, :2])
    some = size > 1e-12
    h_min = jnp.min(jnp.where(some, lam / jnp.where(some, size, 1.0), jnp.inf))
    return immobilized, jnp.where(immobilized, jnp.concatenate([h_dir, h_min[None]]), 0.0)


def _link_ends(q, active, design, obj):
    """(ends (4,) ContactEnd codes, features (5,) active rows per link and on the palm)."""
    lay = layout(obj)
    owner = jnp.asarray(lay.owner())
    starts, ends = link_segments(q, design)
    pts, _ = shape_contacts(q, design, obj)
    end_row = jnp.asarray(lay.end_row())
    codes, counts = [], []
    for i in range(4):
        rows = lay.link_rows(i)
        a, b = starts[i], ends[i]
        e = b - a
        s = (pts[rows] - a) @ e / (e @ e)  # where the object's contact point lies along the link
        on = active[rows]
        far = jnp.any(on & ((s >= 1.0 - 1e-9) | (end_row[rows] == 2)))
        near = jnp.any(on & ((s <= 1e-9) | (end_row[rows] == 1)))
        codes.append(jnp.where(far, ContactEnd.FAR_END, jnp.where(near, ContactEnd.NEAR_END, ContactEnd.INSIDE)))
        counts.append(jnp.sum(on.astype(jnp.int32)))
    counts.append(jnp.sum((active & (owner == 4)).astype(jnp.int32)))
    return jnp.stack(codes).astype(jnp.int32), jnp.stack(counts)


def shape_outcome(active, stable, ends, lay):
    """The outcome code: the study's names where every link touches on its straight part (no end
    contact), else other_grasp; failed where not stable."""
    owner = jnp.asarray(lay.owner())
    links_on = jnp.stack([jnp.any(active & (owner == i)) for i in range(4)])
    study_like = jnp.all(links_on) & jnp.all(ends == ContactEnd.INSIDE)
    palm = jnp.any(active & (owner == 4))
    n_cons = palm.astype(jnp.int32) + jnp.sum((active & (owner >= 5)).astype(jnp.int32))
    return jnp.select(
        [~stable, study_like & (n_cons >= 2), study_like & palm, study_like & (n_cons == 1), study_like],
        [Outcome.FAILED, Outcome.IMMOBILIZED, Outcome.FIVE_POINT, Outcome.ON_STOP, Outcome.FOUR_POINT],
        Outcome.OTHER_GRASP,
    ).astype(jnp.int32)


def shape_evaluate(z, active, present_slot, design, obj, turn: bool = True) -> ShapeEquilibrium:
    """The solved slot z = (q, lam) with its active set as a :class:`ShapeEquilibrium`, z
    differentiated implicitly (one linear solve of the KKT Jacobian, ``custom_jvp``)."""
    dtype = z.dtype
    residual_tol, feas_tol = tolerances(dtype)
    sg = jax.lax.stop_gradient
    r = shape_kkt(sg(z), active, jax.tree_util.tree_map(sg, design), jax.tree_util.tree_map(sg, obj), turn)
    res = jnp.max(jnp.abs(r))
    converged = present_slot & jnp.isfinite(res) & (res < 10 * residual_tol * (1.0 + design.l1 + design.l2))
    z = jnp.where(converged, z, sg(jnp.where(jnp.isfinite(z), z, 0.0)))
    z = implicit_root(functools.partial(shape_kkt, turn=turn), solve_dense, z, converged, active, design, obj)
    q, lam = z[:N_COORDS], jnp.where(active, z[N_COORDS:], 0.0)
    g, present = shape_constraints(q, design, obj)
    feasible = jnp.all(jnp.where(present & ~active, g >= -feas_tol, True)) & jnp.all(jnp.where(active, present & (lam > 0), True))
    n = N_COORDS if turn else N_COORDS - 1
    gfun = lambda w: shape_constraints(w, design, obj)[0]  # noqa: E731
    h_l = jax.hessian(potential_q)(q, design) - jax.hessian(lambda w: lam @ gfun(w))(q)
    margin = margin_of(h_l[:n, :n], jax.jacfwd(gfun)(q)[:, :n], lam, active)
    stable = converged & feasible & (margin > 1e-10) & jnp.any(active)
    k_g, k_ok = shape_stiffness(q, lam, active, design, obj, turn)
    immobilized, holding = shape_holding(q, lam, active, design, obj, turn)
    immobilized = immobilized & stable
    lay = layout(obj)
    ends, features = _link_ends(sg(q), active, jax.tree_util.tree_map(sg, design), jax.tree_util.tree_map(sg, obj))
    owner = np.asarray(lay.owner())
    return ShapeEquilibrium(
        q=q,
        active=active,
        multipliers=lam,
        link_forces=jnp.stack([jnp.sum(jnp.where(jnp.asarray(owner == i), lam, 0.0)) for i in range(4)]),
        palm_force=jnp.sum(lam[lay.palm_rows]),
        stop_torques=lam[-2:],
        ends=ends,
        features=features,
        outcome=shape_outcome(active, stable, ends, lay),
        stable=stable,
        converged=converged,
        residual=res,
        stability_margin=margin,
        stiffness=k_g,
        Q_k=jnp.where(k_ok, det2(k_g[:2, :2]), jnp.nan),
        immobilized=immobilized,
        holding_force=jnp.where(immobilized, holding, 0.0),
        potential=potential_q(q, design),
    )
