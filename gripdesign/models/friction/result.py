"""The friction model's result (:class:`FrictionAnalysis`): the complete model's fields, then friction's own."""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from gripdesign.codes import Outcome
from gripdesign.models.complete.assemble import CompleteAnalysis
from gripdesign.models.friction.gradients import RestGradient
from gripdesign.models.friction.rest import ContactState, RestGrasp

#: The fields friction adds after the complete model's (:class:`CompleteAnalysis`).
FRICTION_RESULT_FIELDS = ("rotation", "normal_forces", "tangential_forces", "contact_states", "friction", "frictionless_grasp", "friction_holding",
                          "gradient_status")


#: The named tuple of :class:`FrictionAnalysis`: the complete model's fields, then friction's own.
FrictionFields = NamedTuple("FrictionFields", [(f, jnp.ndarray) for f in CompleteAnalysis._fields + FRICTION_RESULT_FIELDS])


class FrictionAnalysis(FrictionFields):
    """The friction model's grasp: every field of :class:`CompleteAnalysis` (the same meaning; at
    mu > 0 read from the frictional rest state), then

    rotation           the disc's angle phi at rest (rad), turned from its start
    normal_forces      (5,) normal forces of links 1..4 and the palm (T)
    tangential_forces  (5,) tangential forces, along t = (-n_y, n_x) with n the contact normal (T)
    contact_states     (5,) :class:`~gripdesign.models.friction.rest.ContactState` codes (off, stick, slip)
    friction           (5,) the friction coefficient of each contact
    frictionless_grasp the rest state is (within 1e-6 (1 + O_r)) a stable frictionless equilibrium,
                       whose stiffness, stability margin and holding forces are then reported
    friction_holding   (6,) holding forces with friction, H(+x), H(-x), H(+y), H(-y), their minimum over
                       32 directions (T) and the torque resisted (T r1): the LP upper bound of
                       :func:`~gripdesign.models.friction.holding.friction_holding`; 0 where not held
    gradient_status    :class:`~gripdesign.models.friction.gradients.RestGradient` code: what the implicit
                       derivative of the rest state covers (undefined, configuration, full)
    """

    __slots__ = ()


def combine(polished: CompleteAnalysis, rest: RestGrasp, frictionless, mu, radius) -> FrictionAnalysis:
    """The answer: where ``frictionless`` the complete model's ``polished`` analysis of the closing's
    end (rotation 0, no tangential force, each active contact at its cone's edge); elsewhere the rest
    state ``rest``, with the polished fields (stiffness, margins, holding forces) only where the rest
    state is that frictionless grasp."""
    held_f = polished.outcome != Outcome.FAILED
    near = jnp.max(jnp.abs(jnp.concatenate([polished.theta, polished.position]) - rest.q)) < 1e-6 * (1 + radius)
    same = held_f & near
    nan = jnp.nan

    def pick(frictional, complete):
        return jnp.where(frictionless, complete, frictional)

    def rest_or_nan(x, held):
        return jnp.where(held, x, nan)

    normal_f = jnp.concatenate([polished.link_forces, polished.palm_force[None]])
    active_f = polished.active[:5]
    held = rest.held
    out = dict(polished._asdict())
    frictional = dict(
        outcome=jnp.where(held, rest.outcome, Outcome.FAILED).astype(jnp.int32),
        position=rest_or_nan(rest.q[4:], held), theta=rest_or_nan(rest.q[:4], held), active=held & rest.active[:polished.active.shape[-1]],
        link_forces=rest_or_nan(rest.normal[:4], held), palm_force=rest_or_nan(rest.normal[4], held), stop_torques=rest_or_nan(rest.stops, held),
        contact_lengths=rest_or_nan(rest.contact_lengths, held), ends=jnp.where(held, rest.ends, 0).astype(polished.ends.dtype),
        potential=rest_or_nan(rest.potential, held), stability_margin=jnp.where(same, polished.stability_margin, nan),
        stiffness=jnp.where(same, polished.stiffness, nan), Q_k=jnp.where(same, polished.Q_k, nan),
        immobilized=same & polished.immobilized, holding_force=jnp.where(same, polished.holding_force, 0.0),
        margins=jnp.where(same, polished.margins, nan),
    )
    for k, v in frictional.items():
        out[k] = pick(v, out[k])
    states_f = jnp.where(active_f, ContactState.SLIP, ContactState.OFF)
    out.update(
        rotation=pick(rest_or_nan(rest.rotation, held), jnp.where(held_f, 0.0 * rest.rotation, nan)),
        normal_forces=pick(rest_or_nan(rest.normal, held), normal_f),
        tangential_forces=pick(rest_or_nan(rest.tangential, held), jnp.where(held_f, 0.0, nan) * normal_f),
        contact_states=pick(jnp.where(held, rest.state, ContactState.OFF), states_f).astype(jnp.int32),
        friction=mu, frictionless_grasp=pick(same, held_f), friction_holding=jnp.zeros(6, mu.dtype),
        # the complete model's KKT derivatives at mu = 0; for mu > 0 set by gradients.with_rest_gradients
        gradient_status=pick(RestGradient.UNDEFINED, jnp.where(held_f, RestGradient.FULL, RestGradient.UNDEFINED)).astype(jnp.int32),
    )
    return FrictionAnalysis(**out)
