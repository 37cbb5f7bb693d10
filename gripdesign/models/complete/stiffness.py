r"""Second order at a KKT point: the stability margin, the grasp stiffness $K_g$ and the holding forces.

\lambda_j \nabla^2 g_j$ positive definite on the null space of the active constraints' gradients
(with six independent active constraints the point is a vertex, stable when every multiplier is
positive). Because $V$ does not depend on $(x, y)$, a motion of the disc alone changes $V$ only
through the fingers it pushes open: the disc is held only if every disc motion the active
contacts allow is paid for by a rise of $V$. A disc that could slide without moving a finger
(e.g. a disc on the palm touched only from above) has a zero curvature in that direction: it is
not a strict local minimum, and not a grasp.

With all four link constraints active and the contacts inside the links this is exactly the
study's model (sections 2-4): the four tangency equations fix the angles as the functions of
$p$ of :func:`gripdesign.hand_geometry`, the angle rows give the tendon forces of section 3, the

Small linear systems are solved by :func:`gauss_solve` (no LAPACK call inside the batched evaluation).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from gripdesign.design import Design
from gripdesign.models.complete.constraints import constraint_derivatives, constraints, potential_q, weighted_hessian
from gripdesign.models.complete.options import CompleteOptions, n_constraints
from gripdesign.numerics import safe_norm


def gauss_solve(m, b):
    """m x = b by Gaussian elimination with partial pivoting (m small, static size).

    Used instead of ``jnp.linalg.solve`` inside the complete model's batched evaluation: with
    LAPACK's LU there, batches of 256 points and more hung XLA's CPU runtime (every thread
    idle, the result never ready; JAX 0.10.2, 2 cores). A singular m gives non-finite values.
    Column j is eliminated in step j of a ``fori_loop``, and row j substituted back in step
    n - 1 - j: the same operations as written out for each j, bit for bit, in a program a
    fraction of the size (13 x 13, 4096 lanes: compiled in 0.37 s against 1.6-1.8 s, run alike).
    """
    n = m.shape[0]
    rows = jnp.arange(n)

    def eliminate(j, a):
        piv = jnp.argmax(jnp.where(rows >= j, jnp.abs(a[:, j]), -1.0))
        a = a[rows.at[j].set(piv).at[piv].set(j)]
        return a - jnp.where(rows[:, None] > j, a[:, j][:, None] / a[j, j], 0.0) * a[j][None, :]

    a = jax.lax.fori_loop(0, n, eliminate, jnp.concatenate([m, b.reshape(n, -1)], axis=1))

    def substitute(i, x):
        j = n - 1 - i
        return x.at[j].set((a[j, n:] - a[j, :n] @ x) / a[j, j])

    return jax.lax.fori_loop(0, n, substitute, jnp.zeros_like(a[:, n:])).reshape(b.shape)


def grasp_stiffness(q, multipliers, active, design: Design, radius, options: CompleteOptions = CompleteOptions(), derivs=None):
    r"""Grasp stiffness $K_g$ (2, 2) of the disc at a KKT point, units of T / r1, and whether it is defined.

    docs/model.md section 6 in the complete model: the Hessian of $V$ felt by the disc when the
    fingers follow it on their active link (and finger-finger) contacts, $g_F(\theta, p) = 0$;
    as in the study the palm and the stops are supports, not part of $K_g$ ("for a five-point
    grasp it is still the fingers' Hessian"). The link forces that balance the tendon alone
    solve $A_\theta^T \tilde\lambda = \nabla_\theta V$ ($A = \partial g_F/\partial q$); with
    $H = \nabla^2 V - \sum_j \tilde\lambda_j \nabla^2 g_j$ the fingers settle in the least
    energy for a disc displacement:
    $$\begin{pmatrix} H_{\theta\theta} & A_\theta^T \\ A_\theta & 0 \end{pmatrix}
      \begin{pmatrix} X \\ M \end{pmatrix} = -\begin{pmatrix} H_{\theta p} \\ A_p \end{pmatrix},\qquad
      K_g = \begin{pmatrix} X \\ I \end{pmatrix}^T H \begin{pmatrix} X \\ I \end{pmatrix}.$$
    With all four links in contact $X = \partial\theta/\partial p$ of the tangent construction,
    $\tilde\lambda$ are the tendon forces and $K_g$ is exactly the study's Hessian of
    $V(\theta(p))$, stops and palm included (tested). Not defined (``ok`` False, NaN) where the
    link contacts alone cannot balance the tendon (a stop holds a finger that touches the
    disc with fewer than two links) or the system is singular (a free finger direction of
    zero curvature). ``derivs``: :func:`constraint_derivatives` at q, if the caller has them.
    """
    dtype = q.dtype
    m = n_constraints(options)
    derivs = constraint_derivatives(q, design, radius, options) if derivs is None else derivs
    idx = jnp.arange(m)
    follow = active & ((idx < 4) | (idx >= 7))
    jac = derivs.jac * follow[:, None]
    a_th, a_p = jac[:, :4], jac[:, 4:]
    dv = jax.grad(potential_q)(q, design)[:4]
    off = jnp.diag(jnp.where(follow, 0.0, 1.0).astype(dtype))
    finite = jnp.all(jnp.isfinite(jac)) & jnp.all(jnp.isfinite(dv))

    def solve(m, b, ok):
        eye = jnp.eye(m.shape[0], dtype=dtype)
        return gauss_solve(jnp.where(ok, m, eye), jnp.where(ok, b, 0.0))

    lam = solve(a_th @ a_th.T + off, a_th @ dv, finite)
    balance = jnp.max(jnp.abs(a_th.T @ lam - dv))
    h = jax.hessian(potential_q)(q, design) - weighted_hessian(lam, derivs)
    h = 0.5 * (h + h.T)
    kkt = jnp.block([[h[:4, :4], a_th.T], [a_th, off]])
    rhs = -jnp.concatenate([h[:4, 4:], a_p])
    finite = finite & jnp.all(jnp.isfinite(kkt)) & jnp.all(jnp.isfinite(rhs))
    sol = solve(kkt, rhs, finite)
    # a singular system gives non-finite values or a solution that does not solve it
    err = jnp.max(jnp.abs(kkt @ sol - rhs))
    scale = 1.0 + jnp.max(jnp.abs(rhs))
    ok = finite & jnp.all(jnp.isfinite(sol)) & (err < 1e-8 * scale) & (balance < 1e-8 * (1.0 + jnp.max(jnp.abs(dv))))
    sol = jnp.where(ok, sol, 0.0)
    proj = jnp.concatenate([sol[:4], jnp.eye(2, dtype=dtype)])
    k = proj.T @ h @ proj
    return jnp.where(ok, 0.5 * (k + k.T), jnp.nan), ok


def reduced_hessian_margin(q, multipliers, active, design, radius, options: CompleteOptions = CompleteOptions(), derivs=None):
    r"""Smallest eigenvalue of $Z^T(\nabla^2 V - \sum_j \lambda_j\nabla^2 g_j)Z$, Z a basis of the
    null space of the active gradients (no null space: the smallest active multiplier).
    ``derivs``: :func:`constraint_derivatives` at q, if the caller has them."""
    derivs = constraint_derivatives(q, design, radius, options) if derivs is None else derivs
    lam = jnp.where(active, multipliers, 0.0)
    h_l = jax.hessian(potential_q)(q, design) - weighted_hessian(lam, derivs)
    return margin_of(h_l, derivs.jac, lam, active)


def margin_of(h_l, jac, lam, active):
    """:func:`reduced_hessian_margin` from the Lagrangian's Hessian h_l (n, n: 6 for a disc, 7 for a
    shape), the constraints' Jacobian (m, n) and the active multipliers lam (zero off the active set)."""
    n = h_l.shape[0]
    jac = jax.lax.stop_gradient(jac * active[:, None])
    _, s, vt = jnp.linalg.svd(jac, full_matrices=True)
    s = jnp.concatenate([s, jnp.zeros(n - s.shape[0], s.dtype)]) if s.shape[0] < n else s[:n]
    null = s <= 1e-8 * jnp.maximum(jnp.max(s), 1.0)
    red = vt @ (0.5 * (h_l + h_l.T)) @ vt.T
    big = 1e3 * (1.0 + jnp.max(jnp.abs(red)))
    red = jnp.where(null[:, None] & null[None, :], red, 0.0) + jnp.diag(jnp.where(null, 0.0, big))
    eig = jnp.linalg.eigvalsh(red)[0]
    return jnp.where(jnp.any(null), eig, jnp.min(jnp.where(active, lam, jnp.inf)))


def holding_forces(q, multipliers, active, design: Design, radius, options: CompleteOptions = CompleteOptions(), derivs=None):
    r"""Immobilization and holding forces of a KKT point (docs/model.md section 6 in the complete model).

    Returns ``(immobilized, H)``: H (4,) for +x, -x, +y (out of the hand) and the minimum over all
    directions, units of T (0 unless immobilized; ``inf``: that direction never breaks the grasp).

    An external force $w$ (T) on the disc, with $q$ held where it is ("the object does not move
    before that"), is balanced when $\nabla V(q) = G\lambda + E w$, $G = (\nabla g_j)_{j \in A}$
    (6, |A|), $E = (0_{2\times4}, I_2)^T$. The disc is **immobilized** when every $w$ is balanced
    so: $E$ lies in the range of $G$ (no motion the active contacts allow moves the disc), $G$ has
    full column rank (the multipliers are unique: no sensitivity above $10^6$) and every active
    multiplier is positive. Then
    $\lambda(w) = \lambda_0 + S w$, $S = -(G^TG)^{-1}G^TE$, and $w = s\,d$ holds until the first
    multiplier (a link, palm or finger force, or a stop torque) reaches zero:
    $H(d) = \min_{j: S_j d < 0} \lambda_{0j} / (-S_j d)$, $H_{min} = \min_j \lambda_{0j} / |S_j|$
    (the largest circle of loads inside the polygon $\lambda_0 + S w \ge 0$).
    With all four links in contact this is the study's definition: the unstopped fingers' rows fix
    their forces, and a stopped finger's proximal force $f_1 = f_a + \lambda_L / c_1$ is its
    multiplier here (tested against :func:`gripdesign.analyze`). ``derivs``: :func:`constraint_derivatives`
    at q, if the caller has them.
    """
    dtype = q.dtype
    m = n_constraints(options)
    # alone, only the Jacobian (constraint_derivatives would build every Hessian to discard it)
    jac = jax.jacfwd(lambda w: constraints(w, design, radius, options)[0])(q) if derivs is None else derivs.jac
    g = (jac * active[:, None]).T  # (6, m), inactive columns zero
    e = jnp.concatenate([jnp.zeros((4, 2), dtype), jnp.eye(2, dtype=dtype)])
    gram = g.T @ g + jnp.diag(jnp.where(active, 0.0, 1.0).astype(dtype))
    finite = jnp.all(jnp.isfinite(gram))
    sens = -gauss_solve(jnp.where(finite, gram, jnp.eye(m, dtype=dtype)), jnp.where(finite, g.T @ e, 0.0))  # (m, 2)
    # dependent active gradients (a redundant active set, where the multipliers are not unique)
    # leave a near-zero pivot: the sensitivities blow up (written-out elimination, no LAPACK call:
    # LAPACK calls in the batched evaluation have hung XLA:CPU here, see gauss_solve)
    full_rank = finite & jnp.all(jnp.isfinite(sens)) & (jnp.max(jnp.abs(jnp.where(jnp.isfinite(sens), sens, 0.0))) < 1e6)
    sens = jnp.where(full_rank, sens, 0.0)
    in_range = jnp.max(jnp.abs(g @ sens + e)) < 1e-8
    lam = jnp.where(active, multipliers, 0.0)
    stable = jnp.all(jnp.where(active, lam > 0, True)) & jnp.any(active)
    immobilized = full_rank & in_range & stable
    sens = jnp.where(immobilized & active[:, None], sens, 0.0)
    dirs = jnp.asarray([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0]], dtype)
    rate = sens @ dirs.T  # (m, 3): d lambda / d s along each direction
    binding = rate < -1e-12
    h_dir = jnp.min(jnp.where(binding, lam[:, None] / jnp.where(binding, -rate, 1.0), jnp.inf), axis=0)
    size = jax.vmap(safe_norm)(sens)
    some = size > 1e-12
    h_min = jnp.min(jnp.where(some, lam / jnp.where(some, size, 1.0), jnp.inf))
    return immobilized, jnp.where(immobilized, jnp.concatenate([h_dir, h_min[None]]), 0.0)
