"""Closed-form 2x2 linear algebra, NaN-free in value and gradient at singular matrices."""

from __future__ import annotations

import jax.numpy as jnp


def det2(m):
    return m[0, 0] * m[1, 1] - m[0, 1] * m[1, 0]


def solve2(m, b):
    r"""Solve $m x = b$ for a 2x2 ``m``; returns (x, ok) with x = 0 where ``m`` is singular.

    Singular means $|\det m| \le 10^{-13}\,\|m\|^2$ (relative), so the double ``where``
    keeps both the value and its gradient finite there.
    """
    det = det2(m)
    scale = jnp.sum(m * m)
    ok = jnp.abs(det) > 1e-13 * scale
    inv_det = jnp.where(ok, 1.0 / jnp.where(ok, det, 1.0), 0.0)
    x0 = (m[1, 1] * b[0] - m[0, 1] * b[1]) * inv_det
    x1 = (m[0, 0] * b[1] - m[1, 0] * b[0]) * inv_det
    return jnp.stack([x0, x1]), ok


def safe_norm(v):
    s = v @ v
    ok = s > 0
    return jnp.where(ok, jnp.sqrt(jnp.where(ok, s, 1.0)), 0.0)


def perp(v):
    """Rotate a 2-vector by +90 degrees."""
    return jnp.stack([-v[1], v[0]])
