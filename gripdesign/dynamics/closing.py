"""``gd.simulate_closing``: the hand closing in finite time, batched over designs and radii.

Each case is the :func:`gripdesign.to_mjcf` model of its design and radius with the masses and
damping of a :class:`~gripdesign.dynamics.params.Dynamics`. The fingers start open (theta1 at
its stop, or ``open_angle`` without one; distal links straight), at rest, the disc free at
``start`` (default: the complete model's start, x = 0 just clear of the open fingers). The
tendon's tension follows the ramp T(t) = T min(1, t / rise_time) (the motor's control) and
the batch is stepped by an engine (:mod:`.engines`) in chunks until every case is at rest, has
lost its disc, or reaches ``t_max``. The end state is classified by its contacts, as
``gripdesign validate`` does, and compared with the complete model's closing (MODEL.md section
9, ``closing="free"`` with the same ratio of the disc's damping to a joint's) from the same start.
"""

from __future__ import annotations

import math
from enum import IntEnum
from typing import NamedTuple

import numpy as np

from gripdesign.dynamics.engines import DEFAULT_ENGINE, get_engine
from gripdesign.dynamics.params import QUASI_STATIC, check_dynamics


class ClosingOutcome(IntEnum):
    """How a dynamic closing ends."""

    HELD = 0  # at rest with the disc touched by a finger
    EJECTED = 1  # the disc is out of the fingers' reach (or no finger touches it at rest)
    NOT_AT_REST = 2  # still moving at t_max
    WRAPPED = 3  # a finger joint turned past wrap_angle: a link swung through its neighbour, which a real finger cannot


CLOSING_OUTCOMES = tuple(o.name.lower() for o in ClosingOutcome)


class RestCriteria(NamedTuple):
    """When a closing stops (model units): ``t_max``, the rest check every ``chunk_steps`` steps
    (a whole chunk with every speed below ``rest_speed``, after the tension has risen), and a
    joint past ``wrap_angle`` (the finger slipped past the disc). A symmetric hand can come to
    rest on an equilibrium that is unstable in x: at its first rest the disc is pushed sideways
    with the force ``nudge`` (T) for ``nudge_time`` (t0), as ``gripdesign validate`` does, and the
    closing goes on to its next rest (``nudge = 0``: no push)."""

    t_max: float = 200.0
    chunk_steps: int = 500
    rest_speed: float = 1e-5
    wrap_angle: float = 2 * math.pi
    nudge: float = 0.005
    nudge_time: float = 2.0


class DynamicClosing(NamedTuple):
    """Results of :func:`simulate_closing`, each with the broadcast shape of design and radius as leading axes.

    outcome        :class:`ClosingOutcome` codes (int): held, ejected, not at rest, wrapped
    position       (..., 2) the disc's end position (r1); theta (..., 4) the end joint angles (rad)
    contact_mode   end contact set in ``gripdesign validate``'s notation ("link2 + link4 + palm"; "" if none)
    grasp          the validation's name of the end state (four_point, ..., other_grasp, failed)
    rest_time      time at which every speed fell below ``rest_speed`` for good (t0; NaN if not at rest)
    peak_speed     the disc's largest speed during the closing (r1 / t0)
    start          (..., 2) the disc's start position
    complete_outcome  the complete model's outcome name from the same start (None where not compared)
    matches_complete  the end state is the complete model's grasp: both lose the disc, or both hold it
                      with the same contact set within the validation's tolerances
    """

    outcome: np.ndarray
    position: np.ndarray
    theta: np.ndarray
    contact_mode: np.ndarray
    grasp: np.ndarray
    rest_time: np.ndarray
    peak_speed: np.ndarray
    start: np.ndarray
    complete_outcome: np.ndarray
    matches_complete: np.ndarray


class _Loop(NamedTuple):
    """The closing loop's state over the n cases (``status``: -1 running, else a ClosingOutcome;
    ``phase``: 0 closing, 1 nudged until ``nudge_end``, 2 settling after the nudge; ``first_rest``
    and ``first_position``: the time and disc position of the first rest)."""

    time: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    status: np.ndarray
    last_moving: np.ndarray
    peak_speed: np.ndarray
    phase: np.ndarray
    nudge_end: np.ndarray
    first_rest: np.ndarray
    first_position: np.ndarray


def flat_cases(design, radius):
    """(list of scalar Designs, radii (n,), broadcast shape) of ``design`` and ``radius``."""
    from gripdesign.design import Design

    fields = {k: v for k, v in design._asdict().items() if v is not None}
    shape = np.broadcast_shapes(np.shape(radius), *(np.shape(v) for v in fields.values()))
    flat = {k: np.broadcast_to(np.asarray(v, float), shape).ravel() for k, v in fields.items()}
    radii = np.broadcast_to(np.asarray(radius, float), shape).ravel()
    designs = [Design(**{k: float(v[i]) for k, v in flat.items()}) for i in range(radii.size)]
    return designs, radii, shape


def open_angles(design, open_angle: float) -> np.ndarray:
    """(4,) the open pose: theta1 at its stop (``open_angle`` without one), straight distal links."""
    stops = [getattr(design, k) for k in ("stop_left", "stop_right")]
    th1 = [open_angle if s is None or not math.isfinite(float(s)) else float(s) for s in stops]
    return np.array([th1[0], 0.0, th1[1], 0.0])


def _open_design(design, angles):
    """``design`` with its open angles as stops: the complete model's start clears those fingers."""
    return design._replace(stop_left=float(angles[0]), stop_right=float(angles[2]))


def default_starts(designs, radii, open_angle):
    """(n, 2) the complete model's default start of each case, clear of the fingers opened to ``open_angle``."""
    from gripdesign.models.complete.closing import default_start

    return np.array([np.asarray(default_start(_open_design(d, open_angles(d, open_angle)), r)) for d, r in zip(designs, radii)], float)


def check_starts(designs, radii, starts, open_angle):
    """``ValueError`` where a start overlaps the palm or the open fingers."""
    from gripdesign.validation.simulate import segment_distance

    for d, r, s in zip(designs, radii, starts):
        th = open_angles(d, open_angle)
        segs = []
        for sgn, th1, l1, l2 in ((-1.0, th[0], d.l1, d.l2), (1.0, th[2], d.l1 if d.l1_right is None else d.l1_right, d.l2 if d.l2_right is None else d.l2_right)):
            j1 = np.array([sgn * d.base / 2, 0.0])
            u = np.array([sgn * math.cos(th1), math.sin(th1)])
            segs += [(j1, j1 + l1 * u), (j1 + l1 * u, j1 + (l1 + l2) * u)]
        clear = min(segment_distance(s, a, b) for a, b in segs) >= r + d.thickness
        if not (np.all(np.isfinite(s)) and s[1] >= r and clear):
            raise ValueError(f"invalid start: the disc at ({s[0]:g}, {s[1]:g}) must clear the palm (y0 >= O_r) and the open fingers (distance >= O_r + t)")


def tension_ramp(time: np.ndarray, rise_time: float) -> np.ndarray:
    """T(t) / T = min(1, t / rise_time) (1 for a step, rise_time = 0)."""
    if rise_time <= 0:
        return np.ones_like(time)
    return np.minimum(1.0, np.asarray(time) / rise_time)


class _Layout(NamedTuple):
    """Where each coordinate of a case lies in qpos and qvel (the same in every case's model)."""

    q_disc: list
    q_theta: list
    d_disc: list
    d_moving: list  # every dof but the disc's free rotation


def _layout(model) -> _Layout:
    import mujoco

    from gripdesign.validation.mjcf import JOINT_NAMES

    jid = lambda n: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n)  # noqa: E731
    q_disc = [int(model.jnt_qposadr[jid(n)]) for n in ("disc_x", "disc_y")]
    d_disc = [int(model.jnt_dofadr[jid(n)]) for n in ("disc_x", "disc_y")]
    rot = int(model.jnt_dofadr[jid("disc_rot")])
    return _Layout(q_disc, [int(model.jnt_qposadr[jid(n)]) for n in JOINT_NAMES], d_disc, [i for i in range(model.nv) if i != rot])


def _reach(designs, radii) -> np.ndarray:
    """Distance from the palm's centre beyond which the disc is out of every finger's reach."""
    out = []
    for d, r in zip(designs, radii):
        l1 = max(d.l1, d.l1 if d.l1_right is None else d.l1_right)
        l2 = max(d.l2, d.l2 if d.l2_right is None else d.l2_right)
        out.append(d.base / 2 + l1 + l2 + r + d.thickness)
    return np.array(out)


def _chunk(loop: _Loop, idx, traj, lay: _Layout, reach, rise, limits: RestCriteria) -> _Loop:
    """Fold one chunk's trajectory of the running cases ``idx`` (``rise``: every case's rise time) into the loop state."""
    speed = np.linalg.norm(traj.qvel[:, :, lay.d_disc], axis=2)
    moving = np.max(np.abs(traj.qvel[:, :, lay.d_moving]), axis=2) >= limits.rest_speed
    ends = traj.time[:, -1]
    last_step = moving.shape[1] - 1 - np.argmax(moving[:, ::-1], axis=1)
    last = np.where(moving.any(axis=1), traj.time[np.arange(len(idx)), last_step], loop.last_moving[idx])
    q = traj.qpos[:, -1]
    lost = (np.linalg.norm(q[:, lay.q_disc], axis=1) > reach[idx]) | ~np.all(np.isfinite(q), axis=1)
    wrapped = np.max(np.abs(q[:, lay.q_theta]), axis=1) > limits.wrap_angle
    phase = loop.phase[idx]
    rest = ~moving.any(axis=1) & (ends >= rise[idx]) & (phase != 1)
    first = rest & (phase == 0) & (limits.nudge > 0)
    new = {k: getattr(loop, k).copy() for k in _Loop._fields}
    code = np.where(rest & ~first, int(ClosingOutcome.HELD), -1)
    new["status"][idx] = np.where(lost, int(ClosingOutcome.EJECTED), np.where(wrapped, int(ClosingOutcome.WRAPPED), code))
    new["phase"][idx] = np.where(first, 1, np.where((phase == 1) & (ends >= loop.nudge_end[idx]), 2, phase))
    new["nudge_end"][idx] = np.where(first, ends + limits.nudge_time, loop.nudge_end[idx])
    new["first_rest"][idx] = np.where(first | (rest & (phase == 0)), last, loop.first_rest[idx])
    new["first_position"][idx] = np.where((first | (rest & (phase == 0)))[:, None], q[:, lay.q_disc], loop.first_position[idx])
    new["time"][idx], new["qpos"][idx], new["qvel"][idx], new["last_moving"][idx] = ends, q, traj.qvel[:, -1], last
    new["peak_speed"][idx] = np.maximum(loop.peak_speed[idx], np.max(speed, axis=1))
    return _Loop(**new)


def _pushes(loop: _Loop, idx, times, lay: _Layout, nv: int, limits: RestCriteria):
    """(n_running, nstep, nv) the generalized forces of the chunk: the nudge on nudged cases' disc."""
    qfrc = np.zeros((len(idx), len(times), nv))
    on = (loop.phase[idx] == 1)[:, None] & (times[None, :] < loop.nudge_end[idx][:, None])
    qfrc[:, :, lay.d_disc[0]] = np.where(on, limits.nudge, 0.0)
    return qfrc


def run_closings(models, qpos0, dyn, limits: RestCriteria, engine, reach, rise_times=None) -> _Loop:
    """Step every case from rest at ``qpos0`` (n, nq) until it rests, loses its disc or reaches ``t_max``;
    ``rise_times`` (n,): each case's tension ramp (default ``dyn.rise_time`` for every case)."""
    n, nv = len(models), models[0].nv
    rise = np.full(n, float(dyn.rise_time)) if rise_times is None else np.asarray(rise_times, float)
    shared = bool(np.all(rise == rise[0]))
    lay = _layout(models[0])
    z = np.zeros(n)
    loop = _Loop(z, np.array(qpos0, float), np.zeros((n, nv)), np.full(n, -1), z, z, np.zeros(n, int), z, np.full(n, np.nan), np.zeros((n, 2)))
    dt = float(dyn.timestep)
    while True:
        idx = np.flatnonzero(loop.status < 0)
        if idx.size == 0 or loop.time[idx[0]] >= limits.t_max - 0.5 * dt:
            break
        t0 = loop.time[idx[0]]
        nstep = int(min(limits.chunk_steps, max(1, math.ceil((limits.t_max - t0) / dt - 1e-9))))
        times = t0 + dt * np.arange(nstep)
        control = tension_ramp(times, rise[0])[:, None] if shared else np.stack([tension_ramp(times, r)[:, None] for r in rise[idx]])
        qfrc = _pushes(loop, idx, times, lay, nv, limits) if np.any(loop.phase[idx] == 1) else None
        traj = engine.run(models, idx, loop.time[idx], loop.qpos[idx], loop.qvel[idx], control, qfrc)
        loop = _chunk(loop, idx, traj, lay, reach, rise, limits)
    status = np.where(loop.status < 0, int(ClosingOutcome.NOT_AT_REST), loop.status)
    return loop._replace(status=status)


def classify_ends(designs, radii, xmls, loop: _Loop, lay: _Layout):
    """(contact modes, the validation's grasp names) of the end states, from their contacts at full tension."""
    from gripdesign.validation.mjcf import SimSettings
    from gripdesign.validation.simulate import Hand, classify

    modes, grasps = [], []
    for i, (d, r) in enumerate(zip(designs, radii)):
        hand = Hand(d, r, SimSettings(), xml=xmls[i])
        hand.set_pose(loop.qpos[i, lay.q_disc], loop.qpos[i, lay.q_theta])
        ct = hand.contacts()
        grasp, detail = classify(ct)
        modes.append("" if grasp == "failed" else detail)
        grasps.append(grasp)
    return np.array(modes, dtype=object), np.array(grasps, dtype=object)


def complete_closings(designs, radii, starts, dyn):
    """The complete model's closings (``closing="free"``, the disc-to-joint damping ratio of ``dyn``) from ``starts``."""
    from gripdesign.design import Design
    from gripdesign.models.complete.analysis import analyze_complete
    from gripdesign.models.complete.options import CompleteOptions

    keys = [k for k in Design._fields if getattr(designs[0], k) is not None]
    batch = Design(**{k: np.array([float(getattr(d, k)) for d in designs]) for k in keys})
    ratio = dyn.object_damping / dyn.joint_damping if dyn.joint_damping > 0 and dyn.object_damping > 0 else CompleteOptions().object_damping
    return analyze_complete(batch, np.asarray(radii, float), start=np.asarray(starts, float), options=CompleteOptions(closing="free", object_damping=float(ratio)))


def compare_complete(designs, radii, starts, dyn, positions, thetas, modes, held, complete=None):
    """(the complete model's outcome names, whether each end state is its grasp) from the same starts
    (``complete``: those closings, already computed by :func:`complete_closings`)."""
    from gripdesign.codes import COMPLETE_OUTCOMES, Outcome, contact_mode
    from gripdesign.validation.compare import Tolerances

    a = complete_closings(designs, radii, starts, dyn) if complete is None else complete
    tol = Tolerances()
    names, match = [], []
    for i in range(len(designs)):
        o = int(np.asarray(a.outcome)[i])
        c_held = o != Outcome.FAILED
        names.append(COMPLETE_OUTCOMES[o])
        if not (c_held and held[i]):
            match.append(bool(c_held == held[i]))
            continue
        dp = float(np.linalg.norm(np.asarray(a.position)[i] - positions[i]))
        dth = float(np.max(np.abs(np.asarray(a.theta)[i] - thetas[i])))
        same_mode = contact_mode(np.asarray(a.active)[i], np.asarray(a.ends)[i]) == modes[i]
        match.append(bool(same_mode and dp <= tol.position and dth <= tol.angle))
    return np.array(names, dtype=object), np.array(match)


def check_inputs(dynamics, open_angle, limits):
    check_dynamics(dynamics)
    if isinstance(open_angle, bool) or not isinstance(open_angle, (int, float)) or not (math.isfinite(open_angle) and 0 <= open_angle < math.pi / 2):
        raise ValueError(f"invalid open_angle: must be a number in [0, pi/2) rad (got {open_angle!r})")
    if not (math.isfinite(limits.t_max) and limits.t_max > 0 and limits.chunk_steps >= 1 and limits.rest_speed > 0):
        raise ValueError(f"invalid limits: t_max and rest_speed must be finite numbers > 0, chunk_steps >= 1 (got {limits!r})")


class Ends(NamedTuple):
    """The end states of a batch of closings (flat, one row per case), before the complete model's comparison."""

    status: np.ndarray
    position: np.ndarray
    theta: np.ndarray
    contact_mode: np.ndarray
    grasp: np.ndarray
    rest_time: np.ndarray
    peak_speed: np.ndarray


def prepare_cases(design, radius, start, open_angle):
    """(scalar Designs, radii (n,), broadcast shape, starts (n, 2)) of the arguments, validated."""
    from gripdesign.design import validate as validate_design

    designs, radii, shape = flat_cases(design, radius)
    for d, r in zip(designs, radii):
        validate_design(d, r)
    if start is None:
        return designs, radii, shape, default_starts(designs, radii, open_angle)
    starts = np.broadcast_to(np.asarray(start, float), shape + (2,)).reshape(-1, 2)
    check_starts(designs, radii, starts, open_angle)
    return designs, radii, shape, starts


def check_factors(factor, shape: tuple) -> np.ndarray:
    """The flat damping factors of the cases (broadcast ``shape``) from a number or an array broadcast to it; ``ValueError`` unless finite and > 0."""
    try:
        f = np.broadcast_to(np.asarray(factor, float), shape).ravel()
    except (TypeError, ValueError):
        raise ValueError(f"invalid damping_factor: must be finite numbers > 0, one or one per case (got {factor!r})") from None
    if not np.all(np.isfinite(f) & (f > 0)):
        raise ValueError(f"invalid damping_factor: must be finite numbers > 0 (got {factor!r})")
    return f


def close_cases(designs, radii, starts, dynamics, factors, open_angle, limits, engine, threads, rise_times=None) -> Ends:
    """Step the closings of the flat cases (each with ``dynamics.scaled_damping(factors[i])``, and the tension ramp of
    ``rise_times[i]``, default ``dynamics.rise_time``) and classify their ends."""
    from gripdesign.validation.mjcf import load_model, to_mjcf

    xmls = [to_mjcf(d, r, dynamics=dynamics if f == 1 else dynamics.scaled_damping(float(f))) for d, r, f in zip(designs, radii, factors)]
    eng = get_engine(engine, threads)
    models = [load_model(x) for x in xmls]
    lay = _layout(models[0])
    qpos0 = np.zeros((len(models), models[0].nq))
    for i, d in enumerate(designs):
        qpos0[i, lay.q_disc] = starts[i]
        qpos0[i, lay.q_theta] = open_angles(d, open_angle)
    try:
        loop = run_closings(models, qpos0, dynamics, limits, eng, _reach(designs, radii), rise_times)
    finally:
        eng.close()
    modes, grasps = classify_ends(designs, radii, xmls, loop, lay)
    status = np.where((loop.status == ClosingOutcome.HELD) & (grasps == "failed"), int(ClosingOutcome.EJECTED), loop.status)
    positions, thetas = loop.qpos[:, lay.q_disc], loop.qpos[:, lay.q_theta]
    # the first rest's time where the nudge changed nothing, else the final one
    back = np.linalg.norm(positions - loop.first_position, axis=1) <= 1e-3
    rest_time = np.where(status == ClosingOutcome.HELD, np.where(back & np.isfinite(loop.first_rest), loop.first_rest, loop.last_moving), np.nan)
    return Ends(status, positions, thetas, modes, grasps, rest_time, loop.peak_speed)


def simulate_closing(design, radius, *, start=None, dynamics=QUASI_STATIC, open_angle: float = 0.05, limits: RestCriteria = RestCriteria(),
                     engine=DEFAULT_ENGINE, threads: int | None = None, compare: bool = True, damping_factor=1.0) -> DynamicClosing:
    """Close the hand of ``design`` on a disc of ``radius`` in MuJoCo, with masses, damping and a tension ramp.

    ``design`` fields and ``radius`` broadcast (one model per case); ``start`` (..., 2): the
    disc's start (x0, y0) in r1, broadcast against them (default: the complete model's start,
    clear of the open fingers); ``dynamics``: a :class:`gripdesign.Dynamics` in model units
    (default :data:`~gripdesign.dynamics.params.QUASI_STATIC`, the validation's heavily damped
    hand); ``damping_factor`` (broadcast like ``radius``, finite, > 0): each case closes with
    ``dynamics.scaled_damping(factor)``; ``open_angle``: theta1 of a finger without a stop at the start (rad); ``limits``: when
    a closing stops (:class:`RestCriteria`); ``engine``: "rollout" (``mujoco.rollout``, the C
    engine on ``threads`` threads, default) or "mjx"; ``compare``: also run the complete model's
    closing from the same starts (``matches_complete``). Returns a :class:`DynamicClosing`.
    ``ValueError`` (before any simulation) for a bad dynamics, open angle, design or start.
    """
    check_inputs(dynamics, open_angle, limits)
    designs, radii, shape, starts = prepare_cases(design, radius, start, open_angle)
    factors = check_factors(damping_factor, shape)
    e = close_cases(designs, radii, starts, dynamics, factors, open_angle, limits, engine, threads)
    if compare:
        complete, match = compare_complete(designs, radii, starts, dynamics, e.position, e.theta, e.contact_mode, e.status == ClosingOutcome.HELD)
    else:
        complete, match = np.full(len(designs), None, dtype=object), np.zeros(len(designs), bool)
    return DynamicClosing(
        outcome=e.status.reshape(shape), position=e.position.reshape(shape + (2,)), theta=e.theta.reshape(shape + (4,)),
        contact_mode=e.contact_mode.reshape(shape), grasp=e.grasp.reshape(shape), rest_time=e.rest_time.reshape(shape),
        peak_speed=e.peak_speed.reshape(shape), start=starts.reshape(shape + (2,)), complete_outcome=complete.reshape(shape),
        matches_complete=match.reshape(shape),
    )
