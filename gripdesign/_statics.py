r"""Frictionless statics with constant tendon tension (MODEL.md section 3).

Non-dimensional joint torques are 1 (proximal) and rho (distal). Finger equilibrium:

$$f_b = \frac{\rho - k_b\theta_2}{c_2},\qquad
  f_a = \frac{1 - k_a\theta_1 - f_b\,(c_2 + l_1\cos\theta_2)}{c_1},$$

net force on the object $F = f_a n_1 + f_b n_2 + f_c n_3 + f_d n_4$, and the potential
(units of T r1) $V = -(\theta_1 + \rho\theta_2 + \theta_3 + \rho\theta_4)
+ \tfrac{k_a}{2}(\theta_1^2 + \theta_3^2) + \tfrac{k_b}{2}(\theta_2^2 + \theta_4^2)$,
with $F = -\nabla V$ and grasp stiffness $K_g = -\partial F/\partial p = \nabla^2 V$.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from ._design import Design
from ._geometry import HandGeometry, hand_geometry


def tendon_forces(geom: HandGeometry, design: Design):
    """(4,) contact forces f_a, f_b, f_c, f_d produced by the tendon and springs (units of T).

    Where the configuration does not exist (outside the tangent construction's domain,
    or a contact length of exactly 0) the forces are 0, with finite gradients.
    """
    th1, th2, th3, th4 = geom.theta
    c = geom.contact_length
    ok = geom.domain_ok & (c > 0)
    inv_c = jnp.where(ok, 1.0 / jnp.where(ok, c, 1.0), 0.0)
    fb = (design.rho - design.k_b * th2) * inv_c[1]
    fd = (design.rho - design.k_b * th4) * inv_c[3]
    fa = (1.0 - design.k_a * th1 - fb * (c[1] + design.l1 * jnp.cos(th2))) * inv_c[0]
    fc = (1.0 - design.k_a * th3 - fd * (c[3] + design.l1 * jnp.cos(th4))) * inv_c[2]
    return jnp.where(geom.domain_ok, jnp.stack([fa, fb, fc, fd]), 0.0)


def net_force(position, design: Design, radius):
    """Net force F (2,) of the fingers on the object at ``position``, units of T."""
    geom = hand_geometry(position, design, radius)
    f = tendon_forces(geom, design)
    return f @ geom.normal


def potential_of_angles(theta, design: Design):
    """Hand potential V (units of T r1) as a function of the joint angles (4,)."""
    th1, th2, th3, th4 = theta
    return (
        -(th1 + design.rho * th2 + th3 + design.rho * th4)
        + 0.5 * design.k_a * (th1**2 + th3**2)
        + 0.5 * design.k_b * (th2**2 + th4**2)
    )


def potential(position, design: Design, radius):
    """V(p): the potential of the four-contact configuration at object centre ``position``."""
    return potential_of_angles(hand_geometry(position, design, radius).theta, design)


def stiffness(position, design: Design, radius):
    """Grasp stiffness K_g (2, 2) = Hessian of V at ``position`` (exact, by autodiff)."""
    return jax.hessian(potential)(jnp.asarray(position), design, radius)
