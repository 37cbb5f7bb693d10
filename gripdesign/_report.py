"""Plain-Python views of analysis results: JSON-ready dicts and a readable table."""

from __future__ import annotations

import math

import numpy as np

from ._analyze import Analysis
from ._equilibrium import ACTIVE_SET_NAMES, HOLDING_DIRECTIONS, IMMOBILIZED, OUTCOMES, STATUSES


def _clean(x):
    """Nested lists of floats with NaN/inf turned into None (strict JSON)."""
    a = np.asarray(x)
    if a.ndim == 0:
        v = a.item()
        if isinstance(v, float) and not math.isfinite(v):
            return None
        return v
    return [_clean(v) for v in a]


def _record(outcome, position, theta, contact_forces, contact_lengths, stop_torques, palm_force, stiffness, q_k, holding):
    immobilized = int(outcome) == IMMOBILIZED
    return {
        "outcome": OUTCOMES[int(outcome)],
        "position": _clean(position),
        "theta": _clean(theta),
        "contact_forces": _clean(contact_forces),
        "contact_lengths": _clean(contact_lengths),
        "stop_torques": _clean(stop_torques),
        "palm_force": _clean(palm_force),
        "stiffness": _clean(stiffness),
        "Q_k": _clean(q_k),
        "holding_force": {k: _clean(v) for k, v in zip(HOLDING_DIRECTIONS, np.asarray(holding))} if immobilized else None,
    }


def to_dict(result: Analysis) -> dict:
    """One unbatched :class:`Analysis` as a JSON-ready dict (the ``gripdesign analyze --json`` schema).

    Keys: outcome, position, theta, contact_forces, contact_lengths, stop_torques,
    palm_force, stiffness, Q_k, holding_force (null unless immobilized; an unbounded
    direction is null too), equilibria (the distinct stable equilibria, same keys),
    converged; plus status, potential, fingers_collide and, per equilibrium,
    active_set and potential.
    """
    if np.ndim(result.outcome) != 0:
        raise ValueError("to_dict takes one (design, radius) result; index a batched result first")
    out = _record(
        result.outcome,
        result.position,
        result.theta,
        result.contact_forces,
        result.contact_lengths,
        result.stop_torques,
        result.palm_force,
        result.stiffness,
        result.Q_k,
        result.holding_force,
    )
    eq = result.equilibria
    listed = []
    for i in np.flatnonzero(np.asarray(eq.unique)):
        rec = _record(
            eq.outcome[i],
            eq.position[i],
            eq.theta[i],
            eq.contact_forces[i],
            eq.contact_lengths[i],
            eq.stop_torques[i],
            eq.palm_force[i],
            eq.stiffness[i],
            eq.Q_k[i],
            eq.holding_force[i],
        )
        rec["converged"] = True
        rec["active_set"] = ACTIVE_SET_NAMES[int(eq.active_set[i])]
        rec["potential"] = _clean(eq.potential[i])
        rec["fingers_collide"] = bool(eq.fingers_collide[i])
        rec["selected"] = bool(i == int(result.selected))
        listed.append(rec)
    out["equilibria"] = listed
    out["converged"] = bool(result.converged)
    out["status"] = STATUSES[int(result.status)]
    out["potential"] = _clean(result.potential)
    out["fingers_collide"] = bool(result.fingers_collide)
    return out


def _fmt(v, width=10):
    if v is None:
        return "-".rjust(width)
    return f"{(0.0 if abs(v) < 5e-5 else v):{width}.4f}"


def format_table(result: Analysis) -> str:
    """A readable multi-line summary of one unbatched result."""
    d = to_dict(result)
    lines = [f"outcome      {d['outcome']}  ({d['status']})"]
    if d["outcome"] != "failed":
        x, y = d["position"]
        lines.append(f"position     x = {_fmt(x).strip()}, y = {_fmt(y).strip()}   (units of r1)")
        lines.append("             " + "".join(f"{h:>10}" for h in ("1", "2", "3", "4")))
        lines.append("theta [rad]  " + "".join(_fmt(v) for v in d["theta"]))
        lines.append("force [T]    " + "".join(_fmt(v) for v in d["contact_forces"]))
        lines.append("c [r1]       " + "".join(_fmt(v) for v in d["contact_lengths"]))
        lines.append(f"stop torques L = {_fmt(d['stop_torques'][0]).strip()}, R = {_fmt(d['stop_torques'][1]).strip()}   palm force {_fmt(d['palm_force']).strip()}")
        k = d["stiffness"]
        lines.append(f"K_g          [[{k[0][0]:.5g}, {k[0][1]:.5g}], [{k[1][0]:.5g}, {k[1][1]:.5g}]]   Q_k = det K_g = {d['Q_k']:.5g}")
        if d["holding_force"] is not None:
            h = d["holding_force"]
            lines.append("holding [T]  " + ", ".join(f"{k} {'unbounded' if v is None else f'{v:.4f}'}" for k, v in h.items()))
        if d["fingers_collide"]:
            lines.append("note         the two fingers' links overlap in this position")
    n = len(d["equilibria"])
    lines.append(f"stable equilibria found: {n}")
    for e in d["equilibria"]:
        mark = "*" if e["selected"] else " "
        x, y = e["position"]
        lines.append(f"  {mark} {e['outcome']:<12} {e['active_set']:<22} x = {_fmt(x, 8)}  y = {_fmt(y, 8)}  V = {e['potential']:.6f}")
    return "\n".join(lines)
