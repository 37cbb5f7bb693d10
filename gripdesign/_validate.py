"""Physics validation in MuJoCo: ``gripdesign validate`` (issue 6).

The hand of MODEL.md is rebuilt as a planar multibody model and the grasp is
*simulated*: the fingers start open, the disc lies above the palm between them,
the constant tendon torques close the fingers until everything is at rest. The
rest state is classified and compared with :func:`gripdesign.analyze`.

MuJoCo model (non-dimensional units: r1 = 1, T = 1, lengths as in MODEL.md):

* the plane of the hand is MuJoCo's x-y plane; the palm is a plane geom at y = 0
  with normal +y; gravity is off;
* each finger is two bodies on hinge joints about z. The left finger's axes point
  along -z and the right finger's along +z, so that every joint angle is the
  MODEL.md angle (theta1 from the outward horizontal, positive = closing) and the
  tendon torques are simply +1 (proximal) and +rho (distal), applied as constant
  generalized forces; joint springs k_a, k_b are joint stiffnesses about 0;
* links are capsules of radius t around the link axes (proximal J1->J2, distal
  J2->tip); the disc is a sphere of radius O_r centred in the plane (its section
  is the disc; sphere-capsule and sphere-plane contacts are exact) on two slide
  joints x, y;
* contacts are frictionless (condim 1) and stiff (small time constant, impedance
  close to 1); only disc-link and disc-palm contacts exist (the model lets the
  two fingers pass through each other, and the links never touch the palm);
* stops are joint ranges of the proximal joints (theta1 >= theta_lim_L);
* all motion is heavily damped (joint and slide damping, light bodies, implicit
  integration): the closing is quasi-static, a descent of the potential V.

The closing (default ``closing="conform"``): the disc is held where it starts (a
weld) while the fingers close onto it; then it is let go and everything settles.
At rest the disc is nudged sideways once and settles again. The rest state is
classified from its contacts (which links touch, on which part of the capsule,
palm, stops), and an immobilized one is pushed in +x, -x, +y with 0.5 and 1.5
times the model's holding force. Each model grasp is also simulated *from the
model's own configuration*, to tell a model error (it is not a rest state) from a
closing that ends elsewhere. docs/validation.md has the measured agreement.

``mujoco`` is imported lazily so that ``import gripdesign`` never needs it.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass

import numpy as np

MISSING_MUJOCO = "gripdesign validate needs the optional extra: pip install 'gripdesign[validate]'"

#: Simulated outcomes: the model's five plus the two that the four-contact model cannot produce.
SIM_OUTCOMES = ("four_point", "five_point", "on_stop", "immobilized", "failed", "other_grasp", "not_at_rest")

#: Kinds of disagreement (see docs/validation.md).
DISAGREEMENTS = (
    "other_equilibrium",  # the closing ends in another stable equilibrium of the model than the selected one
    "outside_model",  # held with a contact set the four-contact model excludes (lift-off, capsule end, ...)
    "model_grasp_not_reached",  # the model's grasp is a rest state of the simulation but the closing misses it
    "model_grasp_not_at_rest",  # started at the model's grasp, the simulation leaves it: a model error
    "tolerance",  # same outcome and equilibrium, errors above tolerance (soft contact, slow settling)
    "holding_force",  # immobilized in both, but pushes do not confirm the model's holding forces
    "not_at_rest",  # the simulation did not come to rest within its time limit
    "contact_mode",  # both hold the disc with other contact sets than the study's, but not the same one
    "other",
)

_LINKS = ("link1", "link2", "link3", "link4")


@dataclass(frozen=True)
class SimSettings:
    """Numerical settings of the simulation (non-dimensional: r1 = 1, T = 1)."""

    timestep: float = 0.002
    link_mass: float = 1e-3
    disc_mass: float = 1e-3
    joint_damping: float = 1.0  # torque per rad/s
    disc_damping: float = 0.05  # force per unit speed
    solref: tuple = (0.008, 1.0)  # contact / limit time constant and damping ratio
    solimp: tuple = (0.99, 0.999, 0.001, 0.5, 2.0)
    t_max: float = 400.0  # simulated time limit of the closing
    chunk: float = 2.0  # rest is checked once per chunk
    rest_tol: float = 2e-5  # max |change of any coordinate| over a chunk that counts as rest
    wrap_angle: float = 2 * math.pi  # a joint beyond this has wrapped around: the disc is lost
    push_time: float = 20.0
    push_moves: float = 2e-3  # displacement under a push that counts as "the disc moves"
    push_below: float = 0.5  # pushes, as fractions of the model's holding force
    push_above: float = 1.5
    push_small: float = 0.01  # push where the model has no holding force
    closing: str = "conform"  # "conform": the disc is held while the fingers close onto it, then let go; "free": free from the start
    gap: float = 0.05  # clearance of the disc from the open fingers at the start
    nudge: float = 0.005  # sideways pulse (force) applied once at rest, to leave unstable rest states
    nudge_time: float = 2.0


# ----------------------------------------------------------------------------- model


def _design_values(design, radius):
    """Plain floats of one design (None for a missing stop)."""
    vals = {}
    for k in ("base", "rho", "l1", "l2", "thickness", "k_a", "k_b"):
        vals[k] = float(np.asarray(getattr(design, k)))
    for k in ("stop_left", "stop_right"):
        v = getattr(design, k)
        v = None if v is None else float(np.asarray(v))
        vals[k] = None if v is None or not math.isfinite(v) else v
    vals["radius"] = float(radius)
    if vals["thickness"] <= 0:
        raise ValueError(f"invalid thickness: must be > 0 for the MuJoCo model (got {vals['thickness']!r})")
    return vals


def model_xml(design, radius, settings: SimSettings = SimSettings()) -> str:
    """MJCF of the hand and disc of MODEL.md for one design and object radius."""
    v = _design_values(design, radius)
    s = settings
    half, l1, l2, t = v["base"] / 2, v["l1"], v["l2"], v["thickness"]
    solref = " ".join(f"{x:g}" for x in s.solref)
    solimp = " ".join(f"{x:g}" for x in s.solimp)

    def limit(stop):
        if stop is None:
            return ""
        return f' limited="true" range="{stop:.12g} {4 * math.pi:.12g}" solreflimit="{solref}" solimplimit="{solimp}"'

    def finger(side, sign, stop, kp, kd):
        # sign = -1: left finger (links along -x at theta = 0, hinge axis -z); +1: right finger
        return f"""
    <body name="{side}_proximal" pos="{sign * half:.12g} 0 0">
      <joint name="{side}_proximal" type="hinge" axis="0 0 {sign}" stiffness="{v['k_a']:.12g}"{limit(stop)}/>
      <geom name="link{kp}" type="capsule" fromto="0 0 0 {sign * l1:.12g} 0 0" size="{t:.12g}" mass="{s.link_mass:g}"/>
      <body name="{side}_distal" pos="{sign * l1:.12g} 0 0">
        <joint name="{side}_distal" type="hinge" axis="0 0 {sign}" stiffness="{v['k_b']:.12g}"/>
        <geom name="link{kd}" type="capsule" fromto="0 0 0 {sign * l2:.12g} 0 0" size="{t:.12g}" mass="{s.link_mass:g}"/>
      </body>
    </body>"""

    return f"""<mujoco model="gripdesign hand">
  <compiler angle="radian"/>
  <option timestep="{s.timestep:g}" gravity="0 0 0" integrator="implicitfast" cone="pyramidal"
          iterations="200" tolerance="1e-12"/>
  <default>
    <geom condim="1" friction="0 0 0" solref="{solref}" solimp="{solimp}" contype="2" conaffinity="0"/>
    <joint damping="{s.joint_damping:g}"/>
  </default>
  <worldbody>
    <geom name="palm" type="plane" pos="0 0 0" zaxis="0 1 0" size="0 0 1" contype="0" conaffinity="1"/>
    <body name="disc">
      <joint name="disc_x" type="slide" axis="1 0 0" damping="{s.disc_damping:g}"/>
      <joint name="disc_y" type="slide" axis="0 1 0" damping="{s.disc_damping:g}"/>
      <geom name="disc" type="sphere" size="{v['radius']:.12g}" mass="{s.disc_mass:g}" contype="1" conaffinity="2"/>
    </body>{finger("left", -1, v["stop_left"], 1, 2)}{finger("right", 1, v["stop_right"], 3, 4)}
  </worldbody>
  <equality>
    <weld name="hold" body1="disc" solref="{solref}" solimp="{solimp}"/>
  </equality>
</mujoco>
"""


class _Hand:
    """A compiled model with the index bookkeeping of the validation."""

    def __init__(self, design, radius, settings: SimSettings):
        import mujoco

        self.mj = mujoco
        self.v = _design_values(design, radius)
        self.s = settings
        self.model = mujoco.MjModel.from_xml_string(model_xml(design, radius, settings))
        self.data = mujoco.MjData(self.model)
        m = self.model
        jid = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)  # noqa: E731
        gid = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n)  # noqa: E731
        # qpos layout: disc_x, disc_y, th1, th2, th3, th4 (every joint is 1-dof)
        self.q_disc = [m.jnt_qposadr[jid("disc_x")], m.jnt_qposadr[jid("disc_y")]]
        names = ("left_proximal", "left_distal", "right_proximal", "right_distal")
        self.j_theta = [jid(n) for n in names]
        self.q_theta = [m.jnt_qposadr[j] for j in self.j_theta]
        self.d_theta = [m.jnt_dofadr[j] for j in self.j_theta]
        self.d_disc = [m.jnt_dofadr[jid("disc_x")], m.jnt_dofadr[jid("disc_y")]]
        self.g_disc, self.g_palm = gid("disc"), gid("palm")
        self.g_links = [gid(n) for n in _LINKS]
        self.torque = np.array([1.0, self.v["rho"], 1.0, self.v["rho"]])
        self.eq_hold = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_EQUALITY, "hold")

    def hold_disc(self, on: bool):
        """Weld the disc where it is (on) or let it go (off)."""
        self.data.eq_active[self.eq_hold] = bool(on)

    # -- state
    def set_pose(self, position, theta):
        d = self.data
        self.mj.mj_resetData(self.model, d)
        d.eq_active[self.eq_hold] = False
        d.qpos[self.q_disc] = position
        d.qpos[self.q_theta] = theta
        d.qfrc_applied[:] = 0.0
        d.qfrc_applied[self.d_theta] = self.torque
        self.mj.mj_forward(self.model, d)

    def position(self):
        return np.array(self.data.qpos[self.q_disc])

    def theta(self):
        return np.array(self.data.qpos[self.q_theta])

    def coords(self):
        return np.concatenate([self.position(), self.theta()])

    def run(self, duration):
        n = max(1, int(round(duration / self.model.opt.timestep)))
        self.mj.mj_step(self.model, self.data, nstep=n)

    # -- contacts
    def contacts(self):
        """Active contacts and stops at the current state.

        Returns dict with ``links`` (4 bools: disc touches link i), ``ends`` (per link None,
        or where the contact lies on a rounded capsule end, outside 0 < c < l: "tip",
        "knuckle" (the distal joint) or "base" (the proximal joint)), ``palm``,
        ``stops`` (2 bools: the proximal joint rests on its stop with a positive torque),
        ``forces`` (normal forces of the four link contacts), ``palm_force`` and ``stop_torques``.
        """
        m, d, mj = self.model, self.data, self.mj
        links = [False] * 4
        ends = [None] * 4
        forces = [0.0] * 4
        palm, palm_force = False, 0.0
        f6 = np.zeros(6)
        lengths = (self.v["l1"], self.v["l2"], self.v["l1"], self.v["l2"])
        for i in range(d.ncon):
            c = d.contact[i]
            pair = {int(c.geom1), int(c.geom2)}
            if self.g_disc not in pair:
                continue
            mj.mj_contactForce(m, d, i, f6)
            fn = float(f6[0])
            other = (pair - {self.g_disc}).pop()
            if other == self.g_palm:
                palm, palm_force = palm or fn > 0, palm_force + fn
                continue
            if other not in self.g_links:
                continue
            k = self.g_links.index(other)
            if fn <= 0:
                continue
            links[k] = True
            forces[k] += fn
            # contact point along the link axis: c = (point - joint) . u
            gx = d.geom_xpos[other]
            axis = d.geom_xmat[other].reshape(3, 3)[:, 2]  # capsule axis (fromto: z of the geom frame)
            body = m.geom_bodyid[other]
            joint_pos = d.xpos[body]  # body origin = the link's joint
            ca = float((np.asarray(c.pos) - joint_pos) @ axis)
            if (np.asarray(gx) - joint_pos) @ axis < 0:
                ca = -ca
            if not 0.0 < ca < lengths[k]:
                # which rounded end: the fingertip, the knuckle (distal joint) or the palm joint
                distal = k in (1, 3)
                ends[k] = ("tip" if distal else "knuckle") if ca >= lengths[k] else ("knuckle" if distal else "base")
        stops = [False, False]
        torques = [0.0, 0.0]
        for r in range(d.nefc):
            if d.efc_type[r] == mj.mjtConstraint.mjCNSTR_LIMIT_JOINT and d.efc_force[r] > 0:
                j = int(d.efc_id[r])
                for side, jt in enumerate((self.j_theta[0], self.j_theta[2])):
                    if j == jt:
                        stops[side] = True
                        torques[side] += float(d.efc_force[r])
        return dict(links=links, ends=ends, palm=palm, stops=stops, forces=forces, palm_force=palm_force, stop_torques=torques)


# ----------------------------------------------------------------------------- simulation


def _segment_distance(p, a, b):
    e = b - a
    s = np.clip((p - a) @ e / (e @ e), 0.0, 1.0)
    return float(np.linalg.norm(p - (a + s * e)))


def open_pose(design, radius, settings: SimSettings = SimSettings()):
    """Start pose: fingers open (theta1 at its stop or 0, straight distal links), disc at x = 0
    above the palm, as low as it can be without touching the open fingers."""
    v = _design_values(design, radius)
    th = [v["stop_left"] or 0.0, 0.0, v["stop_right"] or 0.0, 0.0]
    half, l1, l2, t, r = v["base"] / 2, v["l1"], v["l2"], v["thickness"], v["radius"]

    def segments():
        out = []
        for sgn, th1 in ((-1.0, th[0]), (1.0, th[2])):
            j1 = np.array([sgn * half, 0.0])
            u = np.array([sgn * math.cos(th1), math.sin(th1)])
            out += [(j1, j1 + l1 * u), (j1 + l1 * u, j1 + (l1 + l2) * u)]
        return out

    segs = segments()
    y = r + settings.gap
    while min(_segment_distance(np.array([0.0, y]), a, b) for a, b in segs) < r + t + settings.gap:
        y += 0.01
    return np.array([0.0, y]), np.array(th)


def _classify(ct):
    """Simulated outcome of a rest state from its contacts (MODEL.md section 5 names)."""
    links, ends = ct["links"], ct["ends"]
    n_links = sum(links)
    if n_links == 0:
        return "failed", "ejected: no finger touches the disc"
    names = [f"link{i + 1}" + (f"({ends[i]})" if ends[i] else "") for i in range(4) if links[i]]
    names += ["palm"] * ct["palm"] + [s for s, on in zip(("stop_left", "stop_right"), ct["stops"]) if on]
    detail = " + ".join(names)
    if n_links < 4 or any(ends):
        return "other_grasp", detail
    n_cons = int(ct["palm"]) + sum(ct["stops"])
    if n_cons >= 2:
        return "immobilized", detail
    if ct["palm"]:
        return "five_point", detail
    if any(ct["stops"]):
        return "on_stop", detail
    return "four_point", detail


def settle(hand: _Hand, settings: SimSettings, t_max=None):
    """Run until at rest (or the disc is lost, or t_max); returns (status, sim time)."""
    t_max = settings.t_max if t_max is None else t_max
    t = 0.0
    prev = hand.coords()
    quiet = 0
    while t < t_max:
        hand.run(settings.chunk)
        t += settings.chunk
        now = hand.coords()
        if not np.all(np.isfinite(now)):
            return "diverged", t
        if np.max(np.abs(now[2:])) > settings.wrap_angle:
            return "wrapped", t
        step = np.max(np.abs(now - prev))
        prev = now
        if step < settings.rest_tol:
            quiet += 1
            if quiet >= 2:
                return "rest", t
        else:
            quiet = 0
    return "timeout", t


def _push(hand: _Hand, settings: SimSettings, force):
    """(displacement of the disc, its contact set) under a constant external force (then the state is restored)."""
    d = hand.data
    saved = (d.time, np.array(d.qpos), np.array(d.qvel), np.array(d.qacc_warmstart))
    p0 = hand.position()
    d.qfrc_applied[hand.d_disc] = force
    hand.run(settings.push_time)
    moved = float(np.linalg.norm(hand.position() - p0))
    contacts = _classify(hand.contacts())[1]
    d.time, d.qpos[:], d.qvel[:], d.qacc_warmstart[:] = saved[0], saved[1], saved[2], saved[3]
    d.qfrc_applied[hand.d_disc] = 0.0
    hand.mj.mj_forward(hand.model, d)
    return moved, contacts


def push_test(hand: _Hand, settings: SimSettings, holding=None) -> dict:
    """Push the resting disc with constant forces in +x, -x, +y and record whether it moves.

    Where the model's holding force H of a direction is known (``holding``), push with
    ``push_below`` * H (an immobilized disc must stay) and ``push_above`` * H (it must move);
    elsewhere with one small force ``push_small``.

    Each push records ``moves`` (the disc moves more than ``push_moves``), ``contacts`` (the
    contact set it ends in) and ``gives_way``: it moves *or* its contact set changes. H is the
    load at which the first contact force or stop torque reaches zero (MODEL.md section 6), so a
    grasp gives way there even where another contact set then holds the disc nearly in place (a
    finger leaves its stop, the disc stays within 1e-4 r1): ``gives_way`` is what the agreement uses.
    """
    out = {}
    before = _classify(hand.contacts())[1]
    for k, (name, dvec) in enumerate((("+x", (1.0, 0.0)), ("-x", (-1.0, 0.0)), ("+y", (0.0, 1.0)))):
        h = None if holding is None else holding[k]
        known = h is not None and math.isfinite(h) and h > 0
        tests = {}
        for label, mag in (("below", settings.push_below * h), ("above", settings.push_above * h)) if known else (("below", settings.push_small),):
            moved, contacts = _push(hand, settings, mag * np.asarray(dvec))
            moves = bool(moved > settings.push_moves)
            tests[label] = dict(force=float(mag), displacement=moved, moves=moves, contacts=contacts, gives_way=moves or contacts != before)
        out[name] = dict(holding_force=h if known else None, below=tests["below"], above=tests.get("above"))
    return out


def _set_weld_here(hand: _Hand):
    """Make the weld hold the disc at its current position (relative pose disc -> world)."""
    m, d = hand.model, hand.data
    e = hand.eq_hold
    # eq_data for a weld: anchor (3), relative position (3), relative quaternion (4), torque scale
    m.eq_data[e, 0:3] = 0.0
    hand.mj.mj_forward(m, d)
    m.eq_data[e, 3:6] = -d.xpos[m.eq_obj1id[e]]  # world frame seen from the disc frame (no rotation)
    m.eq_data[e, 6:10] = (1.0, 0.0, 0.0, 0.0)
    m.eq_data[e, 10] = 1.0


def simulate(design, radius, settings: SimSettings = SimSettings(), start=None, holding=None, t_max=None) -> dict:
    """Simulate one grasp in MuJoCo from ``start`` = (position, theta) (default: :func:`open_pose`).

    From the open pose, ``settings.closing`` says how the fingers close: "conform" holds
    the disc in place (a weld) until the fingers rest on it, then lets it go; "free" lets
    the disc move from the start. Once at rest the disc is nudged sideways once and the
    hand settles again, so that no unstable rest state survives.
    ``holding``: the model's holding forces (+x, -x, +y) that size the pushes of an
    immobilized rest state (see :func:`push_test`); where they are given, any held rest state is
    pushed (a lifted-link grasp is immobilized in the complete model without being a vertex).
    Returns a JSON-ready dict: outcome (one of :data:`SIM_OUTCOMES`), detail, position,
    theta, contact forces, sim time, and for an immobilized (or, with ``holding``, any held) rest state the pushes.
    """
    hand = _Hand(design, radius, settings)
    pos0, th0 = open_pose(design, radius, settings) if start is None else start
    hand.set_pose(np.asarray(pos0, float), np.asarray(th0, float))
    t = 0.0
    missed = False
    if start is None and settings.closing == "conform":
        # the disc stays where it is while the fingers close onto it; then it is let go
        _set_weld_here(hand)
        hand.hold_disc(True)
        status, t = settle(hand, settings, t_max)
        hand.hold_disc(False)
        missed = status == "wrapped"  # a finger slid off the held disc and wrapped around
    if not missed:
        status, t2 = settle(hand, settings, t_max)
        t += t2
        if status == "rest" and settings.nudge > 0:
            # a symmetric start can come to rest on an equilibrium that is unstable in x: nudge
            # the disc sideways, let go, and settle again (a stable rest state comes back)
            hand.data.qfrc_applied[hand.d_disc] = (settings.nudge, 0.0)
            hand.run(settings.nudge_time)
            hand.data.qfrc_applied[hand.d_disc] = 0.0
            status, t2 = settle(hand, settings, t_max)
            t += settings.nudge_time + t2
    ct = hand.contacts()
    if status == "rest":
        outcome, detail = _classify(ct)
    elif status == "timeout":
        outcome, detail = _classify(ct)
        if outcome != "failed":
            outcome, detail = "not_at_rest", f"still moving after t = {t:g} ({detail})"
        else:
            detail = "ejected: the disc is free, the fingers keep closing"
    else:
        outcome = "failed"
        if missed:
            detail = "a finger slips off the disc while closing onto it and wraps around"
        elif status == "wrapped":
            detail = "ejected: the disc is squeezed out or a finger slips off it and wraps around"
        else:
            detail = "simulation diverged"
    res = dict(
        outcome=outcome,
        detail=detail,
        position=hand.position().tolist(),
        theta=hand.theta().tolist(),
        contact_forces=[float(f) for f in ct["forces"]],
        palm_force=float(ct["palm_force"]),
        stop_torques=[float(x) for x in ct["stop_torques"]],
        sim_time=t,
        start=dict(position=np.asarray(pos0, float).tolist(), theta=np.asarray(th0, float).tolist()),
        pushes=None,
    )
    # a four-contact vertex is pushed always; another rest state where the model gives holding
    # forces (the complete model's immobilized grasps with a lifted link or a fingertip contact)
    # is pushed with them, so those forces are checked by the simulation too
    if outcome == "immobilized" or (holding is not None and status == "rest" and outcome != "failed"):
        res["pushes"] = push_test(hand, settings, holding)
    return res


# ----------------------------------------------------------------------------- comparison


@dataclass(frozen=True)
class Tolerances:
    """Agreement thresholds: object position (units of r1) and joint angles (rad, max over the four)."""

    position: float = 0.02
    angle: float = 0.01


#: The study's sampling ranges (MODEL.md section 1) and grid steps.
RADIUS_RANGE = (4.0, 12.0, 0.2)
BASE_RANGE = (2.0, 14.0, 1.0)
RHO_RANGE = (0.5, 2.0, 0.1)
STOPS = (0.40, 0.35)


def _grid_sample(rng, lo, hi, step, n):
    k = int(round((hi - lo) / step))
    return np.round(lo + step * rng.integers(0, k + 1, size=n), 10)


def sample_cases(n: int, seed: int = 0) -> list[dict]:
    """``n`` designs on the study's grids (O_r 4..12 step 0.2, b_r 2..14 step 1, rho 0.5..2 step 0.1),
    half of them (a random half) with stops 0.40/0.35; reproducible with ``numpy.random.default_rng(seed)``."""
    rng = np.random.default_rng(seed)
    radius = _grid_sample(rng, *RADIUS_RANGE, n)
    base = _grid_sample(rng, *BASE_RANGE, n)
    rho = _grid_sample(rng, *RHO_RANGE, n)
    stopped = rng.permutation(n) < n // 2
    cases = []
    for i in range(n):
        sl, sr = STOPS if stopped[i] else (None, None)
        cases.append(dict(radius=float(radius[i]), base=float(base[i]), rho=float(rho[i]), stop_left=sl, stop_right=sr))
    return cases


def _design_of(case):
    from ._design import Design

    keys = ("base", "rho", "l1", "l2", "thickness", "k_a", "k_b", "stop_left", "stop_right")
    return Design(**{k: case[k] for k in keys if k in case})


def model_results(cases: list[dict], model="study") -> list[dict]:
    """The grasp of every case by ``model`` (a :class:`gripdesign.GraspModel` or its name; one
    batched call), as the plain dicts of its ``case_records``: for ``"complete"`` the closing from
    the same open pose as the simulation, with its ``contact_mode``."""
    from ._model import get_model

    return get_model(model).case_records(*_case_design(cases))


def _case_design(cases):
    from ._design import NO_STOP, Design

    def col(key, default=None, stop=False):
        vals = [c.get(key, default) for c in cases]
        if stop:
            vals = [NO_STOP if v is None else v for v in vals]
        return np.asarray(vals, dtype=float)

    fields = dict(base=col("base"), rho=col("rho"), stop_left=col("stop_left", stop=True), stop_right=col("stop_right", stop=True))
    for k, dflt in (("l1", 12.0), ("l2", 12.0), ("thickness", 0.5), ("k_a", 0.0), ("k_b", 0.0)):
        fields[k] = col(k, dflt)
    return Design(**fields), col("radius")


def _errors(model_pos, model_th, sim):
    dp = float(np.linalg.norm(np.asarray(sim["position"]) - np.asarray(model_pos)))
    dth = float(np.max(np.abs(np.asarray(sim["theta"]) - np.asarray(model_th))))
    return dp, dth


def compare_case(case: dict, model: dict, settings: SimSettings = SimSettings(), tol: Tolerances = Tolerances()) -> dict:
    """Simulate one case from the open pose, and from the model's grasp, and compare with the model."""
    design = _design_of(case)
    radius = case["radius"]
    sim = simulate(design, radius, settings, holding=model["holding_force"])
    rec = dict(
        inputs=dict(case),
        model_outcome=model["outcome"],
        simulated_outcome=sim["outcome"],
        model=model,
        simulated=sim,
        position_error=None,
        angle_error=None,
        model_pose=None,
    )
    held = model["outcome"] != "failed"
    if held and sim["outcome"] not in ("failed",):
        rec["position_error"], rec["angle_error"] = _errors(model["position"], model["theta"], sim)
    if held:
        # is the model's grasp a stable rest state of the simulation? start there and see
        mp = simulate(design, radius, settings, start=(model["position"], model["theta"]), holding=model["holding_force"])
        dp, dth = _errors(model["position"], model["theta"], mp)
        holds = mp["outcome"] == model["outcome"] and dp <= tol.position and dth <= tol.angle
        if mp["pushes"] is not None:
            holds = holds and not any(p["below"]["gives_way"] for p in mp["pushes"].values())
        rec["model_pose"] = dict(outcome=mp["outcome"], detail=mp["detail"], position_error=dp, angle_error=dth, holds=bool(holds))
    rec["agree"], rec["disagreement"], rec["explanation"] = _judge(rec, tol)
    return rec


def _judge(rec, tol: Tolerances):
    """(agree, disagreement kind or None, one-line explanation)."""
    model, sim = rec["model"], rec["simulated"]
    mo, so = model["outcome"], sim["outcome"]
    pushes = sim["pushes"] or {}
    held_below = [d for d, p in pushes.items() if p["below"]["gives_way"]]
    kept_above = [d for d, p in pushes.items() if p["above"] is not None and not p["above"]["gives_way"]]
    if mo == so:
        if mo == "failed":
            return True, None, "both: no grasp"
        close = rec["position_error"] <= tol.position and rec["angle_error"] <= tol.angle
        if mo == "other_grasp" and model.get("contact_mode") != sim["detail"]:
            return False, "contact_mode", f"both held by other contact sets: model {model.get('contact_mode')}, simulation {sim['detail']}"
        if close and not held_below and not kept_above:
            return True, None, "same grasp" + (" (pushes confirm the holding forces)" if pushes else "")
        if close:
            return False, "holding_force", (
                f"immobilized, but pushes disagree with the model's holding force: gives way below H in {held_below}, holds above H in {kept_above}"
            )
        return False, "tolerance", f"same outcome, errors |dp| = {rec['position_error']:.3g}, |dtheta| = {rec['angle_error']:.3g}"
    if so == "not_at_rest":
        return False, "not_at_rest", sim["detail"]
    if so == "other_grasp" and "contact_mode" not in model:
        lifted = [f"link{i + 1}" for i, f in enumerate(sim["contact_forces"]) if f <= 0]
        why = []
        if lifted:
            why.append(f"{', '.join(lifted)} lifted off")
        if "(" in sim["detail"]:
            why.append("a contact on a rounded capsule end")
        return False, "outside_model", f"held by {sim['detail']} ({'; '.join(why)}): a contact set the four-contact model does not have"
    # the simulation rests in another of the model's stable equilibria?
    for e in model["stable_equilibria"]:
        if e["selected"] or e["outcome"] != so:
            continue
        dp = float(np.linalg.norm(np.asarray(sim["position"]) - np.asarray(e["position"])))
        if dp <= tol.position:
            return False, "other_equilibrium", f"the closing ends in the model's {e['outcome']} equilibrium ({e['active_set']}), not the lowest-V one"
    mp = rec["model_pose"]
    if mp is not None:
        if mp["holds"]:
            return False, "model_grasp_not_reached", f"the model's {mo} grasp is a rest state of the simulation, but the closing from the open pose ends {so}"
        return False, "model_grasp_not_at_rest", f"started at the model's {mo} grasp, the simulation ends {mp['outcome']} ({mp['detail']})"
    return False, "other", f"model {mo}, simulation {so} ({sim['detail']})"


def run_validation(
    n: int = 50, seed: int = 0, settings: SimSettings = SimSettings(), tol: Tolerances = Tolerances(), cases=None, progress=None, model: str = "study"
) -> dict:
    """Sample ``n`` cases (or take ``cases``), analyse them with ``model`` ("study" or "complete"), simulate them; the JSON report."""
    if cases is None:
        cases = sample_cases(n, seed)
    from ._model import get_model

    model = get_model(model)
    t0 = time.perf_counter()
    results = model_results(cases, model)
    t_model = time.perf_counter() - t0
    records = []
    for i, (case, result) in enumerate(zip(cases, results)):
        records.append(compare_case(case, result, settings, tol))
        if progress is not None:
            progress(i, records[-1])
    n_agree = sum(r["agree"] for r in records)
    kinds = {}
    for r in records:
        if r["disagreement"] is not None:
            kinds[r["disagreement"]] = kinds.get(r["disagreement"], 0) + 1
    held = [r for r in records if r["model_pose"] is not None]
    return dict(
        n=len(records),
        model=model.name,
        seed=seed,
        agreement=n_agree / len(records) if records else float("nan"),
        agreed=n_agree,
        disagreements=kinds,
        model_grasps_at_rest=dict(confirmed=sum(r["model_pose"]["holds"] for r in held), of=len(held)),
        tolerances=asdict(tol),
        settings=asdict(settings),
        object_damping=getattr(getattr(model, "options", None), "object_damping", None),  # the model's closing metric (complete model)
        seconds=dict(model=t_model, total=time.perf_counter() - t0),
        cases=records,
    )


# ----------------------------------------------------------------------------- CLI


def _fmt(x, spec=".3g"):
    return "-" if x is None else format(x, spec)


def format_report(report: dict) -> str:
    """Per-case table and the agreement rate."""
    head = f"{'#':>3} {'O_r':>5} {'b_r':>4} {'rho':>4} {'stops':>9}  {'model':<12} {'simulated':<12} {'|dp|':>8} {'|dth|':>8}  {'ok':<3} kind"
    lines = [head, "-" * len(head)]
    for i, r in enumerate(report["cases"]):
        c = r["inputs"]
        stops = "-" if c.get("stop_left") is None else f"{c['stop_left']:.2f}/{c['stop_right']:.2f}"
        lines.append(
            f"{i:>3} {c['radius']:>5.1f} {c['base']:>4.0f} {c['rho']:>4.1f} {stops:>9}  {r['model_outcome']:<12} {r['simulated_outcome']:<12} "
            f"{_fmt(r['position_error']):>8} {_fmt(r['angle_error']):>8}  {'yes' if r['agree'] else 'NO':<3} {r['disagreement'] or ''}"
        )
    lines.append("")
    for i, r in enumerate(report["cases"]):
        if not r["agree"]:
            lines.append(f"case {i}: {r['disagreement']}: {r['explanation']}")
    mp = report["model_grasps_at_rest"]
    lines.append(
        f"agreement {report['agreed']}/{report['n']} = {100 * report['agreement']:.1f}%   "
        f"(model grasps that are rest states of the simulation: {mp['confirmed']}/{mp['of']})"
    )
    return "\n".join(lines)


#: Most cases one ``validate`` run samples (each is a MuJoCo closing of about a second; the samples are drawn up front).
MAX_CASES = 100000
