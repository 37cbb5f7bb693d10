"""The friction model's story for one configuration (docs/friction.md): close with friction, read the rest, polish at mu = 0.

:func:`analyze_friction_point` is the pure kernel (``jit`` and ``vmap`` through it): the frictional
closing from the open pose (:func:`gripdesign.models.friction.closing.friction_closing`), its rest
state read as a grasp (:func:`gripdesign.models.friction.rest.rest_grasp`), and the complete model's
polish of that rest state (:func:`gripdesign.models.complete.pipeline.analysis_from_closing`), which
is the answer where the design is frictionless and the frictionless reading of it elsewhere; then
the holding forces with friction at the grasp (:func:`gripdesign.models.friction.holding.friction_holding`).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from gripdesign.codes import Outcome
from gripdesign.design import Design
from gripdesign.models.complete.options import CompleteOptions
from gripdesign.models.complete.pipeline import analysis_from_closing
from gripdesign.models.friction.closing import friction_closing
from gripdesign.models.friction.contacts import contact_friction
from gripdesign.models.friction.gradients import with_rest_gradients
from gripdesign.models.friction.holding import friction_holding
from gripdesign.models.friction.result import FrictionAnalysis, combine
from gripdesign.models.friction.rest import rest_grasp
from gripdesign.models.study.equilibria import equilibria


def analyze_friction_point(design: Design, radius, start, options: CompleteOptions = CompleteOptions()) -> FrictionAnalysis:
    """Pure kernel: the friction model's grasp of one design for one radius and disc start.

    Where mu = mu_palm = 0 it is the complete model's analysis of the closing's end (docs/friction.md,
    "mu = 0"); elsewhere the grasp is the frictional rest state itself (friction's equilibria form
    regions, so there is no point to polish to), reported with the complete model's fields.
    """
    sg = jax.lax.stop_gradient
    d0, r0 = jax.tree_util.tree_map(sg, design), sg(radius)
    q, lam, minus, phi, steps, status = friction_closing(d0, r0, sg(jnp.asarray(start, r0.dtype)), options)
    rest = rest_grasp(q, lam, minus, phi, status, d0, r0, options)
    study = equilibria(d0, r0, options.study)
    polished = analysis_from_closing(design, radius, start, (q, lam, steps, status), study, options)
    frictionless = jnp.all(contact_friction(d0) == 0)
    grasp = combine(polished, rest, frictionless, contact_friction(d0), r0)
    held = grasp.outcome != Outcome.FAILED
    at = jnp.where(held, sg(jnp.concatenate([grasp.theta, grasp.position])), q)
    grasp = grasp._replace(friction_holding=friction_holding(at, grasp.active, held, d0, r0, options))
    return with_rest_gradients(grasp, design, radius, options)  # implicit tangents of the rest state (mu > 0)
