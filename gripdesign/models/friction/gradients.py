r"""Implicit derivatives of a frictional rest state (docs/friction.md, "Gradients").

At a rest state with a fixed contact mode (which contacts touch, which stick, which sit on a cone
edge and on which) the unknowns $z = (q\ (6), \lambda_n\ (5), \lambda_t\ (5), \sigma\ (2))$, the
configuration, the normal and tangential forces of links 1..4 and the palm and the stop torques,
satisfy the 19 rows of :func:`rest_residual`:

    grad V(q) - J_n^T lambda_n - J_t^T lambda_t - J_s^T sigma = 0        (6)  finger torques, disc force
    sum_j lambda_t,j = 0                                                 (1)  the disc's moment / O_r
    g_j(q) = 0 in contact,           lambda_n,j = 0 otherwise            (5)
    lambda_t,j - s_j mu_j lambda_n,j = 0 on a cone edge (s_j = +-1),
                                     lambda_t,j = 0 off contact, none where it sticks   (5)
    g_s(q) = 0 at a stop in contact, sigma_s = 0 otherwise               (2)

A sticking contact's row is empty (0 = 0): its tangential force is free inside the cone. Where the
Jacobian $A = \partial F/\partial z$ (19 x 18) determines a component of $z$ (no null vector of
$A$ has a component there), that component is a differentiable function of the design along the
mode, with the tangent $\dot z = -A^+ \partial F/\partial\xi\,\dot\xi$: one least-squares solve
(:func:`least_squares_solve`, an SVD) of the linearised rows in a ``custom_jvp`` (:func:`rest_root`,
as :func:`gripdesign.numerics.implicit_root` but taken at the rows' solution one Gauss-Newton step
from the rest state). Components that $A$ leaves free (a sticking region's
configuration, a vertex's statically indeterminate forces) get the tangent 0, and
:class:`RestGradient` says which parts are determined. The disc's angle $\phi$ enters no row (it is
the integral of the rotation along the closing's path) and carries no tangent; nor do the holding
forces with friction (an LP optimum at the rest state).
"""

from __future__ import annotations

import functools
from enum import IntEnum

import jax
import jax.numpy as jnp

from gripdesign.codes import Outcome
from gripdesign.design import Design
from gripdesign.models.complete.constraints import constraints, finger_lengths, link_segments, point_segment, potential_q
from gripdesign.models.complete.options import CompleteOptions
from gripdesign.models.friction.contacts import FRICTION_CONTACTS, contact_friction, tangential_jacobian
from gripdesign.models.friction.rest import ContactState
from gripdesign.numerics import value_and_jacfwd


class RestGradient(IntEnum):
    """What the implicit derivative of a rest state covers (``gradient_status``).

    UNDEFINED      no tangent: not held, or a sticking region (the rest state is one point of a set
                   of equilibria, chosen by the closing's path); every tangent is 0
    CONFIGURATION  the position and angles are determined (e.g. a vertex: six independent contacts
                   and stops), the forces are not (statically indeterminate): their tangents are 0
    FULL           the configuration and every contact force and stop torque are determined
    """

    UNDEFINED = 0
    CONFIGURATION = 1
    FULL = 2


#: Names of :class:`RestGradient`, index = code.
REST_GRADIENTS = tuple(s.name.lower() for s in RestGradient)

#: A singular value below this share of the largest counts as zero (A's null space); in float32
#: (and wherever it is larger) 1000 eps.
NULL_TOL = 1e-9
#: A component of z is free where its weight in A's null space exceeds this.
FREE_TOL = 1e-6
#: The linearised rows are consistent where A dz = b holds to this (or 1000 eps), relative to
#: 1 + max |b| + max |A| max |dz|.
CONSISTENT_TOL = 1e-8
#: Length of z: q (6), normal forces (5), tangential forces (5), stop torques (2).
Z_SIZE = 6 + 2 * FRICTION_CONTACTS + 2


def rest_residual(z, active, sign, design: Design, radius, options: CompleteOptions = CompleteOptions()):
    """The 19 rows F(z) of the module docstring at z (18,) for the contact mode ``active`` (7,)
    (contacts 1..4, palm, stops) and ``sign`` (5,): +1 / -1 a contact on the + / - edge of its cone
    (lambda_t = +- mu lambda_n), 0 a sticking one. Units: T r1 and T (balance), r1 and rad (gaps), T."""
    n = FRICTION_CONTACTS
    q, lam_n, lam_t, stop = z[:6], z[6:6 + n], z[6 + n:6 + 2 * n], z[6 + 2 * n:]
    g, jac = value_and_jacfwd(lambda w: constraints(w, design, radius, options)[0], q)
    jt, _ = tangential_jacobian(q, design, radius)
    on = active[:n]
    stat = jax.grad(potential_q)(q, design) - jac[:n].T @ jnp.where(on, lam_n, 0.0) - jt.T @ jnp.where(on, lam_t, 0.0) \
        - jac[n:n + 2].T @ jnp.where(active[n:n + 2], stop, 0.0)
    mu = contact_friction(design).astype(z.dtype)
    normal = jnp.where(on, g[:n], lam_n)
    tangent = jnp.where(on, jnp.where(sign == 0, 0.0, lam_t - sign * mu * lam_n), lam_t)
    stops = jnp.where(active[n:n + 2], g[n:n + 2], stop)
    return jnp.concatenate([stat, jnp.sum(jnp.where(on, lam_t, 0.0))[None], normal, tangent, stops])


def null_weights(m):
    """(SVD of m, keep, weight): ``keep`` the singular values above NULL_TOL of the largest, ``weight``
    (Z_SIZE,) each unknown's weight in m's null space (the squared norm of its null-vector components)."""
    u, s, vt = jnp.linalg.svd(m, full_matrices=False)
    keep = s > max(NULL_TOL, 1e3 * float(jnp.finfo(m.dtype).eps)) * s[0]
    weight = jnp.sum(jnp.where(keep[:, None], 0.0, vt * vt), axis=0)
    return (u, s, vt), keep, weight


def least_squares_solve(m, b):
    r"""(x, ok) for the linearised rest rows $m x = b$ (m: 19 x 18): the minimum-norm least-squares
    solution, 0 on the unknowns that m leaves free; ``ok``: the rows are consistent (b lies in m's
    range, to CONSISTENT_TOL). Inconsistent rows are a change of contact mode (a sliding contact
    that must start to stick), where the rest state has no derivative in that direction."""
    (u, s, vt), keep, weight = null_weights(m)
    x = vt.T @ jnp.where(keep, (u.T @ b) / jnp.where(keep, s, 1.0), 0.0)
    scale = 1.0 + jnp.max(jnp.abs(b)) + jnp.max(jnp.abs(m)) * jnp.max(jnp.abs(x))
    ok = jnp.max(jnp.abs(m @ x - b)) <= max(CONSISTENT_TOL, 1e3 * float(jnp.finfo(m.dtype).eps)) * scale
    return jnp.where(weight > FREE_TOL, 0.0, x), ok & jnp.all(jnp.isfinite(x))


def contact_mode(grasp):
    """(active (7,), sign (5,)) of a friction result's rest state: the constraints in contact, and
    each contact's cone edge (+1, -1) or 0 where it sticks (at mu = 0 every contact is on the edge +1)."""
    n = FRICTION_CONTACTS
    edge = jnp.where(grasp.tangential_forces < 0, -1, 1)
    sign = jnp.where(grasp.contact_states == ContactState.STICK, 0, edge).astype(jnp.int32)
    return grasp.active[:n + 2], sign


def rest_unknowns(grasp):
    """z (18,) of a friction result: (theta, position, normal forces, tangential forces, stop torques), 0 where NaN."""
    z = jnp.concatenate([grasp.theta, grasp.position, grasp.normal_forces, grasp.tangential_forces, grasp.stop_torques])
    return jnp.where(jnp.isfinite(z), z, 0.0)


def gradient_status(z, active, sign, held, design: Design, radius, options: CompleteOptions = CompleteOptions()):
    """:class:`RestGradient` code of a held rest state z in the mode (active, sign)."""
    n = FRICTION_CONTACTS
    a = jax.jacfwd(rest_residual)(z, active, sign, design, radius, options)
    _, _, weight = null_weights(a)
    free = weight > FREE_TOL
    config = ~jnp.any(free[:6])
    forces = ~jnp.any(jnp.concatenate([free[6:6 + n] & active[:n], free[6 + n:6 + 2 * n] & active[:n], free[6 + 2 * n:] & active[n:n + 2]]))
    code = jnp.where(config, jnp.where(forces, RestGradient.FULL, RestGradient.CONFIGURATION), RestGradient.UNDEFINED)
    return jnp.where(held & jnp.all(jnp.isfinite(a)), code, RestGradient.UNDEFINED).astype(jnp.int32)


def _contact_lengths(q, design: Design):
    """(4,) each link's distance from its joint to the closest point of its axis to the disc centre."""
    starts, stops = link_segments(q, design)
    _, s = jax.vmap(point_segment, in_axes=(None, 0, 0))(q[4:], starts, stops)
    return s * jnp.stack(finger_lengths(design))


@functools.partial(jax.custom_jvp, nondiff_argnums=(0,))
def rest_root(options, z, ok, active, sign, design, radius):
    r"""``z``, a rest state of the mode (active, sign), differentiated implicitly in ``design`` and
    ``radius``: $\dot z = -A^+ \partial F/\partial\xi\,\dot\xi$ by :func:`least_squares_solve`, 0 where
    ``ok`` is False or the rows are inconsistent. A and $\partial F/\partial\xi$ are taken one
    Gauss-Newton step from z onto the rows (z itself sits within the closing's accuracy of them,
    about 1e-6 at a vertex), so the tangent is that of the rows' solution."""
    return z


@rest_root.defjvp
def _rest_root_jvp(options, primals, tangents):
    z, ok, active, sign, design, radius = primals
    d_design, d_radius = tangents[4:]
    rows = lambda w, d, r: rest_residual(w, active, sign, d, r, options)  # noqa: E731
    step, _ = least_squares_solve(jax.jacfwd(rows)(z, design, radius), rows(z, design, radius))
    z1 = z - jnp.where(jnp.all(jnp.isfinite(step)), step, 0.0)
    _, b = jax.jvp(lambda d, r: rows(z1, d, r), (design, radius), (d_design, d_radius))
    dz, solvable = least_squares_solve(jax.jacfwd(rows)(z1, design, radius), -b)
    return z, jnp.where(ok & solvable, dz, 0.0)


def implicit_rest(z0, active, sign, held, design: Design, radius, options: CompleteOptions = CompleteOptions()):
    """(z, status): the rest state z0 (18,) in the mode (active, sign), unchanged in value, with its
    implicit tangent in ``design`` and ``radius`` on the components that the rows determine (the
    configuration where ``status`` is CONFIGURATION or FULL, the forces too where FULL; 0 elsewhere),
    and its :class:`RestGradient` code (UNDEFINED where not ``held``)."""
    sg = jax.lax.stop_gradient
    z0 = sg(z0)
    status = gradient_status(z0, active, sign, held, jax.tree_util.tree_map(sg, design), sg(radius), options)
    defined = status != RestGradient.UNDEFINED
    z = rest_root(options, z0, defined, active, sign, design, radius)
    forces = jnp.arange(Z_SIZE) >= 6
    z = jnp.where(forces & (status != RestGradient.FULL), z0, z)
    return z, status


def with_rest_gradients(grasp, design: Design, radius, options: CompleteOptions = CompleteOptions()):
    """The friction result ``grasp`` (values computed on stopped gradients) with ``gradient_status``
    set and, where some friction coefficient is > 0, the implicit tangents of its rest state in the
    design fields and ``radius`` attached: theta, position, link_forces, palm_force, stop_torques,
    normal_forces, tangential_forces, contact_lengths and potential (their values unchanged). Where
    every coefficient is 0 the result is the complete model's, whose gradients it already carries."""
    sg = jax.lax.stop_gradient
    frictionless = jnp.all(contact_friction(jax.tree_util.tree_map(sg, design)) == 0)
    held = grasp.outcome != Outcome.FAILED
    active, sign = contact_mode(grasp)
    z, status = implicit_rest(rest_unknowns(grasp), active, sign, held & ~frictionless, design, radius, options)
    defined = status != RestGradient.UNDEFINED
    n = FRICTION_CONTACTS
    q, normal, tangential, stops = z[:6], z[6:6 + n], z[6 + n:6 + 2 * n], z[6 + 2 * n:]

    def keep_nan(new, old):
        # the primal is the result's own value (NaN where not held); the tangent is the implicit one
        return jnp.where(frictionless, old, jnp.where(jnp.isfinite(old), new, old))

    def tangent_only(f):
        # f(q) - f(q) is exactly 0: the result's own value, with f's tangent where the configuration has one
        v = f(q)
        return jnp.where(defined, v - sg(v), 0.0)

    lengths = sg(grasp.contact_lengths) + tangent_only(lambda w: _contact_lengths(w, design))
    potential = sg(grasp.potential) + tangent_only(lambda w: potential_q(w, design))
    out = dict(theta=keep_nan(q[:4], grasp.theta), position=keep_nan(q[4:], grasp.position),
               normal_forces=keep_nan(normal, grasp.normal_forces), tangential_forces=keep_nan(tangential, grasp.tangential_forces),
               link_forces=keep_nan(normal[:4], grasp.link_forces), palm_force=keep_nan(normal[4], grasp.palm_force),
               stop_torques=keep_nan(stops, grasp.stop_torques), contact_lengths=keep_nan(lengths, grasp.contact_lengths),
               potential=keep_nan(potential, grasp.potential),
               gradient_status=jnp.where(frictionless, jnp.where(held, RestGradient.FULL, RestGradient.UNDEFINED), status).astype(jnp.int32))
    return grasp._replace(**out)
