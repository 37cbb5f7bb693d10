"""Object shapes in the complete model (gripdesign/models/complete/shape_*.py, docs/objects.md).

Round shapes against the disc model, and a non-circular object's grasp against independent
truths: force and moment balance from the contact points and normals, the tendon's closed-form
forces, K_g against differences of V along the fingers' contacts, holding against its linear
program. The shape kernel compiles for minutes from a cold cache: all but the routing check are
in the deep tier.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import gripdesign as gd
from gripdesign.design import normalize
from gripdesign.models.complete.constraints import link_segments
from gripdesign.models.complete.shape_analysis import analyze_shape, shape_contact_mode
from gripdesign.models.complete.shape_constraints import layout, shape_constraints, shape_contacts
from gripdesign.statics import potential_of_angles

deep = pytest.mark.deep


def _np(tree):
    return jax.tree_util.tree_map(np.asarray, tree)


def _grid_sample(n, seed=0):
    """n points of the study grid (O_r 4..12 step 0.2, b_r 2..14 step 1, rho 0.5..2 step 0.1)."""
    rng = np.random.default_rng(seed)
    r = 4.0 + 0.2 * rng.integers(0, 41, n)
    b = rng.integers(2, 15, n).astype(float)
    rho = 0.5 + 0.1 * rng.integers(0, 16, n)
    return gd.Design(base=b, rho=rho), r


@pytest.mark.deep
def test_round_shapes_are_the_disc():
    """A round box and a circular ellipse, given to analyze_complete, are the disc: every field equal."""
    design, r = _grid_sample(6, seed=3)
    disc = _np(gd.analyze_complete(design, r))
    for obj in (gd.Box(2 * r, 2 * r, r), gd.Ellipse(r, r), gd.Disc(r)):
        got = _np(gd.analyze_complete(design, obj))
        for name in ("outcome", "position", "theta", "link_forces", "palm_force", "stiffness", "holding_force"):
            assert np.array_equal(getattr(got, name), getattr(disc, name), equal_nan=True), (type(obj).__name__, name)


@pytest.mark.parametrize("argv, line", [
    (["--object", "box:-1:2", "--model", "complete"], "invalid --object width: must be a finite number > 0 (got -1.0)"),
    (["--object", "box:4:2", "--radius", "3", "--model", "complete"], "invalid --object: give --object or --radius, not both"),
    (["--object", "box:4:2"], "invalid --model: --object takes --model complete (got study)"),
    (["--object", "tri:3", "--model", "complete"], "invalid --object: unknown shape 'tri'; allowed shapes are disc, ellipse, box, polygon"),
])
def test_cli_object_bad_input(argv, line, capsys):
    """``analyze --object`` with a bad shape, a radius beside it or the study model: exit 2, one line."""
    from gripdesign.cli import main

    assert main(["analyze", "--base", "8", "--rho", "1", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].endswith(line)


def test_cli_round_object_is_the_disc(capsys):
    """``analyze --object box:8:8:4 --model complete --json`` prints the disc of radius 4's JSON."""
    import json

    from gripdesign.cli import main

    assert main(["analyze", "--base", "8", "--rho", "1.3", "--object", "box:8:8:4", "--model", "complete", "--json"]) == 0
    got = json.loads(capsys.readouterr().out)
    assert main(["analyze", "--base", "8", "--rho", "1.3", "--radius", "4", "--model", "complete", "--json"]) == 0
    assert got == json.loads(capsys.readouterr().out)


@deep
def test_circular_ellipse_in_the_shape_path_is_the_disc():
    """Ellipse(R, R) through the shape kernel (its inner-root contact geometry, the 7-coordinate
    closing and polish, the rotation held) gives the disc model's grasp on 48 study-grid points:
    the same outcome, position and link forces within 1e-8."""
    design, r = _grid_sample(48, seed=1)
    disc = _np(gd.analyze_complete(design, r))
    ell = _np(analyze_shape(design, gd.Ellipse(r, r), turn=False))
    assert np.array_equal(ell.outcome, disc.outcome)
    held = disc.outcome != gd.Outcome.FAILED
    assert held.sum() >= 20
    assert np.max(np.abs(ell.position[held] - disc.position[held])) < 1e-8
    assert np.max(np.abs(ell.link_forces[held] - disc.link_forces[held])) < 1e-8


#: Box grasps (base, rho, width, height, corner radius, both stops; inf: none): 0 and 1 rest flat
#: on the palm between symmetric fingers (each link on a corner); 2, where it holds, turns (an edge
#: flat on a link, a fingertip on a face: a symmetric saddle whose side the nudge and rounding
#: pick); 3 is immobilized, turned, on the palm and the right stop, a fingertip on its side.
BOX_CASES = np.array([[8.0, 0.8, 6.0, 3.0, 0.0, np.inf], [8.0, 1.3, 3.0, 3.0, 0.0, np.inf], [4.0, 1.3, 3.0, 6.0, 0.0, np.inf],
                      [9.0, 1.6, 14.0, 11.2, 2.0, 0.40]])


@pytest.fixture(scope="module")
def boxes():
    c = BOX_CASES
    stops = np.where(np.isinf(c[:, 5]), gd.NO_STOP, c[:, 5])
    design = normalize(gd.Design(base=c[:, 0], rho=c[:, 1], stop_left=stops, stop_right=np.where(np.isinf(c[:, 5]), gd.NO_STOP, c[:, 5] - 0.05)))
    obj = gd.Box(c[:, 2], c[:, 3], c[:, 4])
    return design, obj, _np(analyze_shape(design, obj))


def _one(tree, i):
    return jax.tree_util.tree_map(lambda a: a[i] if np.ndim(a) else a, tree)


def _q(a, i):
    return jnp.concatenate([a.theta[i], a.position[i], a.rotation[i][None]])


@deep
def test_box_flat_on_the_palm_has_the_closed_form_forces(boxes):
    """A box pressed onto the palm by symmetric fingers: rotation 0, centred at height h/2, every
    link on a corner, forces the tendon's closed form (docs/model.md section 3 with the contact
    lengths of those corners), and the palm's two corners share the fingers' downward push."""
    design, obj, a = boxes
    for i in (0, 1):
        d = _one(design, i)
        w, h = BOX_CASES[i, 2], BOX_CASES[i, 3]
        assert gd.COMPLETE_OUTCOMES[int(a.outcome[i])] == "five_point"
        assert abs(a.rotation[i]) < 1e-9 and abs(a.position[i, 0]) < 1e-9 and abs(a.position[i, 1] - h / 2) < 1e-9
        th = a.theta[i]
        starts, ends = (np.asarray(v) for v in link_segments(jnp.asarray(th), d))
        corners = np.array([[w / 2, h], [-w / 2, h], [-w / 2, 0.0], [w / 2, 0.0]])
        c = []
        for k in range(4):  # the corner that touches link k: at distance t from its axis, inside it
            u = (ends[k] - starts[k]) / np.linalg.norm(ends[k] - starts[k])
            rel = corners - starts[k]
            dist = np.abs(rel[:, 0] * u[1] - rel[:, 1] * u[0])
            j = np.argmin(np.abs(dist - float(d.thickness)))
            assert abs(dist[j] - float(d.thickness)) < 1e-9
            c.append(rel[j] @ u)
        rho, l1 = float(d.rho), float(d.l1)
        f_b = rho / c[1]
        f_a = (1 - f_b * (c[1] + l1 * np.cos(th[1]))) / c[0]
        assert np.allclose(a.link_forces[i], [f_a, f_b, f_a, f_b], rtol=1e-9, atol=0)
        push = -2 * (f_a * np.cos(th[0]) + f_b * np.cos(th[0] + th[1]))  # the fingers' forces' y, both fingers
        lay = layout(gd.Box(1.0, 1.0))
        palm = a.multipliers[i][lay.palm_rows]
        assert abs(a.palm_force[i] - push) < 1e-9
        assert np.allclose(np.sort(palm)[-2:], [push / 2, push / 2], atol=1e-9)
        assert "palm(edge)" in shape_contact_mode(a.active[i], a.ends[i], a.features[i], lay)


@deep
def test_box_equilibria_balance_from_contact_points(boxes):
    """At every box grasp: the contact forces (-lambda n at the object's contact points, the
    object layer's points and normals) have zero sum and zero moment about the centre, and the
    joints' torques about J1..J4 balance the tendon (1 and rho), to 1e-10."""
    design, obj, a = boxes
    held = np.flatnonzero(a.outcome != gd.Outcome.FAILED)
    assert held.size >= 2
    for i in held:
        d, o, q = _one(design, i), _one(obj, i), _q(a, i)
        pts, nrm = (np.asarray(v) for v in shape_contacts(q, d, o))
        lam = a.multipliers[i][:-2]
        lam = np.where(np.isfinite(lam), lam, 0.0)
        p = np.asarray(q[4:6])
        assert np.max(np.abs(lam @ nrm)) < 1e-10
        moment = (pts[:, 0] - p[0]) * nrm[:, 1] - (pts[:, 1] - p[1]) * nrm[:, 0]
        assert abs(lam @ moment) < 1e-10
        lay = layout(o)
        owner = lay.owner()[:-2]
        starts, _ = (np.asarray(v) for v in link_segments(q, d))
        rho = float(d.rho)
        # joint j turns links j.. of its finger; s = -1 on the left (th1 closes it clockwise)
        for j, (links, sign, tendon) in enumerate([((0, 1), -1, 1.0), ((1,), -1, rho), ((2, 3), 1, 1.0), ((3,), 1, rho)]):
            on = np.isin(owner, links)
            rel = pts[on] - starts[j]
            lever = sign * (rel[:, 0] * nrm[on, 1] - rel[:, 1] * nrm[on, 0])  # n . (s e_z x (c - J))
            stop = {0: a.stop_torques[i][0], 2: a.stop_torques[i][1]}.get(j, 0.0)  # a proximal joint's stop
            assert abs(lam[on] @ lever + stop + tendon) < 1e-10, (i, j)


@deep
def test_box_stiffness_against_differences_of_the_potential(boxes):
    """K_g (3 x 3, x, y, phi) of the box on the palm equals the Hessian of V(theta(w)) by central
    differences, theta(w) solved (Newton) so that each link keeps its corner at w = (x, y, phi)."""
    design, obj, a = boxes
    i = 0
    d, o, q = _one(design, i), _one(obj, i), _q(a, i)
    rows = np.flatnonzero(a.active[i][: 4 * layout(o).link])
    assert rows.size == 4

    @jax.jit
    def theta_of(w):
        f = lambda t: shape_constraints(jnp.concatenate([t, w]), d, o)[0][rows]  # noqa: E731
        return jax.lax.fori_loop(0, 20, lambda _, t: t - jnp.linalg.solve(jax.jacfwd(f)(t), f(t)), q[:4])

    v = lambda w: float(potential_of_angles(theta_of(jnp.asarray(w)), d))  # noqa: E731
    w0, h = np.asarray(q[4:]), 1e-3
    k_fd = np.zeros((3, 3))
    for r in range(3):
        for s in range(3):
            er, es = np.eye(3)[r] * h, np.eye(3)[s] * h
            k_fd[r, s] = (v(w0 + er + es) - v(w0 + er - es) - v(w0 - er + es) + v(w0 - er - es)) / (4 * h * h)
    k = a.stiffness[i]
    assert np.all(np.isfinite(k))
    assert np.max(np.abs(k - k_fd)) < 1e-5 * (1 + np.max(np.abs(k)))


@deep
def test_box_on_the_palm_resists_turning_but_is_not_immobilized(boxes):
    """The five-point box grasps are not immobilized (H = 0), and the linear program of the
    definition agrees: at the fixed configuration no multipliers >= 0 on the active rows balance a
    sideways force of 1e-3 T (the palm pushes only along y, and the tendon fixes the link forces),
    while a torque of +-1e-3 T r1 is balanced (the flat edge's two corners on the palm share it)."""
    design, obj, a = boxes
    for i in (0, 1):
        assert not a.immobilized[i] and np.all(a.holding_force[i] == 0)
        d, o, q = _one(design, i), _one(obj, i), _q(a, i)
        assert _holding_lp(q, a.active[i], d, o, np.array([1.0, 0.0, 0.0]), at=1e-3) == "infeasible"
        for tau in (1.0, -1.0):
            assert _holding_lp(q, a.active[i], d, o, np.array([0.0, 0.0, tau]), at=1e-3) == "feasible"


def _holding_lp(q, active, d, o, direction, at=None):
    """The largest s for which the load s * direction (f_x, f_y, tau) on the object at the fixed
    configuration q is balanced by multipliers >= 0 on the active rows (SciPy HiGHS), the rows'
    gradients by central differences: the definition of H(direction). With ``at``: whether the
    load ``at`` * direction is balanced ("feasible" or "infeasible")."""
    from scipy.optimize import linprog

    from gripdesign.models.complete.constraints import potential_q

    act = np.flatnonzero(active)
    g = lambda z: np.asarray(shape_constraints(jnp.asarray(z), d, o)[0])[act]  # noqa: E731
    z0, h = np.asarray(q), 1e-6
    G = np.stack([(g(z0 + h * e) - g(z0 - h * e)) / (2 * h) for e in np.eye(7)])  # (7, |A|)
    grad_v = np.asarray(jax.grad(potential_q)(q, d))
    E = np.concatenate([np.zeros(4), direction])
    if at is not None:
        res = linprog(np.zeros(act.size), A_eq=G, b_eq=grad_v - at * E, bounds=[(0, None)] * act.size, method="highs")
        return {0: "feasible", 2: "infeasible"}[res.status]
    # variables (lam, s): G lam + E s = grad V, lam >= 0, s >= 0; maximize s
    res = linprog(np.concatenate([np.zeros(act.size), [-1.0]]), A_eq=np.concatenate([G, E[:, None]], axis=1), b_eq=grad_v,
                  bounds=[(0, None)] * (act.size + 1), method="highs")
    return np.inf if res.status == 3 else (res.x[-1] if res.status == 0 else np.nan)


@deep
def test_box_holding_torque_against_its_linear_program(boxes):
    """The immobilized box: H for +x, -x, +y and the holding torques +tau, -tau are positive and
    equal the definition solved as a linear program (the largest load s d balanced by
    multipliers >= 0 at the fixed configuration) to 1e-6; the minimum over force directions is
    at most each of the three force entries."""
    design, obj, a = boxes
    i = 3
    assert a.immobilized[i] and a.stop_torques[i][1] > 0 and a.palm_force[i] > 0
    d, o, q = _one(design, i), _one(obj, i), _q(a, i)
    h = a.holding_force[i]
    for k, direction in enumerate(([1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, 0, 1], [0, 0, -1])):
        lp = _holding_lp(q, a.active[i], d, o, np.asarray(direction, float))
        assert h[k] > 0 and abs(h[k] - lp) < 1e-6 * (1 + lp), (k, h[k], lp)
    assert 0 < h[5] <= np.min(h[:3]) + 1e-12


@deep
def test_cli_object_box_reports_the_grasp(capsys):
    """``analyze --object box:6:3 --model complete --json``: the shape's grasp as analyze_complete
    gives it (outcome, contact mode, position, rotation, link forces, the 3 x 3 K_g)."""
    import json

    from gripdesign.cli import main

    assert main(["analyze", "--base", "8", "--rho", "0.8", "--object", "box:6:3", "--model", "complete", "--json"]) == 0
    got = json.loads(capsys.readouterr().out)
    a = _np(gd.analyze_complete(gd.Design(base=8.0, rho=0.8), gd.Box(6.0, 3.0)))
    assert got["outcome"] == "five_point" and got["contact_mode"] == "link1 + link2 + link3 + link4 + palm(edge)"
    assert np.allclose(got["position"], a.position, atol=1e-12) and abs(got["rotation"] - a.rotation) < 1e-12
    assert np.allclose(list(got["link_forces"].values()), a.link_forces, atol=1e-12)
    assert np.allclose(got["stiffness"], a.stiffness, atol=1e-12) and got["holding_force"] is None
