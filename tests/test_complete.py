"""The complete contact model (MODEL.md section 9, issue 7).

One batched ``analyze_complete`` call of 16 points (one compilation; the study's search inside
it is the same compiled function as ``analyze`` of 16 points) serves most tests.
"""

import functools
import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import gripdesign as gd
from gripdesign import _complete as C
from gripdesign._analyze import broadcast_inputs
from gripdesign._design import NO_STOP, normalize
from gripdesign.cli import main

S = (0.40, 0.35)
# (radius, base, rho, stops, start): calibration, lift-off case, its mirror pair, 12 grid points
CASES = [
    (10.0, 6.0, 1.0, None, None),
    (7.6, 8.0, 1.3, None, None),
    (7.6, 8.0, 1.3, None, (0.8, 7.8)),
    (7.6, 8.0, 1.3, None, (-0.8, 7.8)),
] + [(r, 9.0, rho, None, None) for r in (6.0, 8.0, 10.0) for rho in (0.8, 1.4)] + [(r, 6.0, rho, S, None) for r in (6.0, 8.0, 10.0) for rho in (0.8, 1.4)]


def _design(cases):
    col = lambda i: np.array([c[i] for c in cases], float)  # noqa: E731
    stops = np.array([c[3] if c[3] else (NO_STOP, NO_STOP) for c in cases], float)
    return gd.Design(base=col(1), rho=col(2), stop_left=stops[:, 0], stop_right=stops[:, 1]), col(0)


@pytest.fixture(scope="module")
def batch():
    design, radius = _design(CASES)
    d, _, _ = broadcast_inputs(design, radius)
    starts = np.array([c[4] if c[4] else np.asarray(C.default_start(gd.Design(*(f[i] for f in d)), radius[i])) for i, c in enumerate(CASES)])
    a = C.analyze_complete(design, radius, starts)
    study = gd.analyze(design, radius)
    return jax.tree_util.tree_map(np.asarray, a), jax.tree_util.tree_map(np.asarray, study), design, radius


def _one(tree, i):
    return jax.tree_util.tree_map(lambda x: x[i], tree)


def test_reproduces_study_equilibria(batch):
    """Four link contacts inside the links: the study's equilibria are the complete model's, exactly."""
    a, s, _, _ = batch
    compared = set()
    for i in range(len(CASES)):
        eq, seq = a.equilibria, s.equilibria
        for j in np.flatnonzero(seq.unique[i]):
            outcome = gd.OUTCOMES[int(seq.outcome[i, j])]
            q_study = np.concatenate([seq.theta[i, j], seq.position[i, j]])
            # the complete model's equilibria: the same point, stable, same outcome, same forces
            k = np.flatnonzero(eq.stable[i] & (np.max(np.abs(eq.q[i] - q_study), axis=1) < 1e-9))
            assert k.size, (CASES[i], outcome)
            k = k[0]
            assert gd.COMPLETE_OUTCOMES[int(eq.outcome[i, k])] == outcome
            np.testing.assert_allclose(eq.link_forces[i, k], seq.contact_forces[i, j], rtol=1e-8, atol=1e-11)
            np.testing.assert_allclose(eq.palm_force[i, k], seq.palm_force[i, j], atol=1e-10)
            np.testing.assert_allclose(eq.stop_torques[i, k], seq.stop_torques[i, j], atol=1e-10)
            np.testing.assert_allclose(eq.contact_lengths[i, k], seq.contact_lengths[i, j], rtol=1e-9)
            # K_g: the reduced Hessian with the fingers following their link contacts is the
            # study's Hessian of V(p), for every outcome (palm and stops are supports in both)
            np.testing.assert_allclose(eq.stiffness[i, k], seq.stiffness[i, j], rtol=1e-7, atol=1e-9)
            assert np.all(eq.ends[i, k] == gd.ContactEnd.INSIDE)
            # immobilization and holding forces (MODEL.md section 6) reduce to the study's too
            assert bool(eq.immobilized[i, k]) == (outcome == "immobilized")
            np.testing.assert_allclose(eq.holding_force[i, k], seq.holding_force[i, j], rtol=1e-8, atol=1e-12)
            compared.add(outcome)
    assert {"four_point", "five_point", "immobilized"} <= compared


def test_liftoff_grasp_stiffness_matches_finite_differences(batch):
    """K_g of the link2 + link4 + palm grasp against -dF/dp by central differences, where F(p) is
    the force on a disc held at p by fingers that keep only their distal contacts and settle
    (an independent Newton solve of min V(theta) s.t. g_2 = g_4 = 0, theta free)."""
    a, _, _, _ = batch
    i = 1
    d = normalize(gd.Design(base=8.0, rho=1.3))
    r = jnp.asarray(7.6)
    links = np.array([1, 3])
    th0, p0 = jnp.asarray(a.theta[i]), jnp.asarray(a.position[i])
    lam0 = jnp.asarray(a.link_forces[i][links])

    def g(th, p):
        return C.constraints(jnp.concatenate([th, p]), d, r)[0][links]

    @jax.jit
    def force(p):
        def res(z):
            th, lam = z[:4], z[4:]
            dv = jax.grad(lambda t: C.potential_q(jnp.concatenate([t, p]), d))(th)
            return jnp.concatenate([dv - jax.jacfwd(g, 0)(th, p).T @ lam, g(th, p)])

        z = jax.lax.fori_loop(0, 30, lambda _, z: z - jnp.linalg.solve(jax.jacfwd(res)(z), res(z)), jnp.concatenate([th0, lam0]))
        return jax.jacfwd(g, 1)(z[:4], p).T @ z[4:]

    h = 1e-5
    k_fd = -np.stack([(np.asarray(force(p0 + h * e)) - np.asarray(force(p0 - h * e))) / (2 * h) for e in np.eye(2)], axis=1)
    assert np.all(np.isfinite(a.stiffness[i])) and abs(a.Q_k[i] - np.linalg.det(a.stiffness[i])) < 1e-12
    np.testing.assert_allclose(a.stiffness[i], k_fd, rtol=1e-5, atol=1e-7)


def test_acquisition_region_consistent_with_single_starts_and_mirror_symmetric():
    """The region's closing (one start per cell) ends where ``analyze_complete`` from that start
    ends; mirror-image starts end in mirror-image grasps; starts inside the palm are flagged."""
    d, r = gd.Design(base=8.0, rho=1.3), 7.6
    xs, ys = np.array([-3.0, 0.0, 3.0]), np.array([7.0, 8.5, 10.0])
    reg = C.acquisition_region(d, r, xs, ys)
    assert reg["outcome"].shape == (3, 3) and reg["mode"].shape == (3, 3)
    assert np.all(reg["outcome"][0] == -1) and not reg["held"][0].any()  # y0 < O_r: overlaps the palm
    starts = np.array([(x, y) for y in ys[1:] for x in xs])
    single = C.analyze_complete(gd.Design(base=np.full(6, 8.0), rho=1.3), np.full(6, r), starts)
    np.testing.assert_array_equal(reg["outcome"][1:].ravel(), np.asarray(single.outcome))
    held = reg["held"][1:].ravel()
    assert held.any()
    np.testing.assert_allclose(reg["x"][1:].ravel()[held], np.asarray(single.position)[held, 0], atol=1e-9)
    np.testing.assert_allclose(reg["y"][1:].ravel()[held], np.asarray(single.position)[held, 1], atol=1e-9)
    np.testing.assert_array_equal(reg["outcome"][:, 0], reg["outcome"][:, 2])
    ok = reg["held"][:, 0]
    np.testing.assert_allclose(reg["x"][ok, 0], -reg["x"][ok, 2], atol=1e-7)
    np.testing.assert_allclose(reg["y"][ok, 0], reg["y"][ok, 2], atol=1e-7)


def test_background_compiles_are_the_kernels_called_and_change_no_value(monkeypatch):
    """prepare_kernels compiles, in a background thread, kernels of shapes the batch then calls
    (none wasted on these 12 random points), and the answers equal those of the ordinary path bit
    for bit: the same programs, compiled elsewhere."""
    from gripdesign import _aot

    rng = np.random.default_rng(5)
    design, radius = gd.Design(base=rng.uniform(2, 14, 12), rho=rng.uniform(0.5, 2, 12)), rng.uniform(4, 12, 12)
    answers = []
    for on in ("0", "1"):
        monkeypatch.setenv("GRIPDESIGN_BACKGROUND_COMPILE", on)
        for name in ("_MEMO", "_READY", "_PENDING", "_PREPARED"):
            monkeypatch.setattr(_aot, name, {})
        answers.append(jax.tree_util.tree_map(np.asarray, C.analyze_complete(design, radius)))
        _aot.wait_prepared()
        assert bool(_aot._PREPARED) == (on == "1")
    kernels = sorted(name for name, _ in _aot.prepared().values())
    # the evaluation's chunk is known once the study's candidates are: 19 solved, so 19 to 31 seeded slots, a chunk of
    # 128; the solve pool has one size, for the 2 x 12 slots expected: 64 lanes, the size 19 to 31 slots take; the
    # closing pools of 8 lanes in the hold stage (it holds an eighth of the 12 closings) and in the free one (a
    # quarter of them goes on); the seeds, once the study's search has given its candidates' shapes
    assert kernels == sorted(["_complete._closing_init_kernel", "_complete._rest_check_kernel", "_complete._evaluate_kernel"]
                             + ["_complete._closing_burst_kernel"] * 2 + ["_complete._solve_burst_kernel", "_complete._seed_kernel"])
    assert all(called for _, called in _aot.prepared().values())
    jax.tree_util.tree_map(np.testing.assert_array_equal, answers[1], answers[0])


def test_float32_option():
    """float32 on request: the same grasps as float64 (calibration and lift-off cases), positions to 1e-4."""
    design, radius = gd.Design(base=np.array([6.0, 8.0]), rho=np.array([1.0, 1.3])), np.array([10.0, 7.6])
    a64 = C.analyze_complete(design, radius)
    a32 = C.analyze_complete(design, radius, dtype=jnp.float32)
    assert a32.position.dtype == jnp.float32
    np.testing.assert_array_equal(a32.outcome, a64.outcome)
    assert [gd.COMPLETE_OUTCOMES[int(o)] for o in a32.outcome] == ["four_point", "other_grasp"]
    np.testing.assert_allclose(a32.position, a64.position, atol=1e-4)
    np.testing.assert_allclose(a32.link_forces, a64.link_forces, atol=1e-4)


def test_closing_reaches_the_study_grasp(batch):
    """An independent route: where the closing from the open pose ends with four link contacts,
    it ends exactly in the study's selected grasp."""
    a, s, _, _ = batch
    n = 0
    for i in range(len(CASES)):
        if gd.COMPLETE_OUTCOMES[int(a.outcome[i])] in gd.OUTCOMES[:4]:
            assert gd.OUTCOMES[int(s.outcome[i])] == gd.COMPLETE_OUTCOMES[int(a.outcome[i])]
            np.testing.assert_allclose(a.position[i], s.position[i], atol=1e-9)
            np.testing.assert_allclose(a.theta[i], s.theta[i], atol=1e-9)
            np.testing.assert_allclose(a.link_forces[i], s.contact_forces[i], rtol=1e-8, atol=1e-11)
            n += 1
    assert n >= 5
    # the calibration point (MODEL.md section 8) to the printed digits
    assert gd.COMPLETE_OUTCOMES[int(a.outcome[0])] == "four_point"
    np.testing.assert_allclose(a.theta[0], [0.39, 1.61, 0.39, 1.61], atol=5e-3)
    np.testing.assert_allclose(a.link_forces[0], [0.0412, 0.0914, 0.0412, 0.0914], atol=1e-4)


def _flat(design, radius):
    d, r, shape = broadcast_inputs(design, radius)
    n = int(np.prod(shape))
    return gd.Design(*(np.broadcast_to(np.asarray(f), shape).reshape(n).copy() for f in d)), np.asarray(r).reshape(n)


def test_pools_take_each_closing_and_solve_through_its_own_steps(batch, monkeypatch):
    """The batched path runs closings and active-set solves in task pools (refilled between
    bursts, the tail in a smaller pool): each task must end where its own loop ends alone.

    8 lanes for 16 closings and some 30 solves: every lane is refilled, with the batch's own
    compiled bursts (the smallest pool size). Run again as a queue (:func:`queue_advance`, the
    largest pool's route), the same 8 lanes take the same steps, to the same ends to rounding
    (another program: the steps' small solves, written on scalars, round as each program fuses them).
    """
    lanes, burst = (8,), C.BURST
    a, _, design, radius = batch
    d, r = _flat(design, radius)
    o = C.CompleteOptions()
    ref = jax.jit(jax.vmap(lambda d, r, s: C.closing(d, r, s, o)))(d, r, a.start)
    q0, ok = jax.vmap(lambda d, r, s: C.closing_start(d, r, s, o))(d, r, a.start)
    init = jax.tree_util.tree_map(np.asarray, jax.vmap(lambda q: C.closing_init(q, o))(q0))
    ended = C.closings(d, r, init, o, lanes=lanes, burst=burst)
    assert np.all(np.asarray(ok)) and np.all(ended.status == np.asarray(ref[3]))
    assert ended.k.max() > 2 * burst  # several bursts (and, with 4 lanes for 16 tasks, refills)
    # the same steps in another compiled program: equal to rounding. Where the last step's |dq|
    # sits at the 1e-8 rest threshold, rounding (~1e-16 in steps of ~1e-8) can end a closing at
    # rest one step apart; then its states differ by less than that step
    k_ref = np.asarray(ref[2])
    apart = ended.k != k_ref
    assert np.all(np.abs(ended.k - k_ref) <= 1) and np.all(ended.status[apart] == gd.ClosingStatus.REST) and apart.sum() <= 1
    assert np.all(np.abs(ended.q - np.asarray(ref[0])).max(axis=1) <= np.where(apart, 1e-8, 1e-9))
    np.testing.assert_allclose(ended.lam[~apart], np.asarray(ref[1])[~apart], rtol=0, atol=1e-9)
    # the queue route (every stage's largest pool, here 8 lanes in blocks of 32): lanes refilled at
    # once, then drained; the same steps, so the same ends to rounding (other programs)
    monkeypatch.setattr(C, "QUEUE_MIN_LANES", lanes[0])
    drains, real = [], C.run_pool

    def spy(*args, queue=None, **kw):
        if queue is not None:
            queue = (lambda *x, k=queue[0]: drains.append(bool(x[-2])) or k(*x), queue[1])
        return real(*args, queue=queue, **kw)

    monkeypatch.setattr(C, "run_pool", spy)
    queued = C.closings(d, r, init, o, lanes=lanes, burst=burst)
    assert False in drains and True in drains
    np.testing.assert_array_equal(queued.status, ended.status)
    assert np.all(np.abs(queued.k - ended.k) <= 1) and np.all(queued.status[queued.k != ended.k] == gd.ClosingStatus.REST)
    assert np.all(np.abs(queued.q - ended.q).max(axis=1) <= np.where(queued.k != ended.k, 1e-8, 1e-9))
    # the active-set solves from the study's seeds
    study = gd.analyze(design, radius).equilibria
    q, lam, act, pres = (np.asarray(x) for x in jax.vmap(lambda e: C.study_seeds(e, o))(study))
    i, j = np.nonzero(pres)
    d_t, r_t = jax.tree_util.tree_map(lambda f: f[i], d), r[i]
    z_ref, act_ref = jax.jit(jax.vmap(lambda q, l, a, d, r: C.active_set_solve(q, l, a, d, r, o)))(q[i, j], lam[i, j], act[i, j], d_t, r_t)
    monkeypatch.undo()
    st = C.solves(d_t, r_t, C.solve_init(q[i, j], lam[i, j], act[i, j]), o, lanes=lanes)
    monkeypatch.setattr(C, "QUEUE_MIN_LANES", lanes[0])
    monkeypatch.setattr(C, "run_pool", spy)
    assert st.done.all() and i.size > 10
    np.testing.assert_array_equal(st.active, np.asarray(act_ref))
    np.testing.assert_allclose(st.z, np.asarray(z_ref), rtol=0, atol=1e-12)
    drains.clear()
    queued = C.solves(d_t, r_t, C.solve_init(q[i, j], lam[i, j], act[i, j]), o, lanes=lanes)
    assert False in drains and True in drains and queued.done.all()
    np.testing.assert_array_equal(queued.active, st.active)
    np.testing.assert_allclose(queued.z, st.z, rtol=0, atol=1e-12)


def _queue_on_host(need, valid, lanes, drain, max_ticks):
    """The steps each task of a queue has had when :func:`queue_advance` ends, simulated in Python
    the plain way: lanes take the waiting rows in order, one step each per tick."""
    order = [i for i in range(valid) if need[i] > 0]
    lane, done, taken, ticks = list(order[:lanes]) + [None] * (lanes - len(order[:lanes])), np.zeros(len(need), int), lanes, 0
    while (any(x is not None for x in lane) if drain else all(x is not None for x in lane)) and ticks < max_ticks:
        ticks += 1
        for k, i in enumerate(lane):
            if i is None:
                continue
            done[i] += 1
            if done[i] == need[i]:
                lane[k] = order[taken] if taken < len(order) else None
                taken += 1
    return done


@pytest.mark.parametrize("drain, max_ticks", [(False, 10**6), (True, 10**6), (True, 3), (False, 7)])
def test_queue_gives_each_task_its_own_steps_and_keeps_every_lane_busy(drain, max_ticks):
    """:func:`queue_advance` on counting tasks (a task ends after its own number of steps) against
    the same queue run in Python: a lane whose task ends takes the next waiting row at once.
    Without ``drain`` the call ends once a lane finds no task, with the tasks still running
    returned part-way; with ``drain``, when every task has ended; and never after ``max_ticks``.
    Ended rows, and rows at or past ``valid``, are never run."""
    rng = np.random.default_rng(3)
    lanes, q, valid = 8, 48, 40
    need = np.concatenate([rng.integers(1, 12, valid), np.full(q - valid, 5)])
    need[[5, 17]] = 0  # already ended
    step = lambda st, d, r: (st[0] + 1, st[1])  # noqa: E731
    run = jax.jit(functools.partial(C.queue_advance, step, lambda st: st[0] >= st[1], lanes))
    design, radius = jax.tree_util.tree_map(lambda f: np.full(q, f, float), gd.Design(base=6.0)), np.ones(q)  # not read by the step
    count, _ = run((np.zeros(q, int), need), design, radius, np.int32(valid), np.bool_(drain), np.int32(max_ticks))
    want = _queue_on_host(need, valid, lanes, drain, max_ticks)
    np.testing.assert_array_equal(np.asarray(count), want)
    assert np.all(want[valid:] == 0) and np.all(want <= need)
    if max_ticks > 100:  # refilled; the queue ran dry with tasks part-way (drain: none)
        assert np.sum(want > 0) > lanes and want.max() < want.sum() / lanes + need.max()
        assert (np.sum((want > 0) & (want < need)) > 0) == (not drain)


def test_rest_check_ends_a_closing_only_where_the_nudge_comes_back(batch):
    """A closing at rest after phase 1 skips the nudge only at a strict local minimum
    (``rest_is_strict_minimum``). Independent check: phase 2 run anyway, from every such rest state.
    Where the check holds, the nudged descent comes back to the same state (1e-6) and contacts;
    a symmetric saddle of the grid (O_r = 5.4, b_r = 14, rho = 1.2, margin -0.01) fails it, and the
    nudge takes it away."""
    cases = CASES[:15] + [(5.4, 14.0, 1.2, None, None)]
    d, r = _flat(*_design(cases))
    o = C.CompleteOptions()
    q0, ok = jax.vmap(lambda d, r: C.closing_start(d, r, C.default_start(d, r), o))(d, r)
    init = jax.tree_util.tree_map(np.asarray, jax.vmap(lambda q: C.closing_init(q, o))(q0))
    rest = C.closings(d, r, init, o, lanes=(8,), rest_check=False)
    wait = np.flatnonzero(rest.status == C.AT_NUDGE)
    assert np.all(np.asarray(ok)) and wait.size >= 10
    strict = np.asarray(jax.jit(jax.vmap(lambda st, d, r: C.rest_is_strict_minimum(st.q, st.lam, d, r, o)))(rest, d, r))
    forced = jax.tree_util.tree_map(np.copy, rest)
    forced.status[wait] = C.RUNNING
    forced = C.closings(d, r, forced, o, lanes=(8,), rest_check=False)
    moved = np.max(np.abs(forced.q - rest.q), axis=1)
    same = np.all((forced.lam > 0) == (rest.lam > 0), axis=1)
    yes, no = wait[strict[wait]], wait[~strict[wait]]
    assert yes.size >= 9 and 15 in no
    assert np.all(forced.status[yes] == gd.ClosingStatus.REST) and np.all(moved[yes] < 1e-6) and np.all(same[yes])
    assert moved[15] > 1e-2 and not same[15]
    # the batched closings and the point kernel apply the same check: each rest state ends there
    ended = C.closings(d, r, init, o, lanes=(8,))
    np.testing.assert_array_equal(ended.k[yes], rest.k[yes])
    np.testing.assert_array_equal(ended.q[yes], rest.q[yes])
    assert ended.k[15] > rest.k[15]


def test_a_symmetric_closing_stays_symmetric_until_the_nudge_and_ends_on_its_side():
    """Three symmetric designs of the study grid whose closing from x = 0 meets a symmetric saddle
    (O_r = 4.2, b_r = 14, rho = 1.4; 4.6, 13, 1.6; 4.8, 12, 1.7). Every state before phase 2's
    nudge is its own mirror image bit for bit (:func:`_mirror_step`), and the grasp is on the
    nudge's side (+x): where the damped MuJoCo simulation, pushed +x, ends (the ``validate --grid``
    map of 2026-12-18, copied here: x = 0.454, 1.011, 0.784 at y = O_r), to its 0.05 tolerance.
    A design that is not its own mirror image (stops 0.40/0.35) is never made symmetric."""
    cases = [(4.2, 14.0, 1.4, None, None), (4.6, 13.0, 1.6, None, None), (4.8, 12.0, 1.7, None, None), (7.6, 8.0, 1.3, S, None)]
    simulated = [(0.454, 4.2), (1.011, 4.6), (0.784, 4.8)]
    d, r = _flat(*_design(cases))
    o = C.CompleteOptions()
    directions = [direction for direction, _ in C._stages(o)]
    steps = [jax.jit(lambda st, d, r, f=f: C._closing_step(st, d, r, o, f)) for f in directions]
    check = jax.jit(lambda st, d, r: C.after_rest_check(st, d, r, o))
    for i in range(len(cases)):
        di = jax.tree_util.tree_map(lambda f: jnp.asarray(f[i]), d)
        ri = jnp.asarray(r[i])
        st = C.closing_init(C.closing_start(di, ri, C.default_start(di, ri), o)[0], o)
        symmetric = []
        while int(st.phase) < 2 and int(st.status) in (C.RUNNING, C.AT_NUDGE):
            if int(st.status) == C.AT_NUDGE:
                st = st._replace(status=check(st, di, ri))
                continue
            st = steps[min(int(st.phase), 1)](st, di, ri)
            q = np.asarray(st.q)
            symmetric.append(q[0] == q[2] and q[1] == q[3] and q[4] == 0.0)
        if i < 3:
            assert int(st.phase) == 2 and len(symmetric) > 20 and all(symmetric)
        else:
            assert not symmetric[-1]  # the stops differ: the closing leaves x = 0 on its own
    a = C.analyze_complete(*_design(cases))
    x = np.asarray(a.position)
    np.testing.assert_allclose(x[:3], simulated, rtol=0, atol=0.05)


def test_a_closing_that_times_out_is_rerun_from_its_start_with_half_the_step():
    """Four grid designs whose closing timed out at max_step 0.05 while the step's LCP was always
    swept (:func:`_pgs`, 40 sweeps: an inexact contact force each step): two crawled for 1500 steps
    (O_r = 5.6, b_r = 14, rho = 1.2 and O_r = 5.2, b_r = 10, rho = 1.9, no stops), two cycled through
    four large-h states (O_r = 5.8, b_r = 8, rho = 1.8, no stops; O_r = 9.4, b_r = 8, rho = 1.5, stops
    0.40/0.35, a fingertip grasp). With the LCP solved exactly on its support (:func:`_lcp`) each comes
    to rest in its first run. Independent truth: the damped MuJoCo simulation of the ``validate
    --grid`` maps of 2026-12-17 (docs/figures/grid_disagreements.csv and
    grid_stops_disagreements.csv, copied here: a redrawn map lists only the disagreements), which
    holds the first two discs in ``link2 + link3 + link4 + palm``, the third in ``link2 + link4 +
    palm`` and the fourth in ``link2 + link4(tip) + palm + stop_left + stop_right``, to its 0.05
    tolerance. And a closing that reaches max_steps in a phase (started 3 steps short of it)
    starts over with the step cap halved (REFINE_LEVELS): the same end state, bit for bit, as a
    closing started at level 1, after the 3 steps of the first run."""
    cases = [(5.6, 14.0, 1.2, None, None), (5.2, 10.0, 1.9, None, None), (5.8, 8.0, 1.8, None, None), (9.4, 8.0, 1.5, (0.40, 0.35), None)]
    simulated = [(1.245841392089728, 5.5998166721725635), (0.5509197500511368, 5.1997626436884765),
                 (0.000182296235683196, 5.799765676086874), (-0.7822877421365755, 9.399920716683763)]  # MuJoCo's rest (x, y)
    d, r = _flat(*_design(cases))
    o = C.CompleteOptions()
    q0, ok = jax.vmap(lambda d, r: C.closing_start(d, r, C.default_start(d, r), o))(d, r)
    init = jax.tree_util.tree_map(np.asarray, jax.vmap(lambda q: C.closing_init(q, o))(q0))
    ended = C.closings(d, r, init, o, lanes=(8,))
    assert np.all(np.asarray(ok)) and np.all(ended.status == gd.ClosingStatus.REST)
    assert np.all(ended.level == 0) and np.all(ended.k < o.max_steps)
    for i, (x, y) in enumerate(simulated):
        assert np.hypot(ended.q[i, 4] - x, ended.q[i, 5] - y) < 0.05
    short = jax.tree_util.tree_map(np.copy, init)
    short.k_phase[:] = o.max_steps - 3
    timed_out = C.closings(d, r, short, o, lanes=(8,))
    half = jax.tree_util.tree_map(np.copy, init)
    half.level[:], half.h[:] = 1, o.max_step / 2
    rerun = C.closings(d, r, half, o, lanes=(8,))
    assert np.all(timed_out.level == 1) and np.all(rerun.status == gd.ClosingStatus.REST)
    np.testing.assert_array_equal(timed_out.q, rerun.q)
    np.testing.assert_array_equal(timed_out.k, rerun.k + 3)
    np.testing.assert_array_equal(timed_out.status, rerun.status)


def test_batch_equals_point_kernel(batch):
    """analyze_complete (pools, seeded slots only) against the per-point kernel under jit."""
    a, _, design, radius = batch
    d, r = _flat(design, radius)
    study = gd.analyze(design, radius).equilibria
    k = jax.jit(jax.vmap(lambda d, r, s, st: C.analyze_complete_point(d, r, s, C.CompleteOptions(), st)))
    # the point kernel's study seeds padded like the batch's (17 slots), so both see the same candidates
    pad = a.equilibria.q.shape[1] - 1 - study.position.shape[1]
    study = jax.tree_util.tree_map(lambda x: np.concatenate([np.asarray(x), np.zeros((x.shape[0], pad) + x.shape[2:], x.dtype)], axis=1), study)
    study = study._replace(status=np.where(np.arange(study.status.shape[1]) < study.status.shape[1] - pad, study.status, gd.CandidateStatus.EMPTY).astype(study.status.dtype))
    p = jax.tree_util.tree_map(np.asarray, k(d, r, a.start, study))
    # best: the lowest-V stable slot; several slots can find the same equilibrium, and then which
    # of them is "best" is a tie decided by rounding: compare the equilibria they point to
    rows = np.arange(len(CASES))
    assert np.array_equal(a.best >= 0, p.best >= 0)
    np.testing.assert_allclose(a.equilibria.q[rows, a.best], p.equilibria.q[rows, p.best], atol=1e-9)
    # a closing's last step, where |dq| falls below its 1e-8 rest threshold, can come a step apart in
    # two compiled programs (here the batch's 64-lane bursts against the point kernel's loop, at the
    # suite's -O0): their rounding differs by ~1e-16 in steps of ~1e-8. Only at rest, and the
    # polished end points below agree to 1e-9
    at_rest = a.closing_status == gd.ClosingStatus.REST
    assert np.all(np.abs(a.closing_steps - p.closing_steps) <= at_rest) and np.mean(a.closing_steps == p.closing_steps) > 0.9
    for (path, x), y in zip(jax.tree_util.tree_flatten_with_path(a._replace(best=p.best, closing_steps=p.closing_steps))[0], jax.tree_util.tree_leaves(p)):
        name = jax.tree_util.keystr(path)
        if np.issubdtype(x.dtype, np.floating):
            np.testing.assert_allclose(x, y, rtol=1e-9, atol=1e-9, err_msg=name)
        else:
            np.testing.assert_array_equal(x, y, err_msg=name)


def test_liftoff_case_is_a_three_contact_grasp(batch):
    """O_r = 7.6, b_r = 8, rho = 1.3, no stops: palm + both distal links, proximal links off the disc."""
    a, s, _, _ = batch
    i, r, b, rho, l1 = 1, 7.6, 8.0, 1.3, 12.0
    assert gd.OUTCOMES[int(s.outcome[i])] == "failed"  # the study's criterion
    assert gd.COMPLETE_OUTCOMES[int(a.outcome[i])] == "other_grasp" and a.converged[i]
    assert C.contact_mode(a.active[i], a.ends[i]) == "link2 + link4 + palm"
    assert a.stability_margin[i] > 1e-3
    f = a.link_forces[i]
    assert f[0] == 0 and f[2] == 0 and f[1] > 0.05 and f[3] > 0.05 and a.palm_force[i] > 0.05
    x, y = a.position[i]
    th1, th2, th3, th4 = a.theta[i]
    assert abs(x) < 1e-9 and abs(y - r) < 1e-12
    # independent geometry: the proximal links are clear of the disc, the distal ones tangent
    p = np.array([x, y])
    j1 = np.array([-b / 2, 0.0])
    u1 = np.array([-math.cos(th1), math.sin(th1)])
    j2 = j1 + l1 * u1
    u2 = np.array([-math.cos(th1 + th2), math.sin(th1 + th2)])
    n2 = np.array([math.sin(th1 + th2), math.cos(th1 + th2)])
    c1 = (p - j1) @ u1
    assert 0 < c1 < l1 and np.linalg.norm(p - j1 - c1 * u1) > r + 0.5 + 0.1
    c2 = (p - j2) @ u2
    assert 0 < c2 < 12.0 and abs((p - j2) @ n2 - (r + 0.5)) < 1e-9
    # statics with f_a = 0 (docs/validation.md): f_b = rho / c2 and f_b (c2 + l1 cos th2) = 1
    assert abs(f[1] - rho / c2) < 1e-9
    assert abs(math.cos(th2) - c2 * (1 - rho) / (rho * l1)) < 1e-9
    # the disc's balance: the palm carries the distal links' push, y components
    n4 = np.array([-math.sin(th3 + th4), math.cos(th3 + th4)])
    np.testing.assert_allclose(f[1] * n2 + f[3] * n4 + np.array([0.0, a.palm_force[i]]), 0.0, atol=1e-10)


def test_mirror_symmetry(batch):
    """Mirror-image starts end in mirror-image grasps."""
    a, _, _, _ = batch
    i, j = 2, 3
    assert a.outcome[i] == a.outcome[j] and a.outcome[i] != gd.OUTCOMES.index("failed")
    perm = [2, 3, 0, 1]
    np.testing.assert_allclose(a.theta[j], a.theta[i][perm], atol=1e-7)
    np.testing.assert_allclose(a.position[j], a.position[i] * np.array([-1, 1]), atol=1e-7)
    np.testing.assert_allclose(a.link_forces[j], a.link_forces[i][perm], atol=1e-7)
    np.testing.assert_allclose(a.palm_force[j], a.palm_force[i], atol=1e-7)


def test_kkt_residual_with_reported_multipliers(batch):
    """grad V = sum_j lambda_j grad g_j in 6-D: at every stable equilibrium reported, and at the
    study's equilibria with the study's own forces (the 6-D form of F = -grad V)."""
    a, s, design, radius = batch
    d, _, _ = broadcast_inputs(design, radius)
    res = jax.jit(jax.vmap(C.kkt_residual, in_axes=(0, 0, 0, 0)))
    eq = a.equilibria
    flat = lambda x: x.reshape((-1,) + x.shape[2:])  # noqa: E731
    k = eq.q.shape[1]
    dd = gd.Design(*(jnp.repeat(f, k) for f in d))
    rr = np.repeat(radius, k)
    r = np.asarray(res(flat(eq.q), flat(eq.multipliers), dd, rr))
    assert np.flatnonzero(flat(eq.stable)).size >= 16
    assert np.max(np.abs(r[flat(eq.stable)])) < 1e-10
    # the study's equilibria: multipliers = (contact forces, palm force, stop torques)
    seq = s.equilibria
    k = seq.position.shape[1]
    dd = gd.Design(*(jnp.repeat(f, k) for f in d))
    rr = np.repeat(radius, k)
    ok = flat(seq.unique)
    q = np.concatenate([flat(seq.theta), flat(seq.position)], axis=1)
    lam = np.concatenate([flat(seq.contact_forces), flat(seq.palm_force)[:, None], flat(seq.stop_torques)], axis=1)
    r = np.asarray(res(np.where(ok[:, None], q, 1.0), np.where(ok[:, None], lam, 0.0), dd, rr))
    assert ok.sum() >= 10 and np.max(np.abs(r[ok])) < 1e-10


def test_constraint_gradients_match_finite_differences_and_are_finite_at_singular_points():
    d = normalize(gd.Design(base=8.0, rho=1.3, stop_left=0.4, stop_right=0.35))
    r = jnp.asarray(7.6)
    opts = C.CompleteOptions(finger_contact=True)
    g = lambda q: C.constraints(q, d, r, opts)[0]  # noqa: E731
    jac = jax.jit(jax.jacfwd(g))
    q = jnp.array([0.7, 1.7, 0.6, 1.9, 0.3, 9.0])
    h = 1e-6
    fd = np.stack([(np.asarray(g(q + h * e)) - np.asarray(g(q - h * e))) / (2 * h) for e in np.eye(6)], axis=1)
    np.testing.assert_allclose(np.asarray(jac(q)), fd, rtol=1e-4, atol=1e-7)
    # the disc centre exactly on the left distal joint (zero distance to links 1 and 2) and
    # exactly at the left fingertip (zero distance, a segment end): values and gradients finite
    starts, ends = C.link_segments(q, d)
    for point in (starts[1], ends[1], starts[0]):
        qq = q.at[4:].set(point)
        assert np.all(np.isfinite(np.asarray(jac(qq))))
    # the finger-finger distance of crossing links, and the NaN-free segment distance at a joint
    qq = jnp.array([1.2, 0.0, 1.2, 0.0, 0.0, 20.0])
    assert np.all(np.isfinite(np.asarray(jac(qq))))


@pytest.mark.parametrize("finger_contact", [False, True])
def test_constraint_derivatives_match_finite_differences(finger_contact):
    """The evaluation's constraint derivatives (g, its Jacobian, every constraint's Hessian: in
    closed form without finger contact, by nested forward mode with it) against central
    differences of ``constraints`` and of its Jacobian."""
    d = normalize(gd.Design(base=8.0, rho=1.3, stop_left=0.4, stop_right=0.35))
    r = jnp.asarray(7.6)
    opts = C.CompleteOptions(finger_contact=finger_contact)
    g = lambda q: C.constraints(q, d, r, opts)[0]  # noqa: E731
    derivs = jax.jit(lambda q: C.constraint_derivatives(q, d, r, opts))
    jac = jax.jit(jax.jacfwd(g))
    h = 1e-5
    for q in (jnp.array([0.7, 1.7, 0.6, 1.9, 0.3, 9.0]), jnp.array([0.35, 0.9, 0.5, 1.1, -1.2, 14.0])):
        cd = derivs(q)
        np.testing.assert_allclose(np.asarray(cd.g), np.asarray(g(q)), rtol=1e-12, atol=1e-12)
        assert np.array_equal(np.asarray(cd.present), np.asarray(C.constraints(q, d, r, opts)[1]))
        np.testing.assert_allclose(np.asarray(cd.jac), _fd_jacobian(g, q, h), rtol=1e-5, atol=1e-7)
        # Hessian of each g_j: central differences of the Jacobian, (m, 6, 6)
        fd_hess = _fd_jacobian(jac, q, h)
        np.testing.assert_allclose(np.asarray(cd.hess), fd_hess, rtol=1e-4, atol=1e-6)
        lam = jnp.linspace(0.1, 1.0, cd.g.shape[0])
        h_l = np.einsum("j,jkl->kl", np.asarray(lam), fd_hess)
        np.testing.assert_allclose(np.asarray(C.weighted_hessian(lam, cd)), h_l, rtol=1e-4, atol=1e-6)


@pytest.mark.parametrize("finger_contact", [False, True])
def test_assembled_kkt_jacobian_matches_finite_differences(finger_contact):
    """The Newton solves' KKT Jacobian, assembled from the constraints' derivatives, against
    central differences of the KKT system itself; its value, and the line search's trial values
    (:func:`_kkt_trial`), are the system's value."""
    d = normalize(gd.Design(base=8.0, rho=1.3, stop_left=0.4, stop_right=NO_STOP))  # one stop absent
    r = jnp.asarray(7.6)
    opts = C.CompleteOptions(finger_contact=finger_contact)
    m = 11 if finger_contact else 7
    rng = np.random.default_rng(3)
    assembled = jax.jit(jax.vmap(lambda z, a: C._kkt_and_jacobian(z, a, d, r, opts)))
    kkt = jax.jit(jax.vmap(lambda z, a: C._kkt_system(z, a, d, r, opts)))
    k, n, h = 3, 6 + m, 1e-6
    z = np.concatenate([np.array([0.7, 1.7, 0.6, 1.9, 0.3, 9.0]) + rng.uniform(-0.2, 0.2, (k, 6)), rng.uniform(-1, 2, (k, m))], axis=1)
    active = rng.uniform(size=(k, m)) < 0.6
    value, jac = (np.asarray(x) for x in assembled(jnp.asarray(z), jnp.asarray(active)))
    # every point and every +-h e_i in one batched call: (k, 1 + 2n) evaluations
    pts = np.concatenate([z[:, None], z[:, None] + h * np.eye(n)[None], z[:, None] - h * np.eye(n)[None]], axis=1)
    vals = np.asarray(kkt(jnp.asarray(pts.reshape(-1, n)), jnp.asarray(np.repeat(active, 1 + 2 * n, axis=0)))).reshape(k, 1 + 2 * n, n)
    np.testing.assert_allclose(value, vals[:, 0], rtol=1e-12, atol=1e-12)
    # the line search's trial values (closed-form Jacobian without finger contact) at every point
    trial = jax.jit(jax.vmap(lambda z, a: C._kkt_trial(z, a, d, r, opts)))
    tried = np.asarray(trial(jnp.asarray(pts.reshape(-1, n)), jnp.asarray(np.repeat(active, 1 + 2 * n, axis=0)))).reshape(vals.shape)
    np.testing.assert_allclose(tried, vals, rtol=1e-12, atol=1e-12)
    fd = np.swapaxes((vals[:, 1 : 1 + n] - vals[:, 1 + n :]) / (2 * h), 1, 2)
    np.testing.assert_allclose(jac, fd, rtol=1e-5, atol=1e-6)


def test_closed_form_link_derivatives_equal_forward_mode():
    """The closed-form g, Jacobian and Hessians of the disc-link constraints (the closing's, and in
    :func:`constraint_derivatives` the evaluation's) against nested forward mode over
    :func:`constraints`, on random poses and asymmetric fingers that put
    the disc's closest point inside each link and clipped at both of its ends."""
    rng = np.random.default_rng(11)
    k = 400
    d = normalize(gd.Design(base=rng.uniform(2, 14, k), rho=1.2, l1=rng.uniform(8, 14, k), l2=rng.uniform(6, 14, k),
                            l1_right=rng.uniform(8, 14, k), l2_right=rng.uniform(6, 14, k), thickness=0.5))
    d = jax.tree_util.tree_map(lambda a: jnp.broadcast_to(jnp.asarray(a), (k,)), d)
    r = jnp.asarray(rng.uniform(4, 12, k))
    q = jnp.asarray(np.column_stack([rng.uniform(-0.5, 2.5, (k, 4)), rng.uniform(-15, 15, k), rng.uniform(-5, 30, k)]))
    opts = C.CompleteOptions()
    ref = jax.jit(jax.vmap(lambda q, d, r: C.forward_constraint_derivatives(q, d, r, opts)))(q, d, r)
    g, jac, hess = jax.jit(jax.vmap(C._link_distance_derivatives))(q, d, r)
    # the evaluation's route (the links' closed forms, the palm and stops linear) against the same
    full = jax.jit(jax.vmap(lambda q, d, r: C.constraint_derivatives(q, d, r, opts)))(q, d, r)
    np.testing.assert_array_equal(np.asarray(full.g), np.asarray(ref.g))
    np.testing.assert_array_equal(np.asarray(full.present), np.asarray(ref.present))
    np.testing.assert_allclose(np.asarray(full.jac), np.asarray(ref.jac), rtol=0, atol=1e-12)
    assert np.max(np.abs(np.asarray(full.hess) - np.asarray(ref.hess)) / (1 + np.max(np.abs(np.asarray(ref.hess)), axis=(2, 3), keepdims=True))) < 1e-12
    np.testing.assert_array_equal(np.asarray(g), np.asarray(ref.g[:, :4]))  # the same operations
    np.testing.assert_allclose(np.asarray(jac), np.asarray(ref.jac[:, :4]), rtol=0, atol=1e-12)
    scale = 1 + np.max(np.abs(np.asarray(ref.hess[:, :4])), axis=(2, 3), keepdims=True)
    assert np.max(np.abs(np.asarray(hess) - np.asarray(ref.hess[:, :4])) / scale) < 1e-12
    # the sample covers the three branches of the closest point
    starts, ends = jax.vmap(C.link_segments)(q, d)
    e = np.asarray(ends - starts)
    s = np.einsum("nji,nji->nj", np.asarray(q[:, None, 4:] - starts), e) / np.einsum("nji,nji->nj", e, e)
    assert np.sum(s < 0) > 50 and np.sum((s > 0) & (s < 1)) > 50 and np.sum(s > 1) > 50


@pytest.mark.parametrize("finger_contact", [False, True])
def test_free_flight_bound_holds_along_every_step(finger_contact):
    """The closing's longer steps rest on g_j(q + t dq) >= g_j(q) - t sum_k L_jk |dq_k| for every
    nonlinear constraint (links, finger pairs) and t in [0, 1]: checked on random poses and
    steps of up to 0.5 rad or r1 by evaluating the constraints along each step."""
    d = normalize(gd.Design(base=6.0, rho=1.1, l1=10.0, l2=14.0, l1_right=12.0, l2_right=9.0))
    r = jnp.asarray(6.0)
    opts = C.CompleteOptions(finger_contact=finger_contact)
    lev = np.asarray(C._lever_bounds(d, opts))
    g = jax.jit(jax.vmap(lambda q: C.constraints(q, d, r, opts)[0]))
    nonlinear = np.r_[np.ones(4, bool), np.zeros(3, bool), np.ones(4 if finger_contact else 0, bool)]
    rng = np.random.default_rng(5)
    ts = np.linspace(0.0, 1.0, 41)
    worst = np.inf
    for _ in range(200):
        q = np.concatenate([rng.uniform(-0.5, 2.5, 4), [rng.uniform(-6, 6), rng.uniform(2, 24)]])
        dq = rng.uniform(-1, 1, 6) * 0.5 * rng.uniform(0.01, 1.0)
        path = np.asarray(g(jnp.asarray(q[None] + ts[:, None] * dq[None])))
        bound = path[0][None] - ts[:, None] * (lev @ np.abs(dq))[None]
        worst = min(worst, float(np.min((path - bound)[:, nonlinear])))
    assert worst >= -1e-12


@pytest.mark.deep  # compiles the closing loop twice more (free flight on and off)
def test_free_flight_ends_each_closing_where_the_fixed_step_closing_ends(batch):
    """Longer steps where no contact is within reach (the default) against the closing that caps
    every step at max_step: the same end state, in fewer steps. With springs the free path
    bends, and the long steps follow it less closely: those cases check the end state only."""
    _, _, design, radius = batch
    d, r = _flat(design, radius)
    sprung = d._replace(k_a=np.full_like(r, 0.05), k_b=np.full_like(r, 0.08))
    for dd, check_steps in ((d, True), (sprung, False)):
        ends = {}
        for ff in (False, True):
            o = C.CompleteOptions(free_flight=ff)
            ends[ff] = jax.tree_util.tree_map(np.asarray, jax.jit(jax.vmap(lambda d, r: C.closing(d, r, C.default_start(d, r), o)))(dd, r))
        (q0, l0, k0, s0), (q1, l1, k1, s1) = ends[False], ends[True]
        np.testing.assert_array_equal(s1, s0)
        rest = s0 == 0
        assert rest.sum() >= 12
        np.testing.assert_allclose(q1[rest], q0[rest], rtol=0, atol=1e-6)
        if check_steps:
            assert k1.sum() < 0.9 * k0.sum() and np.all(k1 <= k0)


@pytest.mark.slow
def test_implicit_gradient_of_the_liftoff_grasp(batch):
    """d(theta)/d(rho) of the polished grasp by implicit differentiation vs central differences."""
    a, _, _, _ = batch
    i = 1
    q, lam, active = a.equilibria.q[i, 0], a.equilibria.multipliers[i, 0], a.equilibria.active[i, 0]

    def theta(rho):
        d = normalize(gd.Design(base=8.0, rho=rho))
        return C.solve_from(q, lam, active, d, jnp.asarray(7.6)).theta

    @jax.jit
    def both(rho):
        h = 1e-5
        return jax.jacfwd(theta)(rho), (theta(rho + h) - theta(rho - h)) / (2 * h)

    ad, fd = both(jnp.asarray(1.3))
    assert np.all(np.isfinite(np.asarray(ad))) and np.max(np.abs(np.asarray(ad))) > 1e-2
    np.testing.assert_allclose(np.asarray(ad), np.asarray(fd), rtol=1e-4, atol=1e-7)


@pytest.mark.deep  # the complete model's objective program (value and jacfwd), shared only with the next test
def test_optimize_complete_stiffness_value_and_gradient():
    """``optimize --model complete``: the objective is the closing's grasp Q_k (as ``analyze_complete``
    reports it) and its implicit gradient matches central differences of that Q_k."""
    from gripdesign._optimize import optimize

    res = optimize("stiffness", ("rho",), {"rho": (1.0, 1.6)}, design=gd.Design(base=8.0), radii=(7.6,), init=[[1.3]], steps=0, model="complete")
    q_k = lambda rho: float(C.analyze_complete(gd.Design(base=8.0, rho=rho), 7.6).Q_k)  # noqa: E731
    assert res.model == "complete"
    np.testing.assert_allclose(res.value, q_k(1.3), rtol=1e-9)
    h = 1e-4
    np.testing.assert_allclose(res.gradient["rho"], (q_k(1.3 + h) - q_k(1.3 - h)) / (2 * h), rtol=1e-4)


def test_optimize_complete_rejects_an_objective_it_lacks(capsys):
    rc = main(["optimize", "--objective", "grasp-range", "--vary", "rho", "--model", "complete"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "invalid model" in err[0] and "max-radius, stiffness, holding, immobilized-range" in err[0]


@pytest.mark.deep
def test_optimize_complete_holding_and_immobilized_range_against_finite_differences():
    """``holding`` (H_min of a lifted-link immobilized grasp) and ``immobilized-range`` (sum of
    dr sigma(m/tau) over a radius grid, m = H_min where immobilized, minus the open stop's slack
    where only held) in the complete model: values as ``analyze_complete`` reports them, and
    their implicit gradients against central differences of those reports."""
    from gripdesign._optimize import optimize

    box = {"rho": (1.0, 1.8), "base": (5.0, 12.0)}
    h = 1e-5

    def central(f, x):
        return [(f(*(x[:k] + [x[k] + h] + x[k + 1:])) - f(*(x[:k] + [x[k] - h] + x[k + 1:]))) / (2 * h) for k in range(len(x))]

    def holding(rho, b):
        return float(C.analyze_complete(gd.Design(base=b, rho=rho, stop_left=S[0], stop_right=S[1]), 9.75).holding_force[3])

    res = optimize("holding", ("rho", "base"), box, design=gd.Design(base=10.76, stop_left=S[0], stop_right=S[1]), radii=(9.75,), init=[[1.38, 10.76]], steps=0, model="complete")
    assert holding(1.38, 10.76) > 0.01
    np.testing.assert_allclose(res.value, holding(1.38, 10.76), rtol=1e-9)
    np.testing.assert_allclose([res.gradient["rho"], res.gradient["base"]], central(holding, [1.38, 10.76]), rtol=1e-5)

    radii = np.linspace(8.5, 10.0, 4)

    def imm_range(rho, b, tau=0.01):
        a = jax.tree_util.tree_map(np.asarray, C.analyze_complete(gd.Design(base=b, rho=rho, stop_left=S[0], stop_right=S[1]), radii))
        held = a.outcome != gd.Outcome.FAILED
        slack = np.maximum(a.theta[:, 0] - S[0], a.theta[:, 2] - S[1])
        m = np.where(a.immobilized, a.holding_force[:, 3], np.where(held, -slack - 1e-3, -1.0))
        return 0.5 * np.sum(1 / (1 + np.exp(-m / tau)))

    res = optimize("immobilized-range", ("rho", "base"), box, design=gd.Design(base=6.67, stop_left=S[0], stop_right=S[1]), range_radii=(8.5, 10.0, 4),
                   init=[[1.35, 6.67]], steps=0, model="complete")
    np.testing.assert_allclose(res.value, imm_range(1.35, 6.67), rtol=1e-9)
    g = central(imm_range, [1.35, 6.67])
    assert min(abs(v) for v in g) > 0.05
    np.testing.assert_allclose([res.gradient["rho"], res.gradient["base"]], g, rtol=1e-5)


def test_cli_complete_json_and_errors(capsys):
    rc = main(["analyze", "--radius", "7.6", "--base", "8", "--rho", "1.3", "--model", "complete", "--json"])
    assert rc == 0
    d = json.loads(capsys.readouterr().out)
    assert d["model"] == "complete" and d["outcome"] == "other_grasp"
    assert d["contact_mode"] == "link2 + link4 + palm" and d["tips"] == [False] * 4
    assert d["link_forces"]["link1"] == 0 and d["link_forces"]["link2"] > 0.05
    assert d["closing"]["status"] == "rest" and d["converged"]
    rc = main(["analyze", "--radius", "7.6", "--base", "8", "--rho", "1.3", "--model", "complete", "--start", "0", "3"])
    assert rc == 2 and "invalid start" in capsys.readouterr().err
    rc = main(["analyze", "--radius", "7.6", "--base", "8", "--rho", "1.3", "--start", "0", "9"])
    assert rc == 2 and "--start" in capsys.readouterr().err
    # the study's JSON gains contact_mode and link_forces too
    rc = main(["analyze", "--radius", "10", "--base", "6", "--rho", "1", "--json"])
    d = json.loads(capsys.readouterr().out)
    assert d["contact_mode"] == "link1 + link2 + link3 + link4" and abs(d["link_forces"]["link2"] - 0.0914) < 1e-4


def test_sweep_complete_columns(tmp_path):
    from gripdesign._sweep import grasp_range, sweep

    df = sweep([7.6, 10.0], [8.0], [1.3], model="complete", out=tmp_path / "c.parquet", progress=False)
    assert df["outcome"].astype(str).iloc[0] == "other_grasp" and len(df) == 2
    assert df["contact_mode"].iloc[0] == "link2 + link4 + palm"
    assert {"f1", "f2", "tip2", "tip4", "any_stable", "closing_status"} <= set(df.columns)
    from gripdesign._sweep import INPUT_COLUMNS

    assert list(df.columns) == list(INPUT_COLUMNS) + list(gd.COMPLETE.columns)  # the model's declared order
    assert grasp_range(df)["max_radius"].iloc[0] >= 7.6
    with pytest.raises(ValueError, match="model"):
        sweep([7.6], [8.0], [1.3], model="nope")


def test_validation_complete_model_agrees_on_liftoff_case():
    pytest.importorskip("mujoco")
    from gripdesign import _validate as val

    case = dict(radius=7.6, base=8.0, rho=1.3, stop_left=None, stop_right=None)
    model = val.model_results([case], "complete")[0]
    assert model["outcome"] == "other_grasp" and model["contact_mode"] == "link2 + link4 + palm"
    rec = val.compare_case(case, model)
    assert rec["agree"], rec["explanation"]
    assert rec["position_error"] < 2e-3 and rec["angle_error"] < 2e-3


# (radius, base, rho) with stops S: lifted-link grasps that are immobilized (the first three) or
# not (the next two: a disc free to roll between the distal links), and a study-like vertex
HOLD_CASES = [(9.75, 10.76, 1.38), (7.6, 7.4, 1.69), (10.3, 6.67, 1.35), (11.43, 10.06, 1.07), (11.87, 2.49, 1.47), (7.17, 2.4, 1.62)]


def _fd_jacobian(f, q, h=1e-6):
    return np.stack([(np.asarray(f(q + h * e)) - np.asarray(f(q - h * e))) / (2 * h) for e in np.eye(6)], axis=-1)


def _lp_holding(grads, dv, d):
    """Largest s for which lambda >= 0 balances grad V = G lambda + E s d (q fixed): a linear program."""
    from scipy.optimize import linprog

    k = grads.shape[1]
    a_eq = np.concatenate([grads, np.concatenate([np.zeros(4), d])[:, None]], axis=1)
    res = linprog(np.r_[np.zeros(k), -1.0], A_eq=a_eq, b_eq=dv, bounds=[(0, None)] * k + [(0, 1e3)], method="highs")
    assert res.status == 0
    return res.x[-1]


@pytest.mark.parametrize("n, k", [(13, 2), (6, 1)])
def test_gauss_solve_equals_lapack_and_flags_singular_systems(n, k):
    """The evaluation's LAPACK-free elimination (a fori_loop) against numpy's LAPACK solve, on 64
    random systems of the evaluation's sizes (13: 6 + 7 KKT rows, 2 right-hand sides) with rows
    permuted so that pivoting is needed; a singular system gives non-finite values, not numbers."""
    rng = np.random.default_rng(n)
    m = rng.normal(size=(64, n, n)) + 3 * np.eye(n)
    m = m[:, rng.permutation(n)]  # the large diagonal moved off it: partial pivoting must find it
    b = rng.normal(size=(64, n, k))
    got = np.asarray(jax.jit(jax.vmap(C._gauss_solve))(m, b))
    np.testing.assert_allclose(got, np.linalg.solve(m, b), rtol=1e-10, atol=1e-12)
    singular = m[0].copy()
    singular[1] = singular[0]
    assert not np.all(np.isfinite(np.asarray(C._gauss_solve(jnp.asarray(singular), jnp.asarray(b[0])))))


def test_holding_forces_of_liftoff_grasps_against_a_linear_program():
    """H(d) of the complete model against its definition solved as an LP (the constraints' gradients
    by forward mode, scipy's HiGHS): immobilized exactly where every direction holds a load, H for +x, -x, +y, and
    H_min against the minimum over 180 directions."""
    design = gd.Design(base=np.array([c[1] for c in HOLD_CASES]), rho=np.array([c[2] for c in HOLD_CASES]), stop_left=S[0], stop_right=S[1])
    radius = np.array([c[0] for c in HOLD_CASES])
    a = jax.tree_util.tree_map(np.asarray, C.analyze_complete(design, radius))
    assert list(a.immobilized) == [True, True, True, False, False, True]
    assert np.all(a.outcome != gd.COMPLETE_OUTCOMES.index("failed"))
    lifted = [not a.active[i, :4].all() for i in range(len(HOLD_CASES))]
    assert lifted == [True, True, True, True, True, False]
    phis = np.linspace(0, 2 * np.pi, 181)[:-1]
    for i, (r, b, rho) in enumerate(HOLD_CASES):
        d = normalize(gd.Design(base=b, rho=rho, stop_left=S[0], stop_right=S[1]))
        q = np.concatenate([a.theta[i], a.position[i]])
        # the gradients of the constraints and V by forward mode: central differences (error ~4e-10)
        # made the LP infeasible where no load is held in a direction (s = 0 on the boundary): on
        # O_r = 11.87, b_r = 2.49, rho = 1.47 the balance's 6 x 6 system (condition 6e4) then asks
        # for s = -1.5e-7, and whether it did turned on the last digit of q
        grads = np.asarray(jax.jacfwd(lambda w: C.constraints(w, d, jnp.asarray(r))[0])(jnp.asarray(q)))[a.active[i]].T
        dv = np.asarray(jax.grad(C.potential_q)(jnp.asarray(q), d))
        h_min = min(_lp_holding(grads, dv, np.array([math.cos(p), math.sin(p)])) for p in phis)
        if not a.immobilized[i]:
            assert h_min < 1e-6 and np.all(a.holding_force[i] == 0)
            continue
        h = [_lp_holding(grads, dv, np.array(v, float)) for v in ((1, 0), (-1, 0), (0, 1))]
        np.testing.assert_allclose(a.holding_force[i, :3], h, rtol=1e-6)
        # the sampled minimum is at least the exact one, and within the sampling's step of it
        assert a.holding_force[i, 3] * (1 - 1e-6) <= h_min <= a.holding_force[i, 3] * 1.01


@pytest.mark.deep  # 16 bisections of the whole closing at rho -+ h
def test_complete_max_radius_gradient_against_finite_differences_of_the_search():
    """``max-radius`` in the complete model: r* is the first radius the closing no longer holds.
    Where r* ends the grasp's branch (b_r = 8.34, rho = 0.51: a sign margin reaches zero) the
    implicit gradient matches central differences of the whole search; where the closing's path
    sets r* (b_r = 8, rho = 1.3: above r* a finger wraps over the disc while the grasp's branch
    goes on) the finite-difference fallback of the bracket matches them too."""
    from gripdesign._optimize import RadiusSearch, model_max_radius

    search = RadiusSearch(n_scan=27)
    design = normalize(gd.Design(base=np.array([8.34, 8.0]), rho=np.array([0.51, 1.3])))
    v, g, found, smooth = model_max_radius(design, search, "complete", fd_fields=("rho",))
    assert list(found) == [True, True] and list(smooth) == [True, False]
    # the reference: plain bisection of "analyze_complete holds" at rho -+ h, from r* -+ 0.05
    h, v = 1e-3, np.asarray(v)
    rho = np.array([0.51, 0.51, 1.3, 1.3]) + np.array([h, -h, h, -h])
    lo, hi = np.repeat(v, 2) - 0.05, np.repeat(v, 2) + 0.05
    designs = gd.Design(base=np.array([8.34, 8.34, 8.0, 8.0]), rho=rho)
    ends = np.asarray(C.analyze_complete(designs, np.stack([lo, hi])).outcome) != gd.Outcome.FAILED
    assert ends[0].all() and not ends[1].any()
    # 16 halvings: lo to 0.1 / 2**16 = 1.5e-6, so each difference quotient to 1.5e-3, eight times below
    # the tolerance (2e-3 of |dr*/drho| = 8.9 and 6.2); every halving is a 0.4 s pipeline call at -O0
    for _ in range(16):
        mid = 0.5 * (lo + hi)
        ok = np.asarray(C.analyze_complete(designs, mid).outcome) != gd.Outcome.FAILED
        lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
    fd = (lo[0::2] - lo[1::2]) / (2 * h)
    np.testing.assert_allclose(np.asarray(g.rho), fd, rtol=2e-3)


def test_positive_part_2x2_equals_the_eigendecomposition():
    """The hold step's closed-form [M]_+ of a symmetric 2 x 2 matrix against numpy's eigh (clipped
    eigenvalues), on random matrices and on the edges: a zero, a diagonal one with mixed signs,
    equal eigenvalues of either sign, a singular one."""
    rng = np.random.default_rng(3)
    mats = [rng.normal(size=(2, 2)) * 10.0 ** rng.uniform(-3, 3) for _ in range(300)]
    mats = [m + m.T for m in mats] + [np.zeros((2, 2)), np.diag([-1.0, 2.0]), np.diag([3.0, 3.0]), np.diag([-3.0, -3.0]), np.array([[1.0, 1.0], [1.0, 1.0]])]
    a, b, c = (jnp.asarray([m[i, j] for m in mats]) for i, j in ((0, 0), (0, 1), (1, 1)))
    pa, pb, pc = (np.asarray(x) for x in jax.jit(C._positive_part_2x2)(a, b, c))
    for m, got in zip(mats, np.stack([np.stack([pa, pb], -1), np.stack([pb, pc], -1)], 1)):
        w, u = np.linalg.eigh(m)
        np.testing.assert_allclose(got, (u * np.maximum(w, 0.0)) @ u.T, rtol=0, atol=1e-13 * (1 + np.abs(m).max()))


def _lcp_by_enumeration(a, b):
    """The solution of the LCP w = a lam + b >= 0, lam >= 0, w.lam = 0 (a positive definite: unique)
    by trying every support."""
    import itertools

    m = len(b)
    for k in range(m + 1):
        for sup in itertools.combinations(range(m), k):
            lam = np.zeros(m)
            if k:
                lam[list(sup)] = np.linalg.solve(a[np.ix_(sup, sup)], -b[list(sup)])
            w = a @ lam + b
            if np.all(lam >= -1e-12) and np.all(np.delete(w, list(sup)) >= -1e-12):
                return lam
    raise AssertionError("no solution")


@pytest.mark.parametrize("dtype", [jnp.float64, jnp.float32])
def test_cholesky_solve_matches_lapack_and_flags_indefinite_matrices(dtype):
    """The closing's small solves (:func:`_cholesky_solve`, written on scalars) against numpy's
    float64 LAPACK solve of the same (rounded) systems: 200 random positive definite ones of each
    of the step's sizes (6 x 6 with 8 right-hand sides, over 6 decades of conditioning, as h
    grows; 3 x 3 and 7 x 7 with one), batched and alone, within the backward-stable bound
    100 cond(m) eps. An indefinite or singular matrix gives non-finite values, not a number."""
    rng = np.random.default_rng(5)
    eps = np.finfo(dtype).eps
    for n, k in [(6, 8), (3, 1), (7, 1)]:
        root = rng.normal(size=(200, n, n))
        m = (root @ np.swapaxes(root, 1, 2) + np.logspace(-6, 0, 200)[:, None, None] * np.eye(n)).astype(dtype)
        b = rng.normal(size=(200, n, k)).astype(dtype)
        want = np.linalg.solve(m.astype(float), b.astype(float))
        bound = 100 * np.linalg.cond(m.astype(float)) * eps
        got = np.asarray(jax.jit(jax.vmap(C._cholesky_solve))(m, b), float)
        err = np.max(np.abs(got - want), axis=(1, 2)) / np.max(np.abs(want), axis=(1, 2))
        assert np.all(err <= bound)
        alone = np.asarray(C._cholesky_solve(jnp.asarray(m[0]), jnp.asarray(b[0])), float)
        assert np.max(np.abs(alone - want[0])) / np.max(np.abs(want[0])) <= bound[0]
    for bad in (np.diag([1.0, -1.0, 2.0]), np.zeros((3, 3)), np.ones((3, 3))):  # indefinite, zero, singular
        assert not np.all(np.isfinite(np.asarray(C._cholesky_solve(jnp.asarray(bad, dtype), jnp.ones((3, 1), dtype)))))


def test_lcp_takes_the_last_support_where_it_solves_the_lcp_else_sweeps():
    """:func:`_lcp` (the closing step's contact LCP) against the LCP solved by enumerating its
    supports, on 60 random positive definite ones of 5 rows. From the solution's own support the
    support solve is the answer (:func:`_warm_lcp`), equal to :func:`_pgs`'s (to rounding) wherever
    the sweeps end on that support. From a wrong support it is not, and the sweeps find the answer: vmapped,
    through the batching rule's gathered lanes (4 at a time for 60), equal to the point function
    lane by lane, also where half the lanes start right. And with a row left out (``ok``)."""
    rng = np.random.default_rng(11)
    a_s, b_s = [], []
    for _ in range(60):
        jac, metric = rng.normal(size=(5, 6)), rng.normal(size=(6, 6))
        a_s.append(jac @ np.linalg.inv(metric @ metric.T + 0.5 * np.eye(6)) @ jac.T)
        b_s.append(rng.normal(size=5))
    a_s, b_s = np.stack(a_s), np.stack(b_s)
    want = np.stack([_lcp_by_enumeration(a, b) for a, b in zip(a_s, b_s)])
    ok = np.ones((60, 5), bool)
    sweeps = 400  # 40 leave one of these 60 unsolved from a wrong support
    batched = jax.jit(jax.vmap(C._lcp(sweeps)))
    point = jax.jit(C._lcp(sweeps))
    warm = jax.jit(jax.vmap(C._warm_lcp))
    own = np.where(want > 0, rng.uniform(0.5, 2.0, want.shape), 0.0)
    lam, good = (np.asarray(x) for x in warm(a_s, b_s, own, ok))
    assert np.all(good)
    np.testing.assert_allclose(lam, want, rtol=0, atol=1e-10)
    # the same support solve in other programs: equal to rounding (each program fuses the
    # scalar Cholesky its own way)
    np.testing.assert_allclose(np.asarray(batched(a_s, b_s, own, ok)), lam, rtol=1e-13, atol=1e-15)
    swept = np.asarray(jax.jit(jax.vmap(lambda a, b, l, ok: C._pgs(a, b, l, ok, 40)))(a_s, b_s, own, ok))
    same = np.all((swept > 0) == (want > 0), axis=1)
    assert same.sum() > 50
    np.testing.assert_allclose(lam[same], swept[same], rtol=1e-13, atol=1e-15)
    wrong = np.where(want > 0, 0.0, 1.0)  # the other rows: the solution's support only if lam = 0 and b = 0
    assert not np.any(np.asarray(warm(a_s, b_s, wrong, ok)[1]))
    for start in (wrong, np.where(np.arange(60)[:, None] % 2 == 0, own, wrong)):
        lam = np.asarray(batched(a_s, b_s, start, ok))
        np.testing.assert_allclose(lam, want, rtol=0, atol=1e-10)
        alone = np.stack([np.asarray(point(a_s[i], b_s[i], start[i], ok[i])) for i in range(60)])
        np.testing.assert_allclose(lam, alone, rtol=0, atol=1e-13)
    # row 0 left out: the LCP of rows 1-4, lam_0 = 0
    ok[:, 0] = False
    want = np.stack([np.concatenate([[0.0], _lcp_by_enumeration(a[1:, 1:], b[1:])]) for a, b in zip(a_s, b_s)])
    np.testing.assert_allclose(np.asarray(batched(a_s, b_s, np.where(want > 0, 1.0, 0.0) + np.eye(5)[0], ok)), want, rtol=0, atol=1e-10)


def _held_qp_by_enumeration(grad, metric, jac, g):
    """min grad.d + d'Md/2 s.t. g + J d >= 0 (M positive definite): every active set, the lowest
    feasible KKT point whose multipliers are >= 0 (the convex QP's unique minimizer)."""
    import itertools

    n, best = metric.shape[0], None
    for k in range(min(len(g), n) + 1):
        for act in itertools.combinations(range(len(g)), k):
            js = jac[list(act)]
            kkt = np.block([[metric, -js.T], [js, np.zeros((k, k))]])
            sol = np.linalg.lstsq(kkt, np.concatenate([-grad, -g[list(act)]]), rcond=None)[0]
            d, mu = sol[:n], sol[n:]
            if np.all(g + jac @ d >= -1e-10) and np.all(mu >= -1e-10) and np.allclose(kkt @ sol, np.concatenate([-grad, -g[list(act)]]), atol=1e-9):
                val = grad @ d + 0.5 * d @ metric @ d
                best = (val, d) if best is None or val < best[0] - 1e-14 else best
    return best[1]


@pytest.mark.deep  # its programs (the hold step's states, the enumerated reference) are its own
def test_hold_direction_solves_the_held_fingers_problem():
    """Phase 0's step direction (:func:`_hold_direction`: per finger, closed forms, projected
    Gauss-Seidel) against the same proximal problem over the four angles solved independently:
    the Lagrangian's Hessian from nested forward mode over the constraints, numpy's eigh for the
    positive part of the whole 4 x 4 angle block, the QP by enumerating its active sets. At the
    states that closings of random designs (springs, stops) pass through in phase 0. And where no
    contact force couples the angles to the held disc (lam = 0), the six-coordinate direction of
    the later phases (:func:`_proximal_direction`) takes the same step."""
    rng = np.random.default_rng(8)
    k = 24
    stop = np.where(rng.uniform(size=k) < 0.5, rng.uniform(0.2, 0.5, k), NO_STOP)
    d = normalize(gd.Design(base=rng.uniform(2, 14, k), rho=rng.uniform(0.6, 2.0, k), k_a=rng.uniform(0, 0.05, k), k_b=rng.uniform(0, 0.05, k),
                            stop_left=stop, stop_right=np.where(stop < NO_STOP, stop - 0.05, NO_STOP)))
    d = jax.tree_util.tree_map(lambda a: jnp.broadcast_to(jnp.asarray(a, jnp.float64), (k,)), d)
    r = jnp.asarray(rng.uniform(4, 12, k))
    o = C.CompleteOptions()
    q0, _ = jax.vmap(lambda d, r: C.closing_start(d, r, C.default_start(d, r), o))(d, r)
    st = jax.vmap(lambda q: C.closing_init(q, o))(q0)
    step = jax.jit(jax.vmap(lambda st, d, r: C._closing_step(st, d, r, o, C._hold_direction)))  # phase 0's states are kept
    states = []
    for n in range(40):
        st = step(st, d, r)
        if n % 4 == 3:
            states.append(jax.tree_util.tree_map(np.asarray, st))
    st = jax.tree_util.tree_map(lambda *a: np.concatenate(a), *states)
    held = (st.phase == 0) & (st.status == C.RUNNING)
    rows = np.flatnonzero(held)
    st, dd, rr = jax.tree_util.tree_map(lambda a: a[rows], st), jax.tree_util.tree_map(lambda a: np.tile(np.asarray(a), len(states))[rows], d), np.tile(np.asarray(r), len(states))[rows]
    hold = jax.jit(jax.vmap(lambda q, l, h, d, r: C._hold_direction(q, l, h, 0, d, r, o)))
    dq, lam_new, g, present = (np.asarray(x) for x in hold(st.q, st.lam, st.h, dd, rr))
    ref = jax.jit(jax.vmap(lambda q, d, r: C.constraint_derivatives(q, d, r, o)))(st.q, dd, rr)
    hv = np.asarray(jax.vmap(jax.hessian(C.potential_q))(jnp.asarray(st.q), dd))
    gv = np.asarray(jax.vmap(jax.grad(C.potential_q))(jnp.asarray(st.q), dd))
    links_and_stops = [0, 1, 2, 3, 5, 6]  # the palm's gradient has no angle part
    for i in range(rows.size):
        lam_i = np.where(np.asarray(ref.present[i]), st.lam[i], 0.0)
        hl = hv[i][:4, :4] - np.einsum("j,jkl->kl", lam_i, np.asarray(ref.hess[i])[:, :4, :4])
        w, u = np.linalg.eigh(hl)
        metric = np.eye(4) / st.h[i] + (u * np.maximum(w, 0.0)) @ u.T
        keep = [j for j in links_and_stops if ref.present[i][j]]
        want = _held_qp_by_enumeration(gv[i][:4], metric, np.asarray(ref.jac[i])[keep, :4], np.asarray(ref.g[i])[keep])
        np.testing.assert_allclose(dq[i, :4], want, rtol=0, atol=1e-9 * (1 + np.abs(want).max()))
        assert np.all(dq[i, 4:] == 0) and lam_new[i, 4] == 0 and np.all(lam_new[i] >= 0)
    assert rows.size > 100 and np.sum(np.any(lam_new[:, :4] > 0, axis=1)) > rows.size / 4  # contacts that push back
    free = jax.jit(jax.vmap(lambda q, h, d, r: C._proximal_direction(q, jnp.zeros(7), h, 0, d, r, o)))(st.q, st.h, dd, rr)
    zero = hold(st.q, np.zeros_like(st.lam), st.h, dd, rr)
    np.testing.assert_allclose(np.asarray(zero[0]), np.asarray(free[0]), rtol=0, atol=1e-9)
