"""The two grasp models as objects of one protocol (:class:`gripdesign.GraspModel`).

``STUDY`` is the study's four-contact model (MODEL.md sections 2-6), ``COMPLETE`` the complete
contact model (section 9: the grasp is where the closing process from the open pose comes to
rest). ``StudyModel(options)`` / ``CompleteModel(options)`` carry other solver settings. Every
method is pure: no files, no pandas, no matplotlib.
"""

from __future__ import annotations

import hashlib
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from . import _report
from ._analyze import analyze, analyze_flat, analyze_point
from ._batching import padded_rows
from ._complete import CompleteOptions, analyze_complete, analyze_complete_point, contact_mode, default_start
from ._design import Design, normalize
from ._json import jsonable
from ._model import register_model
from ._equilibrium import SolverOptions
from .codes import ACTIVE_SET_NAMES, CLOSING_STATUSES, COMPLETE_OUTCOMES, HOLDING_DIRECTIONS, OUTCOMES, ContactEnd, Outcome, Status


_POSE = tuple(f"{name}{i}" for name in ("theta", "f", "c") for i in range(1, 5))
#: The study model's sweep columns, in order (after the inputs).
STUDY_COLUMNS = ("outcome", "status", "converged", "active_set", "x", "y") + _POSE + (
    "stop_torque_left", "stop_torque_right", "palm_force", "K_xx", "K_xy", "K_yy", "Q_k", "H_+x", "H_-x", "H_+y", "H_min",
    "potential", "fingers_collide", "n_stable", "contact_margin", "fragile")
#: The complete model's sweep columns, in order (after the inputs).
COMPLETE_COLUMNS = ("outcome", "status", "converged", "contact_mode", "x", "y") + _POSE + (
    "tip2", "tip4", "palm_force", "stop_torque_left", "stop_torque_right", "potential", "fingers_collide", "any_stable",
    "closing_status", "closing_steps", "immobilized", "K_xx", "K_xy", "K_yy", "Q_k", "H_+x", "H_-x", "H_+y", "H_min")


def _numpy(tree):
    return jax.tree_util.tree_map(np.asarray, tree)


def _strength_columns(a) -> dict:
    """The grasp stiffness and holding-force columns of a batch (both models): K_xx, K_xy, K_yy, Q_k, H_+x .. H_min."""
    return {"K_xx": a.stiffness[:, 0, 0], "K_xy": a.stiffness[:, 0, 1], "K_yy": a.stiffness[:, 1, 1], "Q_k": a.Q_k,
            **{f"H_{k}": a.holding_force[:, i] for i, k in enumerate(HOLDING_DIRECTIONS)}}


class StudyModel(NamedTuple):
    """The study's four-contact model (MODEL.md sections 2-6) with the search settings ``options``."""

    options: SolverOptions = SolverOptions()

    name = "study"
    outcomes = OUTCOMES
    columns = STUDY_COLUMNS
    objectives = ("max-radius", "max-radius-any", "stiffness", "holding", "immobilized-range", "grasp-range", "mean-log-qk", "robust-success", "robust-immobilized")
    verifiable = True
    monte_carlo = True
    spec_tag = ""
    file_tag = ""
    exact_chunks = True
    shares_batches = False

    def analyze(self, design, radius, *, options=None, dtype=None, start=None):
        """:func:`gripdesign.analyze` (``options`` defaults to the model's); ``start`` is refused."""
        if start is not None:
            raise ValueError("invalid --start: the closing process is part of --model complete only")
        return analyze(design, radius, options=self.options if options is None else options, dtype=dtype)

    def point(self, design, radius, options=None):
        return analyze_point(design, radius, self.options if options is None else options)

    @property
    def solver_options(self) -> SolverOptions:
        return self.options

    def for_solver(self, options):
        return StudyModel(options)

    def rejecting_collisions(self, reject: bool):
        return StudyModel(self.options._replace(reject_collisions=bool(reject)))

    def table_columns(self, design, radius, chunk_size: int, dtype) -> dict:
        """The study's sweep columns (:data:`STUDY_COLUMNS`), padded to ``chunk_size``
        with the last row so that every chunk shares one compiled batch."""
        n = len(radius)
        idx = padded_rows(0, chunk_size, n)
        d = normalize(Design(*(np.asarray(f)[idx] for f in design)), dtype)
        r = jnp.asarray(np.asarray(radius)[idx], dtype=d.base.dtype)
        cols = _study_columns(analyze_flat(d, r, self.options, True))
        return {k: np.asarray(v)[:n] for k, v in cols.items()}

    def to_dict(self, result) -> dict:
        return _report.to_dict(result)

    def format_table(self, result) -> str:
        return _report.format_table(result)

    def case_records(self, design, radius) -> list:
        return _study_records(self.analyze(design, radius))


def _study_columns(a) -> dict:
    """The scalar columns of a batch of :class:`gripdesign.Analysis` results, in table order."""
    a = _numpy(a)
    eq = a.equilibria
    sel = np.maximum(a.selected, 0)
    active = np.take_along_axis(eq.active_set, sel[:, None], axis=1)[:, 0]
    names = np.asarray(("none",) + ACTIVE_SET_NAMES)
    out = {"outcome": a.outcome, "status": a.status, "converged": a.status == Status.CONVERGED,
           "active_set": names[np.where(a.selected >= 0, active, -1) + 1], "x": a.position[:, 0], "y": a.position[:, 1]}
    for i in range(4):
        out[f"theta{i + 1}"] = a.theta[:, i]
    for i in range(4):
        out[f"f{i + 1}"] = a.contact_forces[:, i]
    for i in range(4):
        out[f"c{i + 1}"] = a.contact_lengths[:, i]
    out.update({
        "stop_torque_left": a.stop_torques[:, 0], "stop_torque_right": a.stop_torques[:, 1], "palm_force": a.palm_force,
        **_strength_columns(a),
        "potential": a.potential, "fingers_collide": a.fingers_collide, "n_stable": np.sum(eq.unique, axis=1),
        "contact_margin": a.contact_margin, "fragile": a.fragile,
    })
    return out


def _study_records(a) -> list:
    """``validate``'s view of a batch of study results: outcome, pose, holding force, stable equilibria."""
    eq, a = _numpy(a.equilibria), _numpy(a)
    out = []
    for i in range(len(a.outcome)):
        outcome = OUTCOMES[int(a.outcome[i])]
        stable = [
            dict(outcome=OUTCOMES[int(eq.outcome[i, j])], active_set=ACTIVE_SET_NAMES[int(eq.active_set[i, j])], position=eq.position[i, j].tolist(),
                 theta=eq.theta[i, j].tolist(), potential=float(eq.potential[i, j]), selected=bool(j == int(a.selected[i])))
            for j in np.flatnonzero(eq.unique[i])
        ]
        held = outcome != "failed"
        out.append(dict(
            outcome=outcome, position=a.position[i].tolist() if held else None, theta=a.theta[i].tolist() if held else None,
            holding_force=[jsonable(float(h)) for h in a.holding_force[i][:3]] if outcome == "immobilized" else None,
            fingers_collide=bool(a.fingers_collide[i]), converged=bool(a.converged[i]), stable_equilibria=stable,
        ))
    return out


class CompleteModel(NamedTuple):
    """The complete contact model (MODEL.md section 9) with the settings ``options``."""

    options: CompleteOptions = CompleteOptions()

    name = "complete"
    outcomes = COMPLETE_OUTCOMES
    columns = COMPLETE_COLUMNS
    objectives = ("max-radius", "stiffness", "holding", "immobilized-range")
    verifiable = False
    monte_carlo = False
    file_tag = "_complete"
    exact_chunks = False
    shares_batches = True  # analyze_complete(processes=): a closing is one core's work

    @property
    def spec_tag(self) -> str:
        if self.options == CompleteOptions():
            return "-complete2"  # 2: with the immobilization and holding columns (an older run does not resume)
        return "-complete2-" + hashlib.sha256(repr(tuple(self.options)).encode()).hexdigest()[:8]

    def analyze(self, design, radius, *, options=None, dtype=None, start=None):
        """:func:`gripdesign.analyze_complete` from ``start`` (default: the open pose's start)."""
        model = self if options is None else self.for_solver(options)
        return analyze_complete(design, radius, start, options=model.options, dtype=dtype)

    def point(self, design, radius, options=None):
        """:func:`gripdesign.analyze_complete_point` from :func:`~gripdesign._complete.default_start`."""
        opts = self.options if options is None else self.for_solver(options).options
        sg = jax.lax.stop_gradient
        start = default_start(jax.tree_util.tree_map(sg, design), sg(radius))
        return analyze_complete_point(design, radius, start, opts)

    @property
    def solver_options(self) -> SolverOptions:
        return self.options.study

    def for_solver(self, options):
        return CompleteModel(self.options._replace(reject_collisions=options.reject_collisions, study=options))

    def rejecting_collisions(self, reject: bool):
        return CompleteModel(self.options._replace(reject_collisions=bool(reject)))

    def table_columns(self, design, radius, chunk_size: int, dtype) -> dict:
        """The complete model's sweep columns: outcome, status, converged, contact_mode, pose, link
        forces, tip2/tip4 (contact on the fingertip), reactions, potential, any_stable, closing, then
        immobilized, the grasp stiffness (K_xx, K_xy, K_yy, Q_k) and the holding forces H_+x .. H_min."""
        a = _numpy(analyze_complete(design, radius, options=self.options, dtype=dtype))
        held = a.outcome != Outcome.FAILED
        out = {"outcome": a.outcome, "status": a.status, "converged": a.status == Status.CONVERGED,
               "contact_mode": [contact_mode(act, e) if h else "none" for act, e, h in zip(a.active, a.ends, held)],
               "x": a.position[:, 0], "y": a.position[:, 1]}
        for name, arr in (("theta", a.theta), ("f", a.link_forces), ("c", a.contact_lengths)):
            for i in range(4):
                out[f"{name}{i + 1}"] = arr[:, i]
        out.update({
            "tip2": held & a.active[:, 1] & (a.ends[:, 1] == ContactEnd.FAR_END), "tip4": held & a.active[:, 3] & (a.ends[:, 3] == ContactEnd.FAR_END),
            "palm_force": a.palm_force, "stop_torque_left": a.stop_torques[:, 0], "stop_torque_right": a.stop_torques[:, 1],
            "potential": a.potential, "fingers_collide": a.fingers_collide, "any_stable": a.any_stable,
            "closing_status": np.asarray(CLOSING_STATUSES)[a.closing_status], "closing_steps": a.closing_steps,
            "immobilized": a.immobilized, **_strength_columns(a),
        })
        return out

    def to_dict(self, result) -> dict:
        return _report.complete_to_dict(result)

    def format_table(self, result) -> str:
        return _report.format_complete_table(result)

    def case_records(self, design, radius) -> list:
        return _complete_records(self.analyze(design, radius))


def _complete_records(a) -> list:
    """``validate``'s view of a batch of complete-model results (with each grasp's contact mode)."""
    eq, a = _numpy(a.equilibria), _numpy(a)
    out = []
    for i in range(len(a.outcome)):
        outcome = COMPLETE_OUTCOMES[int(a.outcome[i])]
        held = outcome != "failed"
        stable = [
            dict(outcome=COMPLETE_OUTCOMES[int(eq.outcome[i, j])], active_set=contact_mode(eq.active[i, j], eq.ends[i, j]), position=eq.position[i, j].tolist(),
                 theta=eq.theta[i, j].tolist(), potential=float(eq.potential[i, j]), selected=bool(j == 0 and held))
            for j in np.flatnonzero(eq.unique[i])
        ]
        out.append(dict(
            outcome=outcome, position=a.position[i].tolist() if held else None, theta=a.theta[i].tolist() if held else None,
            holding_force=[jsonable(float(h)) for h in a.holding_force[i][:3]] if a.immobilized[i] else None,
            immobilized=bool(a.immobilized[i]), fingers_collide=bool(a.fingers_collide[i]), converged=bool(a.converged[i]),
            contact_mode=contact_mode(a.active[i], a.ends[i]) if held else None, stable_equilibria=stable,
        ))
    return out


#: The study's four-contact model with the default settings.
STUDY = register_model(StudyModel())
#: The complete contact model with the default settings.
COMPLETE = register_model(CompleteModel())
