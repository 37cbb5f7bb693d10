r"""The KKT polish of a shape's rest state (docs/objects.md, "Equilibrium"): the disc model's
active-set Newton method (:mod:`.kkt`) in $q = (\theta_1..\theta_4, x, y, \phi)$.

$$\nabla V(q) = \sum_j \lambda_j \nabla g_j(q),\quad \lambda \ge 0,\quad g \ge 0,\quad \lambda_j g_j = 0.$$

The object's three rows are its force and moment balance, the angle rows the joints' torque
balances. A round object (``turn`` False) has no moment on it: its $\phi$ row is replaced by
$\phi$ = its value (no force turns it). Rounds: Newton on the square system of the active set
with damped steps, then drop the most negative multiplier's constraint or add the most violated
inactive one, as in the disc model.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from gripdesign.models.complete.constraints import potential_q
from gripdesign.models.complete.kkt import active_set_update
from gripdesign.models.complete.options import CompleteOptions
from gripdesign.models.complete.shape_constraints import N_COORDS, shape_constraints
from gripdesign.numerics import value_and_jacfwd


def shape_kkt(z, active, design, obj, turn: bool = True):
    """The KKT system's value at z = (q (7,), lam (m,)): stationarity rows, then g on the active
    constraints and lam on the inactive ones."""
    q, lam = z[:N_COORDS], z[N_COORDS:]
    g, jac = value_and_jacfwd(lambda w: shape_constraints(w, design, obj)[0], q)
    stat = jax.grad(potential_q)(q, design) - jac.T @ jnp.where(active, lam, 0.0)
    if not turn:  # phi keeps its value: the row's derivative is 1 in phi, 0 in everything else
        stat = stat.at[6].set(q[6] - jax.lax.stop_gradient(q[6]))
    return jnp.concatenate([stat, jnp.where(active, g, lam)])


def shape_residual(q, lam, design, obj):
    r"""$\nabla V(q) - \sum_j \lambda_j \nabla g_j(q)$ (7,): zero at an equilibrium."""
    jac = jax.jacfwd(lambda w: shape_constraints(w, design, obj)[0])(q)
    return jax.grad(potential_q)(q, design) - jac.T @ lam


def _newton(z, active, design, obj, options: CompleteOptions, turn: bool):
    """At most ``newton_iters`` damped Newton steps (the best of four lengths, never worse)."""
    fun = lambda w: shape_kkt(w, active, design, obj, turn)  # noqa: E731

    def body(carry):
        i, w, _ = carry
        r, jac = value_and_jacfwd(fun, w)
        dz = jnp.linalg.solve(jac, -r)
        trials = jnp.stack([w + a * dz for a in (1.0, 0.5, 0.25, 0.125)])
        vals = jax.vmap(lambda t: jnp.sum(fun(t) ** 2))(trials)
        vals = jnp.where(jnp.isfinite(vals), vals, jnp.inf)
        k = jnp.argmin(vals)
        now = jnp.sum(r**2)
        better = vals[k] < now
        floor = 100 * jnp.finfo(w.dtype).eps * (1.0 + jnp.max(jnp.abs(w)))
        return i + 1, jnp.where(better, trials[k], w), ~better | (vals[k] <= floor**2)

    return jax.lax.while_loop(lambda c: (c[0] < options.newton_iters) & ~c[2], body, (jnp.asarray(0), z, jnp.asarray(False)))[1]


def shape_active_set_solve(q, lam, active, design, obj, options: CompleteOptions, turn: bool = True):
    """Active-set Newton from (q, lam, active): (z = (q, lam), active)."""
    z = jnp.concatenate([q, jnp.where(active, lam, 0.0)])

    def round_(i, carry):
        g, present = shape_constraints(carry[0][:N_COORDS], design, obj)
        z, active = active_set_update(*carry, i, g, present, N_COORDS)
        return _newton(z, active, design, obj, options, turn), active

    return jax.lax.fori_loop(0, options.active_set_rounds + 1, round_, (z, active))
