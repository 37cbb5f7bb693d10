"""Implicit derivatives of frictional rest states (docs/friction.md, "Gradients"): against central
differences of the study model's grasp where friction carries no load, against central differences of the re-solved
rest state where every contact slides or one sticks, and zero with the flag where a contact
sticks inside a region of rest states."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import least_squares

import gripdesign as gd
from gripdesign.design import normalize
from gripdesign.models.friction.gradients import RestGradient, implicit_rest, rest_residual

#: The fields differentiated (the last entry is the radius).
FIELDS = ("base", "rho", "l1", "thickness", "stop_left", "mu", "radius")

# Rest states of the frictional closing (gd.analyze_friction from the default start), z = (theta,
# position, normal forces, tangential forces, stop torques) with their contact modes: inputs here,
# re-solved exactly below before any comparison.
ALL_SLIDING = (dict(base=5.1848084366072715, rho=1.1090872929732458, stop_left=0.404686945478984, stop_right=0.3169340548918044, mu=0.3),
               5.6850508820940595,
               [0.6305605881449855, 2.0929282175437147, 0.6305605819811834, 2.092928217086048, 2.183275537640309e-08, 5.765249621275244,
                0.1320630195686362, 0.10517959780494991, 0.1320630197628961, 0.10517959799466566, 0.0,
                -0.03961890587059086, 0.03155387934148497, 0.03961890592886883, -0.031553879398399695, 0.0, 0.0, 0.0],
               [1, 1, 1, 1, 0, 0, 0], [-1, 1, 1, -1, 1])
ONE_STICKING = (dict(base=2.0826381776426457, rho=1.5594791773545484, stop_left=0.41427912009115486, stop_right=0.33536365772064025, mu=0.3),
                8.047497761952974,
                [0.41427912009183826, 1.6852522773161975, 0.33536365772576127, 1.7175087812569887, 0.18987911629403248, 8.795984429741988,
                 0.09371361683922635, 0.1637017234641912, 0.0, 0.15925193840575325, 0.0,
                 0.028114085051767906, 0.019661496469925276, 0.0, -0.04777558152172597, 0.0, 0.7816546574974754, 0.8472609426807451],
                [1, 1, 0, 1, 0, 1, 1], [1, 0, 1, -1, 1])


def _design(fields):
    return jax.tree_util.tree_map(lambda x: jnp.asarray(x, jnp.float64), normalize(gd.Design(**fields)))


def _moved(design, radius, t):
    """The design and radius moved by t (len(FIELDS),) along FIELDS."""
    d = design._replace(**{f: getattr(design, f) + t[i] for i, f in enumerate(FIELDS[:-1])})
    return d, radius + t[-1]


@jax.jit
def _implicit(z0, active, sign, design, radius):
    """(z, status, dz/dfields (18, len(FIELDS))) of the implicit rest state."""
    def f(t):
        d, r = _moved(design, radius, t)
        return implicit_rest(z0, active, sign, True, d, r)[0]

    t0 = jnp.zeros(len(FIELDS))
    return f(t0), implicit_rest(z0, active, sign, True, design, radius)[1], jax.jacfwd(f)(t0)


@jax.jit
def _rows(z, active, sign, design, radius, t):
    d, r = _moved(design, radius, t)
    return rest_residual(z, active, sign, d, r)


_rows_jac = jax.jit(jax.jacfwd(_rows))


def _resolve(z0, active, sign, design, radius, t):
    """The rest state of the same contact mode at the design moved by t: the 19 rows solved to round-off
    (Levenberg-Marquardt from z0, SciPy)."""
    fun = lambda z: np.asarray(_rows(z, active, sign, design, radius, t))  # noqa: E731
    jac = lambda z: np.asarray(_rows_jac(z, active, sign, design, radius, t))  # noqa: E731
    sol = least_squares(fun, np.asarray(z0), jac=jac, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15)
    assert np.max(np.abs(sol.fun)) < 1e-12
    return sol.x


def _central(z0, active, sign, design, radius, h=1e-5):
    cols = []
    for i in range(len(FIELDS)):
        e = np.zeros(len(FIELDS))
        e[i] = h
        cols.append((_resolve(z0, active, sign, design, radius, e) - _resolve(z0, active, sign, design, radius, -e)) / (2 * h))
    return np.stack(cols, axis=1)


@pytest.mark.deep
@pytest.mark.parametrize("case", [ALL_SLIDING, ONE_STICKING], ids=["all-sliding", "one-sticking"])
def test_sliding_rest_state_gradients_match_central_differences(case):
    """mu = 0.3. Every contact on its cone's edge (a mirror-symmetric grasp: the disc's moment balance
    holds by symmetry), and three contacts sliding against one sticking with both stops touched: the
    configuration and every force are determined (FULL), and their derivatives in base, rho, l1,
    t, the left stop, mu and O_r are central differences of the re-solved rest state, to 1e-6 of
    each column's largest entry."""
    fields, radius, z, active, sign = case
    design = _design(fields)
    active, sign = jnp.asarray(active, bool), jnp.asarray(sign, jnp.int32)
    z0 = _resolve(np.asarray(z), active, sign, design, radius, np.zeros(len(FIELDS)))
    value, status, dz = _implicit(z0, active, sign, design, radius)
    assert int(status) == RestGradient.FULL
    np.testing.assert_array_equal(np.asarray(value), z0)
    fd = _central(z0, active, sign, design, radius)
    scale = np.maximum(np.max(np.abs(fd), axis=0), 1e-3)
    err = np.abs(np.asarray(dz) - fd) / scale
    assert np.max(err) < 1e-6, (np.max(err, axis=0), FIELDS)
    assert np.max(np.abs(fd[:, FIELDS.index("mu")])) > 1e-3  # the coefficient moves the grasp


#: The study model's four-point grasp and its immobilized grasp with stops (fields, radius).
STUDY_CASES = ((dict(base=6.0, rho=1.0), 10.0), (dict(base=4.0, rho=1.6, stop_left=0.40, stop_right=0.35), 7.0))


@functools.lru_cache(maxsize=None)
def _study_batch(h=1e-5):
    """The study model's grasps of STUDY_CASES (its own equations, solved by its Newton method) at
    their designs and at +-h along FIELDS without mu, in one batched gd.analyze call: z (cases, 1 + 2k, 18)."""
    names = [f for f in FIELDS if f != "mu"]
    steps = np.concatenate([np.zeros((1, len(names))), h * np.eye(len(names)), -h * np.eye(len(names))])
    rows = [(normalize(gd.Design(**fields)), radius, st) for fields, radius in STUDY_CASES for st in steps]
    d = gd.Design(*(np.array([float(getattr(b, f)) + (st[names.index(f)] if f in names[:-1] else 0.0) for b, _, st in rows]) for f in gd.Design._fields))
    a = gd.analyze(d, np.array([r + st[-1] for _, r, st in rows]))
    z = np.concatenate([a.theta, a.position, a.contact_forces, np.zeros((len(rows), 6)), a.stop_torques], axis=1)
    return z.reshape(len(STUDY_CASES), len(steps), 18), np.asarray(a.outcome).reshape(len(STUDY_CASES), len(steps))


def _study(case, h=1e-5):
    """(design, z (18,), central differences dz (18, k), their columns of FIELDS) of STUDY_CASES[case]."""
    names = [f for f in FIELDS if f != "mu"]
    z, outcome = _study_batch(h)
    assert np.all(outcome[case] == outcome[case][0])
    k = len(names)
    z = z[case]
    return _design(STUDY_CASES[case][0]), z[0], ((z[1:1 + k] - z[1 + k:]) / (2 * h)).T, [FIELDS.index(f) for f in names]


@pytest.mark.deep
def test_frictionless_rows_give_the_study_models_derivatives():
    """A four-point grasp (b_r = 6, rho = 1, O_r = 10) at mu = 0, every contact on its (degenerate)
    cone's edge: the rest rows' implicit derivatives are central differences of the study model's grasp (1e-6)."""
    design, z, dz_study, cols = _study(0)
    active, sign = jnp.asarray([1, 1, 1, 1, 0, 0, 0], bool), jnp.ones(5, jnp.int32)
    _, status, dz = _implicit(z, active, sign, design, 10.0)
    assert int(status) == RestGradient.FULL
    np.testing.assert_allclose(np.asarray(dz)[:, cols], dz_study, atol=1e-6 * np.max(np.abs(dz_study)))


@pytest.mark.deep
def test_sticking_vertex_has_the_geometric_configuration_gradient():
    """The study's immobilized grasp (b_r = 4, rho = 1.6, stops 0.40/0.35, O_r = 7) is a rest state at
    mu = 0.5 with every contact sticking: four links and two stops fix q, the forces are statically
    indeterminate. CONFIGURATION: dq equals central differences of the study model's grasp (1e-6), the forces' tangents are 0."""
    design, z, dz_study, cols = _study(1)
    design = design._replace(mu=jnp.asarray(0.5, jnp.float64))
    active, sign = jnp.asarray([1, 1, 1, 1, 0, 1, 1], bool), jnp.asarray([0, 0, 0, 0, 1], jnp.int32)
    _, status, dz = _implicit(z, active, sign, design, 7.0)
    assert int(status) == RestGradient.CONFIGURATION
    dz = np.asarray(dz)
    np.testing.assert_allclose(dz[:6][:, cols], dz_study[:6], atol=1e-6 * np.max(np.abs(dz_study[:6])))
    assert np.max(np.abs(dz_study[:6, cols.index(FIELDS.index("stop_left"))])) > 0.5  # the stop moves the grasp
    assert np.all(dz[6:] == 0)


@pytest.mark.deep
def test_sticking_region_has_no_gradient():
    """The study's four-point grasp (b_r = 6, rho = 1, O_r = 10) at mu = 0.5 with its four contacts
    sticking is one point of a region of rest states: UNDEFINED, every tangent exactly 0."""
    design, z, _, _ = _study(0)
    design = design._replace(mu=jnp.asarray(0.5, jnp.float64))
    active, sign = jnp.asarray([1, 1, 1, 1, 0, 0, 0], bool), jnp.asarray([0, 0, 0, 0, 1], jnp.int32)
    _, status, dz = _implicit(z, active, sign, design, 10.0)
    assert int(status) == RestGradient.UNDEFINED
    assert np.all(np.asarray(dz) == 0)


# The rest states above and two more from the closing, as designs: (fields, radius, gradient status).
VERTEX_03 = (dict(base=2.2048676196809733, rho=1.0396608107777494, stop_left=0.49638853862534127, stop_right=0.42554666293395466, mu=0.3),
             8.22367685647003, RestGradient.CONFIGURATION)
VERTEX_08 = (dict(base=4.626771612378629, rho=1.5229548890043645, stop_left=0.3993143387597706, stop_right=0.3601762961293042, mu=0.8),
             7.688672507584053, RestGradient.CONFIGURATION)
CLOSINGS = [(ALL_SLIDING[0], ALL_SLIDING[1], RestGradient.FULL), (ONE_STICKING[0], ONE_STICKING[1], RestGradient.FULL), VERTEX_03, VERTEX_08]
#: A four-point grasp at mu = 0, where the friction model is the complete model.
FRICTIONLESS = (dict(base=6.0, rho=1.0, mu=0.0), 10.0)


def _grasp_z(g):
    return jnp.concatenate([g.theta, g.position, g.normal_forces, g.tangential_forces, g.stop_torques])


@pytest.fixture(scope="module")
def closings():
    """The friction model's rest states of CLOSINGS at their designs and at +-h along each field
    (one batch of gd.analyze_friction), and the Jacobian of FRICTION.point's grasp along FIELDS at
    the designs and at FRICTIONLESS (forward mode through the kernel: the closing on stopped
    gradients, the rest state's implicit tangent)."""
    h = 1e-5
    k = len(FIELDS)
    steps = np.concatenate([np.zeros((1, k)), h * np.eye(k), -h * np.eye(k)])
    designs = [normalize(gd.Design(**c[0])) for c in CLOSINGS]
    rows = [(d, c[1], s) for d, c in zip(designs, CLOSINGS) for s in steps]
    batch = gd.Design(*(np.array([float(getattr(d, f)) + (s[FIELDS.index(f)] if f in FIELDS else 0.0) for d, _, s in rows]) for f in gd.Design._fields))
    a = gd.analyze_friction(batch, np.array([r + s[-1] for _, r, s in rows]))
    a = jax.tree_util.tree_map(lambda x: np.asarray(x).reshape((len(CLOSINGS), len(steps)) + np.shape(x)[1:]), a)

    def point(d, r, t):
        return _grasp_z(gd.FRICTION.point(*_moved(d, r, t)))

    every = designs + [normalize(gd.Design(**FRICTIONLESS[0]))]
    stacked = jax.tree_util.tree_map(lambda *x: jnp.asarray(np.array([float(v) for v in x])), *every)
    radii = jnp.asarray([c[1] for c in CLOSINGS] + [FRICTIONLESS[1]])
    jac = jax.jit(jax.vmap(lambda d, r: jax.jacfwd(lambda t: point(d, r, t))(jnp.zeros(k))))(stacked, radii)
    return dict(a=a, jac=np.asarray(jac), h=h, designs=designs)


@pytest.mark.deep
def test_closing_reruns_follow_the_implicit_derivatives(closings):
    """At mu = 0.3 (all sliding, one sticking, a sticking vertex) and 0.8 (a vertex): the closing rerun
    at +-1e-5 along each field ends in the same contact mode and status, within 1e-5 (1 + |q|) of
    that mode's rest state (its rows re-solved to round-off from the rerun), and central differences
    of those re-solved rest states match the kernel's forward-mode derivative to 1e-6 (configuration;
    the forces too where FULL). Where FULL the raw reruns' central differences match to 1e-4."""
    a, jac, h = closings["a"], closings["jac"], closings["h"]
    k = len(FIELDS)
    steps = np.concatenate([np.zeros((1, k)), h * np.eye(k), -h * np.eye(k)])
    for i, (fields, radius, status) in enumerate(CLOSINGS):
        assert np.all(a.gradient_status[i] == status), (i, a.gradient_status[i])
        np.testing.assert_array_equal(a.contact_states[i], np.broadcast_to(a.contact_states[i][0], a.contact_states[i].shape))
        np.testing.assert_array_equal(a.active[i], np.broadcast_to(a.active[i][0], a.active[i].shape))
        z = np.concatenate([a.theta[i], a.position[i], a.normal_forces[i], a.tangential_forces[i], a.stop_torques[i]], axis=1)
        z = np.where(np.isfinite(z), z, 0.0)
        design = _design(fields)
        active = jnp.asarray(a.active[i][0], bool)
        sign = jnp.where(jnp.asarray(a.contact_states[i][0]) == 1, 0, jnp.where(jnp.asarray(a.tangential_forces[i][0]) < 0, -1, 1)).astype(jnp.int32)
        polished = np.stack([_resolve(z[j], active, sign, design, radius, steps[j]) for j in range(1 + 2 * k)])
        assert np.max(np.abs(polished[:, :6] - z[:, :6])) < 1e-5 * (1 + np.max(np.abs(z[:, :6])))
        n = 6 if status == RestGradient.CONFIGURATION else 18
        fd = ((polished[1:1 + k] - polished[1 + k:]) / (2 * h)).T[:n]
        err = np.abs(jac[i][:n] - fd) / np.maximum(np.max(np.abs(fd), axis=0), 1e-2)
        assert np.max(err) < 1e-6, (i, np.max(err, axis=0))
        if status == RestGradient.CONFIGURATION:
            assert np.all(jac[i][6:] == 0)
        else:
            raw = ((z[1:1 + k] - z[1 + k:]) / (2 * h)).T
            assert np.max(np.abs(jac[i] - raw) / np.maximum(np.max(np.abs(raw), axis=0), 1e-2)) < 1e-4


@pytest.mark.deep
def test_frictionless_gradient_is_the_complete_models(closings):
    """At mu = 0 the friction kernel's forward-mode derivatives of theta, position and the link and palm
    forces along FIELDS are the complete model's (its KKT point's implicit derivatives), to 1e-10."""
    names = [f for f in FIELDS if f != "mu"]
    design = _design(FRICTIONLESS[0])

    def complete(t):
        d = design._replace(**{f: getattr(design, f) + t[i] for i, f in enumerate(names[:-1])})
        g = gd.COMPLETE.point(d, FRICTIONLESS[1] + t[-1])
        return jnp.concatenate([g.theta, g.position, g.link_forces, g.palm_force[None]])

    want = np.asarray(jax.jit(jax.jacfwd(complete))(jnp.zeros(len(names))))
    got = closings["jac"][len(CLOSINGS)][:11][:, [FIELDS.index(f) for f in names]]
    assert np.max(np.abs(want)) > 0.1
    np.testing.assert_allclose(got, want, atol=1e-10 * np.max(np.abs(want)))
