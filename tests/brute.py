"""Brute-force checks over object positions: only the model's kernels, never the solver.

A stable equilibrium of MODEL.md section 4 is a strict local minimum of V over the
feasible positions (valid four-contact geometry, palm and stops respected) at which
every real contact force is positive. These helpers test that directly on grids.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

import gripdesign as gd
from gripdesign._design import normalize


@functools.partial(jax.jit)
def _fields(points, design, radius):
    def one(p):
        g = gd.hand_geometry(p, design, radius)
        v = gd.potential_of_angles(g.theta, design)
        f = gd.tendon_forces(g, design)
        valid = gd.contacts_on_links(g, design)
        left = jnp.where(jnp.isfinite(design.stop_left), g.theta[0] >= design.stop_left, True)
        right = jnp.where(jnp.isfinite(design.stop_right), g.theta[2] >= design.stop_right, True)
        feasible = valid & (p[1] >= radius) & left & right
        return v, feasible, f, g.theta

    return jax.vmap(one)(points)


def fields(points, design, radius):
    d = normalize(design)
    return _fields(jnp.asarray(points, dtype=jnp.float64), d, jnp.asarray(radius, dtype=jnp.float64))


def is_feasible_local_min(design, radius, p, h=0.05, n=41):
    """True if V at ``p`` is below V at every feasible point of a (2h x 2h) grid around it.

    Returns (is_min, n_feasible_neighbours).
    """
    xs = np.linspace(p[0] - h, p[0] + h, n)
    ys = np.linspace(p[1] - h, p[1] + h, n)
    X, Y = np.meshgrid(xs, ys)
    pts = np.stack([X.ravel(), Y.ravel()], -1)
    far = np.hypot(pts[:, 0] - p[0], pts[:, 1] - p[1]) > 1e-9
    v, feas, _, _ = (np.asarray(a) for a in fields(pts, design, radius))
    v0 = float(np.asarray(fields(np.asarray([p]), design, radius)[0])[0])
    sel = feas & far
    return bool(np.all(v[sel] > v0 - 1e-12)), int(sel.sum())


def discrete_local_minima(design, radius, x_range, y_range, nx=241, ny=401):
    """Grid points that are minima of V among their feasible 8-neighbours (feasible ones only).

    A point on the palm row (y = O_r) needs its left, right and three upper neighbours;
    an interior point all eight. Returns an (m, 2) array of positions.
    """
    xs = np.linspace(*x_range, nx)
    ys = np.linspace(radius, radius + y_range, ny)
    X, Y = np.meshgrid(xs, ys)
    pts = np.stack([X.ravel(), Y.ravel()], -1)
    v, feas, _, _ = (np.asarray(a) for a in fields(pts, design, radius))
    V = np.where(feas, v, np.inf).reshape(ny, nx)
    # pad: below the palm row counts as "no neighbour" (+inf is never lower), elsewhere as infeasible (-inf)
    P = np.full((ny + 2, nx + 2), -np.inf)
    P[1:-1, 1:-1] = V
    P[0, :] = np.inf
    centre = P[1:-1, 1:-1]
    is_min = np.isfinite(centre)
    for dj in (-1, 0, 1):
        for di in (-1, 0, 1):
            if dj == 0 and di == 0:
                continue
            nb = P[1 + dj : ny + 1 + dj, 1 + di : nx + 1 + di]
            is_min &= nb > centre
    return np.stack([X[is_min], Y[is_min]], -1)


def neighbourhood_argmin(design, radius, p, h=0.3, n=301):
    """The feasible grid point of lowest V in a (2h x 2h) square around ``p`` (grid spacing 2h/(n-1))."""
    xs = np.linspace(p[0] - h, p[0] + h, n)
    ys = np.linspace(max(p[1] - h, radius), p[1] + h, n)
    X, Y = np.meshgrid(xs, ys)
    pts = np.stack([X.ravel(), Y.ravel()], -1)
    pts = np.concatenate([pts, np.stack([xs, np.full_like(xs, radius)], -1)])  # the palm line itself
    v, feas, _, _ = (np.asarray(a) for a in fields(pts, design, radius))
    v = np.where(feas, v, np.inf)
    return pts[np.argmin(v)], 2 * h / (n - 1)
