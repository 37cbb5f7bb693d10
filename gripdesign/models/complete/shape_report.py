"""One shape grasp (:class:`~gripdesign.models.complete.shape_analysis.ShapeAnalysis`) as the JSON
object and the text of ``gripdesign analyze --object SPEC --model complete``."""

from __future__ import annotations

import numpy as np

from gripdesign.codes import CLOSING_STATUSES, COMPLETE_OUTCOMES, STATUSES
from gripdesign.io.json import jsonable
from gripdesign.models.complete.shape_analysis import shape_contact_mode
from gripdesign.models.complete.shape_constraints import layout
from gripdesign.models.complete.shape_evaluate import SHAPE_HOLDING_DIRECTIONS


def shape_to_dict(result, obj) -> dict:
    """Keys: model ("complete"), object (its type and sizes, r1), outcome, contact_mode, position,
    rotation (rad), theta, link_forces {link1..link4} (T, each link's total), palm_force,
    stop_torques, stiffness (K_g in x, y, phi), Q_k, immobilized, holding_force {+x, -x, +y (T),
    +tau, -tau (T r1), min} (null unless immobilized), start, closing {status, steps}, converged,
    status. Null values where failed."""
    if np.ndim(result.outcome) != 0:
        raise ValueError("shape_to_dict takes one result; index a batched result first")
    held = COMPLETE_OUTCOMES[int(result.outcome)] != "failed"

    def value(x):
        return jsonable(np.asarray(x)) if held else None

    immobilized = bool(result.immobilized)
    holding = dict(zip(SHAPE_HOLDING_DIRECTIONS + ("min",), np.asarray(result.holding_force)))
    return {
        "model": "complete",
        "object": {"shape": type(obj).__name__.lower(), **{k: jsonable(np.asarray(v)) for k, v in obj._asdict().items()}},
        "outcome": COMPLETE_OUTCOMES[int(result.outcome)],
        "contact_mode": shape_contact_mode(result.active, result.ends, result.features, layout(obj)) if held else None,
        "position": value(result.position), "rotation": value(result.rotation), "theta": value(result.theta),
        "link_forces": {f"link{i + 1}": jsonable(float(f)) for i, f in enumerate(np.asarray(result.link_forces))} if held else None,
        "palm_force": value(result.palm_force), "stop_torques": value(result.stop_torques),
        "stiffness": value(result.stiffness), "Q_k": value(result.Q_k), "immobilized": immobilized,
        "holding_force": {k: jsonable(float(v)) for k, v in holding.items()} if immobilized else None,
        "start": jsonable(np.asarray(result.start)),
        "closing": {"status": CLOSING_STATUSES[int(result.closing_status)], "steps": int(result.closing_steps)},
        "converged": bool(result.converged), "status": STATUSES[int(result.status)],
    }


def format_shape_table(d: dict) -> str:
    """The text of one :func:`shape_to_dict` result."""
    o = d["object"]
    sizes = ", ".join(f"{k} = {v}" for k, v in o.items() if k != "shape")
    lines = [f"object        {o['shape']} ({sizes})", f"outcome       {d['outcome']}", f"closing       {d['closing']['status']} after {d['closing']['steps']} steps"]
    if d["contact_mode"] is not None:
        x, y = d["position"]
        lines += [f"contacts      {d['contact_mode']}", f"position      x = {x:.6g}, y = {y:.6g} (r1)", f"rotation      {d['rotation']:.6g} rad",
                  "theta         " + ", ".join(f"{t:.6g}" for t in d["theta"]) + " (rad)",
                  "link forces   " + ", ".join(f"{k} {v:.6g}" for k, v in d["link_forces"].items()) + " (T)",
                  f"palm force    {d['palm_force']:.6g} (T)", f"immobilized   {'yes' if d['immobilized'] else 'no'}"]
        if d["holding_force"] is not None:
            lines.append("holding       " + ", ".join(f"{k} {('unbounded' if v is None else f'{v:.6g}')}" for k, v in d["holding_force"].items()))
    return "\n".join(lines)
