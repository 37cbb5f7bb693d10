"""The friction model (docs/friction.md) as a :class:`gripdesign.GraspModel`."""

from __future__ import annotations

import hashlib
from typing import NamedTuple

import jax
import numpy as np

from gripdesign.codes import COMPLETE_OUTCOMES, LINK_NAMES, Outcome, contact_mode
from gripdesign.io.json import jsonable
from gripdesign.models import report as _report
from gripdesign.models.complete.closing import default_start
from gripdesign.models.complete.model import COMPLETE_COLUMNS, result_columns
from gripdesign.models.complete.options import CompleteOptions
from gripdesign.models.friction.analysis import analyze_friction, check_friction_options
from gripdesign.models.friction.pipeline import analyze_friction_point
from gripdesign.models.friction.gradients import REST_GRADIENTS
from gripdesign.models.friction.holding import FRICTION_HOLDING_NAMES
from gripdesign.models.friction.rest import CONTACT_STATES
from gripdesign.models.protocol import register_model
from gripdesign.models.report import numpy_tree
from gripdesign.models.study.equilibria import SolverOptions

#: The frictional contacts' names in the friction columns and JSON.
CONTACT_NAMES = tuple(LINK_NAMES) + ("palm",)
#: The friction model's sweep columns: the complete model's, then rotation, tangential forces, contact states.
FRICTION_COLUMNS = (COMPLETE_COLUMNS + ("rotation",) + tuple(f"ft_{c}" for c in CONTACT_NAMES) + tuple(f"state_{c}" for c in CONTACT_NAMES)
                    + tuple(f"Hf_{k}" for k in FRICTION_HOLDING_NAMES))


class FrictionModel(NamedTuple):
    """The friction model (docs/friction.md) with the complete model's closing settings ``options``."""

    options: CompleteOptions = CompleteOptions()

    name = "friction"
    outcomes = COMPLETE_OUTCOMES
    columns = FRICTION_COLUMNS
    objectives = ()
    verifiable = False
    monte_carlo = False
    file_tag = "_friction"
    exact_chunks = False
    shares_batches = False

    @property
    def spec_tag(self) -> str:
        return "-friction1" + ("" if self.options == CompleteOptions() else "-" + hashlib.sha256(repr(tuple(self.options)).encode()).hexdigest()[:8])

    def analyze(self, design, radius, *, options=None, dtype=None, start=None):
        """:func:`~gripdesign.models.friction.analysis.analyze_friction` from ``start`` (default: the open pose's start)."""
        model = self if options is None else self.for_solver(options)
        return analyze_friction(design, radius, start, options=model.options, dtype=dtype)

    def point(self, design, radius, options=None):
        opts = self.options if options is None else self.for_solver(options).options
        check_friction_options(opts)
        sg = jax.lax.stop_gradient
        return analyze_friction_point(design, radius, default_start(jax.tree_util.tree_map(sg, design), sg(radius)), opts)

    @property
    def solver_options(self) -> SolverOptions:
        return self.options.study

    def for_solver(self, options):
        return FrictionModel(self.options._replace(reject_collisions=options.reject_collisions, study=options))

    def rejecting_collisions(self, reject: bool):
        return FrictionModel(self.options._replace(reject_collisions=bool(reject)))

    def table_columns(self, design, radius, chunk_size: int, dtype) -> dict:
        """The complete model's columns from the friction model's grasp, then ``rotation``, the
        tangential forces ``ft_link1`` .. ``ft_palm`` (T), the contact states ``state_link1`` .. ``state_palm``
        and the holding forces with friction ``Hf_+x`` .. ``Hf_torque``."""
        a = numpy_tree(self.analyze(design, radius, dtype=dtype))
        out = dict(result_columns(a), rotation=a.rotation)
        for i, c in enumerate(CONTACT_NAMES):
            out[f"ft_{c}"] = a.tangential_forces[:, i]
        for i, c in enumerate(CONTACT_NAMES):
            out[f"state_{c}"] = np.asarray(CONTACT_STATES)[a.contact_states[:, i]]
        for i, k in enumerate(FRICTION_HOLDING_NAMES):
            out[f"Hf_{k}"] = a.friction_holding[:, i]
        return out

    def to_dict(self, result) -> dict:
        return friction_to_dict(result)

    def format_table(self, result) -> str:
        return format_friction_table(result)

    def case_records(self, design, radius) -> list:
        return friction_records(self.analyze(design, radius))


def friction_records(a) -> list:
    """``validate``'s view of a batch of friction-model results ``a``."""
    a = numpy_tree(a)
    out = []
    for i in range(len(a.outcome)):
        held = int(a.outcome[i]) != Outcome.FAILED
        out.append(dict(outcome=COMPLETE_OUTCOMES[int(a.outcome[i])], position=a.position[i].tolist() if held else None,
                        theta=a.theta[i].tolist() if held else None, rotation=float(a.rotation[i]) if held else None,
                        contact_mode=contact_mode(a.active[i], a.ends[i]) if held else None, immobilized=bool(a.immobilized[i]),
                        # validate pushes at 0.5 H and 1.5 H: only the frictionless H is exact (the LP's is an upper bound)
                        holding_force=[jsonable(float(h)) for h in a.holding_force[i][:3]] if a.immobilized[i] and not np.any(a.friction[i]) else None,
                        converged=bool(a.converged[i]), stable_equilibria=[]))
    return out


def friction_to_dict(result) -> dict:
    """One unbatched friction result as JSON: the complete model's keys (``analyze --model complete
    --json``) with the rest state's values, then rotation, friction, normal_forces,
    tangential_forces and contact_states per contact (link1..link4, palm), frictionless_grasp,
    gradient_status (:data:`~gripdesign.models.friction.gradients.REST_GRADIENTS`), and
    friction_holding {+x, -x, +y, -y, min, torque} (null when failed; a null value: unbounded)."""
    out = _report.complete_to_dict(result)
    held = int(result.outcome) != Outcome.FAILED
    out["model"] = "friction"
    if held:
        out["position"], out["theta"] = jsonable(result.position), jsonable(result.theta)
        out["link_forces"] = {n: jsonable(v) for n, v in zip(LINK_NAMES, np.asarray(result.link_forces))}
        out["contact_forces"] = jsonable(result.link_forces)
        out["palm_force"], out["stop_torques"] = jsonable(result.palm_force), jsonable(result.stop_torques)
        out["contact_mode"] = contact_mode(np.asarray(result.active), np.asarray(result.ends))
        out["potential"] = jsonable(result.potential)
    per = lambda x: {c: jsonable(float(v)) for c, v in zip(CONTACT_NAMES, np.asarray(x))}  # noqa: E731
    out.update(rotation=jsonable(float(result.rotation)), friction=per(result.friction), normal_forces=per(result.normal_forces),
               tangential_forces=per(result.tangential_forces),
               contact_states={c: CONTACT_STATES[int(s)] for c, s in zip(CONTACT_NAMES, np.asarray(result.contact_states))},
               frictionless_grasp=bool(result.frictionless_grasp), gradient_status=REST_GRADIENTS[int(result.gradient_status)],
               friction_holding={k: jsonable(float(v)) for k, v in zip(FRICTION_HOLDING_NAMES, np.asarray(result.friction_holding))} if held else None)
    return out


def format_friction_table(result) -> str:
    """A readable summary of one unbatched friction result (the rest state's values)."""
    d = friction_to_dict(result)
    sx, sy = d["start"]
    lines = [f"outcome      {d['outcome']}  ({d['status']}; friction model, closing from ({sx:g}, {sy:g}): {d['closing']['status']}, {d['closing']['steps']} steps)"]
    if d["position"] is not None:
        (x, y), th = d["position"], d["theta"]
        lines += [f"contacts     {d['contact_mode']}", f"position     x = {x:.4f}, y = {y:.4f}   (units of r1), rotation {d['rotation']:.3g} rad",
                  "theta [rad]  " + "  ".join(f"{t:8.4f}" for t in th), f"V = {d['potential']:.6f}   immobilized (frictionless meaning): {d['immobilized']}"]
    lines.append(f"friction     mu {d['friction']['link1']:g}, palm {d['friction']['palm']:g}")
    for c in CONTACT_NAMES:
        n, t = d["normal_forces"][c], d["tangential_forces"][c]
        show = (lambda v: "-" if v is None else f"{v:8.4f}")  # noqa: E731
        lines.append(f"  {c:6s} {d['contact_states'][c]:5s}  normal {show(n)} T  tangential {show(t)} T")
    if d["friction_holding"] is not None:
        h = d["friction_holding"]
        shown = ", ".join(f"{k} {'unbounded' if v is None else format(v, '.4g')}" for k, v in h.items())
        hmin = h["min"]
        lines.append("held with friction against every push up to H_min = " + ("unbounded" if hmin is None else f"{hmin:.4g} T")
                     if hmin is None or hmin > 0 else "some push moves it (H_min = 0)")
        lines.append(f"  H [T; torque T r1]: {shown}")
    return "\n".join(lines)


#: The friction model with the default settings.
FRICTION = register_model(FrictionModel())
