"""Plain-Python views of analysis results: JSON-ready dicts and a readable table."""

from __future__ import annotations

import jax
import numpy as np

from gripdesign.io.json import jsonable
from gripdesign.codes import END_NAMES, LINK_NAMES, contact_mode, study_contact_mode
from gripdesign.codes import ACTIVE_SET_NAMES, COMPLETE_OUTCOMES, HOLDING_DIRECTIONS, OUTCOMES, STATUSES, ContactEnd, Outcome


def _record(r, i=()) -> dict:
    """The shared keys of one study-model grasp: ``r`` an :class:`Analysis` (``i=()``) or its
    ``equilibria`` (``i`` the equilibrium's index)."""
    immobilized = int(r.outcome[i]) == Outcome.IMMOBILIZED
    return {
        "outcome": OUTCOMES[int(r.outcome[i])],
        **{k: jsonable(getattr(r, k)[i]) for k in ("position", "theta", "contact_forces", "contact_lengths", "stop_torques", "palm_force", "stiffness", "Q_k")},
        "holding_force": {k: jsonable(v) for k, v in zip(HOLDING_DIRECTIONS, np.asarray(r.holding_force[i]))} if immobilized else None,
    }


def to_dict(result: "gripdesign.Analysis") -> dict:
    """One unbatched :class:`Analysis` as a JSON-ready dict (the ``gripdesign analyze --json`` schema).

    Keys: outcome, position, theta, contact_forces, contact_lengths, stop_torques,
    palm_force, stiffness, Q_k, holding_force (null unless immobilized; an unbounded
    direction is null too), equilibria (the distinct stable equilibria, same keys),
    converged; plus status, potential, fingers_collide, link_end_distances ((c_i, l_i - c_i)
    per contact), contact_margin (their smallest), fragile (held within
    ``FRAGILE_MARGIN`` of a link end), model ("study"), contact_mode
    (e.g. "link1 + link2 + link3 + link4 + palm", null when failed), link_forces
    {link1..link4} and, per equilibrium, active_set, potential, contact_mode, link_forces.
    """
    if np.ndim(result.outcome) != 0:
        raise ValueError("to_dict takes one (design, radius) result; index a batched result first")
    out = _record(result)
    eq = result.equilibria
    listed = []
    for i in np.flatnonzero(np.asarray(eq.unique)):
        rec = _record(eq, int(i))
        rec["converged"] = True
        rec["active_set"] = ACTIVE_SET_NAMES[int(eq.active_set[i])]
        rec["potential"] = jsonable(eq.potential[i])
        rec["fingers_collide"] = bool(eq.fingers_collide[i])
        rec["selected"] = bool(i == int(result.selected))
        rec["contact_mode"] = study_contact_mode(int(eq.active_set[i]))
        rec["link_forces"] = _link_forces(eq.contact_forces[i])
        listed.append(rec)
    out["equilibria"] = listed
    out["model"] = "study"
    out["contact_mode"] = None if int(result.selected) < 0 else study_contact_mode(int(eq.active_set[int(result.selected)]))
    out["link_forces"] = _link_forces(result.contact_forces)
    out["converged"] = bool(result.converged)
    out["status"] = STATUSES[int(result.status)]
    out["potential"] = jsonable(result.potential)
    out["fingers_collide"] = bool(result.fingers_collide)
    out["link_end_distances"] = jsonable(result.link_end_distances)
    out["contact_margin"] = jsonable(result.contact_margin)
    out["fragile"] = bool(result.fragile)
    return out


def _link_forces(forces) -> dict:
    return {name: jsonable(f) for name, f in zip(LINK_NAMES, np.asarray(forces))}


def _complete_record(eq, i=None) -> dict:
    """One equilibrium of the complete model (slot ``i`` of a CompleteEquilibria, or an unbatched one)."""
    pick = (lambda a: np.asarray(a)) if i is None else (lambda a: np.asarray(a)[i])
    active, ends = pick(eq.active), pick(eq.ends)
    stable = bool(pick(eq.stable))
    return {
        "outcome": COMPLETE_OUTCOMES[int(pick(eq.outcome))],
        "contact_mode": contact_mode(active, ends),
        "position": jsonable(pick(eq.position)),
        "theta": jsonable(pick(eq.theta)),
        "link_forces": _link_forces(pick(eq.link_forces)),
        "contact_forces": jsonable(pick(eq.link_forces)),
        "palm_force": jsonable(pick(eq.palm_force)),
        "stop_torques": jsonable(pick(eq.stop_torques)),
        "contact_lengths": jsonable(pick(eq.contact_lengths)),
        "tips": [bool(active[k] and int(ends[k]) == ContactEnd.FAR_END and k in (1, 3)) for k in range(4)],
        "contact_ends": [None if not active[k] or int(ends[k]) == ContactEnd.INSIDE else END_NAMES[k][int(ends[k]) - 1] for k in range(4)],
        "potential": jsonable(pick(eq.potential)),
        "stability_margin": jsonable(pick(eq.stability_margin)),
        "stable": stable,
        "fingers_collide": bool(pick(eq.fingers_collide)),
    }


def complete_to_dict(result) -> dict:
    """One unbatched :class:`gripdesign.CompleteAnalysis` as a JSON-ready dict (``analyze --model complete --json``).

    Keys: model ("complete"), outcome (study outcomes, other_grasp or failed), contact_mode
    (e.g. "link2 + link4 + palm", null when failed), link_forces {link1..link4} (units of T),
    contact_forces (the same as a list), palm_force, stop_torques, position, theta,
    contact_lengths, tips (per link: the contact is on the rounded fingertip), contact_ends,
    potential, stability_margin, fingers_collide, start, closing {status, steps}, converged,
    status, equilibria (distinct stable equilibria found, same keys, plus selected),
    lowest_potential (index into equilibria of the lowest-V one), immobilized, holding_force
    {+x, -x, +y, min} (units of T; null unless immobilized, a null value: unbounded), stiffness
    (K_g, T / r1) and Q_k (null when failed; Q_k null where K_g is not defined).
    """
    from gripdesign.codes import CLOSING_STATUSES

    if np.ndim(result.outcome) != 0:
        raise ValueError("complete_to_dict takes one (design, radius) result; index a batched result first")
    held = int(result.outcome) != int(COMPLETE_OUTCOMES.index("failed"))
    eq = result.equilibria
    first = _complete_record(eq, 0)
    out = first if held else {k: None for k in first}
    out["outcome"] = COMPLETE_OUTCOMES[int(result.outcome)]
    out["stable"] = held
    out["tips"] = first["tips"] if held else [False] * 4
    out["fingers_collide"] = bool(result.fingers_collide)
    out["model"] = "complete"
    out["start"] = jsonable(result.start)
    out["closing"] = {"status": CLOSING_STATUSES[int(result.closing_status)], "steps": int(result.closing_steps)}
    listed, best = [], None
    for i in np.flatnonzero(np.asarray(eq.unique)):
        rec = _complete_record(eq, i)
        rec["selected"] = bool(i == 0 and held)
        if int(i) == int(result.best):
            best = len(listed)
        listed.append(rec)
    out["equilibria"] = listed
    out["lowest_potential"] = best
    out["converged"] = bool(result.converged)
    out["status"] = STATUSES[int(result.status)]
    out["immobilized"] = bool(result.immobilized)
    out["holding_force"] = {k: jsonable(v) for k, v in zip(HOLDING_DIRECTIONS, np.asarray(result.holding_force))} if out["immobilized"] else None
    out["stiffness"] = jsonable(result.stiffness) if held else None
    out["Q_k"] = jsonable(result.Q_k) if held else None
    return out


def format_complete_table(result) -> str:
    """A readable summary of one unbatched complete-model result."""
    d = complete_to_dict(result)
    sx, sy = d["start"]
    lines = [f"outcome      {d['outcome']}  ({d['status']}; complete model, closing from ({sx:.4g}, {sy:.4g}): {d['closing']['status']}, {d['closing']['steps']} steps)"]
    if d["stable"]:
        lines.append(f"contacts     {d['contact_mode']}")
        lines += _pose_lines(d)
        lines.append(f"V = {d['potential']:.6f}   stability margin {d['stability_margin']:.4g}")
        if d["Q_k"] is not None:
            k = d["stiffness"]
            lines.append(f"K_g          [[{k[0][0]:.5g}, {k[0][1]:.5g}], [{k[1][0]:.5g}, {k[1][1]:.5g}]]   Q_k = det K_g = {d['Q_k']:.5g}")
        if d["holding_force"] is not None:
            lines.append(_holding_line(d["holding_force"]))
        if d["fingers_collide"]:
            lines.append("note         the two fingers' links overlap in this position")
    lines.append(f"stable equilibria found: {len(d['equilibria'])}")
    for e in d["equilibria"]:
        mark = "*" if e["selected"] else " "
        x, y = e["position"]
        lines.append(f"  {mark} {e['outcome']:<12} {e['contact_mode']:<34} x = {_fmt(x, 8)}  y = {_fmt(y, 8)}  V = {e['potential']:.6f}")
    return "\n".join(lines)


def _fmt(v, width=10):
    if v is None:
        return "-".rjust(width)
    return f"{(0.0 if abs(v) < 5e-5 else v):{width}.4f}"


def _holding_line(h: dict) -> str:
    return "holding [T]  " + ", ".join(f"{k} {'unbounded' if v is None else f'{v:.4f}'}" for k, v in h.items()) + "   (immobilized)"


def _pose_lines(d):
    """The position, angle, force, contact-length and reaction rows shared by both tables."""
    x, y = d["position"]
    return [
        f"position     x = {_fmt(x).strip()}, y = {_fmt(y).strip()}   (units of r1)",
        "             " + "".join(f"{h:>10}" for h in ("1", "2", "3", "4")),
        "theta [rad]  " + "".join(_fmt(v) for v in d["theta"]),
        "force [T]    " + "".join(_fmt(v) for v in d["contact_forces"]),
        "c [r1]       " + "".join(_fmt(v) for v in d["contact_lengths"]),
        f"stop torques L = {_fmt(d['stop_torques'][0]).strip()}, R = {_fmt(d['stop_torques'][1]).strip()}   palm force {_fmt(d['palm_force']).strip()}",
    ]


def format_table(result: "gripdesign.Analysis") -> str:
    """A readable multi-line summary of one unbatched result."""
    d = to_dict(result)
    lines = [f"outcome      {d['outcome']}  ({d['status']})"]
    if d["outcome"] != "failed":
        lines += _pose_lines(d)
        k = d["stiffness"]
        lines.append(f"K_g          [[{k[0][0]:.5g}, {k[0][1]:.5g}], [{k[1][0]:.5g}, {k[1][1]:.5g}]]   Q_k = det K_g = {d['Q_k']:.5g}")
        if d["holding_force"] is not None:
            lines.append(_holding_line(d["holding_force"]))
        lines.append(f"margin       {d['contact_margin']:.4f}  (smallest distance of a contact to a link end, r1)"
                     + ("   FRAGILE: a contact sits at a link end (pole window)" if d["fragile"] else ""))
        if d["fingers_collide"]:
            lines.append("note         the two fingers' links overlap in this position")
    n = len(d["equilibria"])
    lines.append(f"stable equilibria found: {n}")
    for e in d["equilibria"]:
        mark = "*" if e["selected"] else " "
        x, y = e["position"]
        lines.append(f"  {mark} {e['outcome']:<12} {e['active_set']:<22} x = {_fmt(x, 8)}  y = {_fmt(y, 8)}  V = {e['potential']:.6f}")
    return "\n".join(lines)


#: The pose columns of both models' tables: theta1..4, f1..4, c1..4.
POSE_COLUMNS = tuple(f"{name}{i}" for name in ("theta", "f", "c") for i in range(1, 5))


def numpy_tree(tree):
    return jax.tree_util.tree_map(np.asarray, tree)


def strength_columns(a) -> dict:
    """The grasp stiffness and holding-force columns of a batch (both models): K_xx, K_xy, K_yy, Q_k, H_+x .. H_min."""
    return {"K_xx": a.stiffness[:, 0, 0], "K_xy": a.stiffness[:, 0, 1], "K_yy": a.stiffness[:, 1, 1], "Q_k": a.Q_k,
            **{f"H_{k}": a.holding_force[:, i] for i, k in enumerate(HOLDING_DIRECTIONS)}}
