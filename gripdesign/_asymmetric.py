r"""Seeds for free (four-point) equilibria of hands whose fingers are not mirror images.

A free equilibrium solves $F(p) = 0$ in the object centre $p = (x, y)$. With
mirror-image fingers $F_x(0, y) = 0$ identically, so the free set is found by
bracketing $F_y$ along the axis $x = 0$ (``_equilibrium._seeds``). With different
fingers (lengths, torque-ratio profiles or springs per finger) the curve
$\Gamma = \{F_x = 0\}$ leaves the axis and so does the grasp.

This module follows $\Gamma$ instead: for heights $y_j$ sampled exactly as the axis
scan samples them (by the left proximal contact length $s$ at $x = 0$, geometrically
refined next to the joints, where the valid window can be a sliver), it solves
$F_x(x, y_j) = 0$ for $x$ by safeguarded Newton steps, warm-started from the
previous height (a continuation of $\Gamma$; ``lax.scan``), and also from the axis (the
better of the two is kept). Along $\Gamma$ it brackets
sign changes of $F_y$, refines each bracket by bisection in $s$ (re-solving $x$ at
every step), and returns the results as seeds; the caller polishes them in 2-D.

Why this finds them: at a stable free equilibrium $K_g = -\partial F/\partial p$ is
positive definite, so $\partial F_x/\partial x = -K_{xx} < 0$ there and $\Gamma$ is locally a
graph $x = X(y)$ on which Newton in $x$ converges; $F_y$ changes sign along $\Gamma$ at
the equilibrium (with $\mathrm{d}F_y/\mathrm{d}y|_\Gamma = -\det K_g / K_{xx} < 0$). For mirror
fingers $X \equiv 0$ and this reduces to the axis scan.

Limits (measured on 64 random asymmetric designs against a dense 2-D brute force): 17 of
21 free grasps found (the axis scan alone: 3). The misses are grasps on a branch of
$\Gamma$ that neither start (the continuation, the axis) reaches at those heights
($\Gamma$ has several branches, or folds between heights); not diagnosed further.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ._design import Design, finger
from ._geometry import hand_geometry
from ._statics import resultant, tendon_forces

#: Damped Newton step lengths tried per iteration along x (the best valid one is kept).
_ALPHAS = (1.0, 0.5, 0.2)


def _force(p, design, radius):
    geom = hand_geometry(p, design, radius)
    f = resultant(tendon_forces(geom, design), geom.normal)
    return f, geom.domain_ok & jnp.all(jnp.isfinite(f))


def _solve_x(x0, y, design, radius, iters, x_max):
    """x with F_x(x, y) = 0 by ``iters`` safeguarded Newton steps from x0; returns (x, F(x, y), ok)."""
    alphas = jnp.asarray(_ALPHAS, dtype=y.dtype)

    def fx(x):
        f, ok = _force(jnp.stack([x, y]), design, radius)
        return f[0], ok

    def merit(x):
        f, ok = fx(x)
        return jnp.where(ok & (jnp.abs(x) <= x_max), jnp.abs(f), jnp.inf)

    def body(_, x):
        (f, ok), (df, _) = jax.jvp(fx, (x,), (jnp.ones_like(x),))
        step = jnp.where(ok & (df != 0), f / jnp.where(df != 0, df, 1.0), 0.0)
        # a step larger than the object's reach would jump to another branch of F_x = 0
        step = jnp.clip(step, -0.5 * radius, 0.5 * radius)
        trials = x - alphas * step
        m = jax.vmap(merit)(trials)
        k = jnp.argmin(m)
        return jnp.where(m[k] < merit(x), trials[k], x)

    x = jax.lax.fori_loop(0, iters, body, x0)
    f, ok = _force(jnp.stack([x, y]), design, radius)
    return x, f, ok


def off_axis_free_seeds(design: Design, radius, n: int, k: int, bisect_iters: int, newton_iters: int = 3):
    r"""Up to ``k`` seeds (k, 2) of free equilibria off the axis and whether each slot holds one (k,).

    ``n`` heights along $\Gamma$ (as the axis scan), ``bisect_iters`` bisection steps per
    bracket, ``newton_iters`` Newton steps in x per height.
    """
    dtype = radius.dtype
    reach = radius + design.thickness
    half = design.base / 2
    fl, fr = finger(design, 0), finger(design, 1)
    l1_max = jnp.maximum(fl.l1, fr.l1)
    c_lo = jnp.maximum(1e-6 * l1_max, 4 * jnp.sqrt(jnp.finfo(dtype).eps) * reach)
    c_hi = l1_max * (1 - 1e-6)
    s_lo = jnp.maximum(jnp.sqrt(jnp.maximum(radius**2 + half**2 - reach**2, 0.0)), c_lo)
    n_geo = n // 4
    frac = jnp.concatenate([jnp.zeros(1), jnp.geomspace(1e-6, 1.0 / 16, n_geo, endpoint=False)[1:], jnp.linspace(1.0 / 16, 1.0, n - n_geo)])
    s = (s_lo + (c_hi - s_lo) * frac.astype(dtype)).astype(dtype)

    def height(si):
        return jnp.sqrt(jnp.maximum(si**2 + reach**2 - half**2, 0.0))

    # how far off the axis a free grasp can sit: both proximal contacts within reach
    x_max = half + l1_max + reach

    def step(x_prev, si):
        # two starts per height: the continuation (the previous height's x, kept even when
        # not yet on the curve, which can bend away faster than the heights step) and the
        # axis x = 0 (where the curve starts for nearly mirror fingers); the better one wins
        x2, f2, ok2 = jax.vmap(lambda x0: _solve_x(x0, height(si), design, radius, newton_iters, x_max))(jnp.stack([x_prev, jnp.zeros_like(x_prev)]))
        b = jnp.argmin(jnp.where(ok2, jnp.abs(f2[:, 0]), jnp.inf))
        x, f, ok = x2[b], f2[b], ok2[b]
        on_curve = ok & (jnp.abs(f[0]) <= 10 * jnp.sqrt(jnp.finfo(dtype).eps) * (1 + jnp.abs(f[1])))
        return jnp.where(ok, x, 0.0), (x, f[1], on_curve)

    _, (xs, h, ok) = jax.lax.scan(step, jnp.zeros((), dtype), s)
    h = jnp.where(ok, h, 1.0)
    mag = jnp.abs(h)
    # a force pole (a contact length through 0) is a sign change through infinity
    rising_left = jnp.concatenate([jnp.array([False]), mag[1:-1] > mag[:-2]])
    rising_right = jnp.concatenate([mag[1:-1] > mag[2:], jnp.array([False])])
    no_pole = ~(rising_left & rising_right)
    bracket = ((h[:-1] == 0) | (h[:-1] * h[1:] < 0)) & ok[:-1] & ok[1:] & no_pole & (c_hi > s_lo)
    idx = jnp.nonzero(bracket, size=k, fill_value=0)[0]
    found = bracket[idx] & (jnp.arange(k) < jnp.sum(bracket))

    def refine(a, b, xa, xb):
        def at(si, x0):
            x, f, ok = _solve_x(x0, height(si), design, radius, 2, x_max)
            return x, jnp.where(ok, f[1], jnp.nan)

        ha = at(a, xa)[1]

        def body(_, st):
            a, b, xa, xb, ha = st
            m = 0.5 * (a + b)
            xm, hm = at(m, 0.5 * (xa + xb))
            left = ha * hm <= 0
            return (jnp.where(left, a, m), jnp.where(left, m, b), jnp.where(left, xa, xm), jnp.where(left, xm, xb), jnp.where(left, ha, hm))

        a, b, xa, xb, _ = jax.lax.fori_loop(0, bisect_iters, body, (a, b, xa, xb, ha))
        m = 0.5 * (a + b)
        xm, _ = at(m, 0.5 * (xa + xb))
        return jnp.stack([xm, height(m)])

    seeds = jax.vmap(refine)(s[idx], s[idx + 1], xs[idx], xs[idx + 1])
    return seeds, found & jnp.all(jnp.isfinite(seeds), axis=1)
