"""The batched route: kernels compiled ahead, closings and solves in task pools (gripdesign/models/complete/batched.py)."""

import jax
import numpy as np
import pytest

import gripdesign as gd
from gripdesign.models.complete import analysis as C
from gripdesign.models.complete import batched as bt
from gripdesign.models.complete import closing as cl
from gripdesign.models.complete import kkt as kk
from gripdesign.models.complete import seeds as sd
from gripdesign.models.complete.options import CompleteOptions

from complete_cases import batch, flat  # noqa: F401  (batch: a fixture)


@pytest.mark.deep
def test_background_compiles_are_the_kernels_called_and_change_no_value(monkeypatch):
    """prepare_kernels compiles, in a background thread, kernels of shapes the batch then calls
    (none wasted on these 12 random points), and the answers equal those of the ordinary path bit
    for bit: the same programs, compiled elsewhere."""
    from gripdesign.runtime import aot as _aot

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
    assert kernels == sorted(["batched._closing_init_kernel", "batched._rest_check_kernel", "batched._evaluate_kernel"]
                             + ["batched._closing_burst_kernel"] * 2 + ["batched._solve_burst_kernel", "batched._seed_kernel"])
    assert all(called for _, called in _aot.prepared().values())
    jax.tree_util.tree_map(np.testing.assert_array_equal, answers[1], answers[0])


def test_pools_take_each_closing_and_solve_through_its_own_steps(batch, monkeypatch):
    """The batched path runs closings and active-set solves in task pools (refilled between
    bursts, the tail in a smaller pool): each task must end where its own loop ends alone.

    8 lanes for 16 closings and some 30 solves: every lane is refilled, with the batch's own
    compiled bursts (the smallest pool size). Run again as a queue (:func:`queue_advance`, the
    largest pool's route), the same 8 lanes take the same steps, to the same ends to rounding
    (another program: the steps' small solves, written on scalars, round as each program fuses them).
    """
    lanes, burst = (8,), bt.BURST
    a, _, design, radius = batch
    d, r = flat(design, radius)
    o = CompleteOptions()
    ref = jax.jit(jax.vmap(lambda d, r, s: cl.closing(d, r, s, o)))(d, r, a.start)
    q0, ok = jax.vmap(lambda d, r, s: cl.closing_start(d, r, s, o))(d, r, a.start)
    init = jax.tree_util.tree_map(np.asarray, jax.vmap(lambda q: cl.closing_init(q, o))(q0))
    ended = bt.closings(d, r, init, o, lanes=lanes, burst=burst)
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
    monkeypatch.setattr(bt, "QUEUE_MIN_LANES", lanes[0])
    drains, real = [], bt.run_pool

    def spy(*args, queue=None, **kw):
        if queue is not None:
            queue = (lambda *x, k=queue[0]: drains.append(bool(x[-2])) or k(*x), queue[1])
        return real(*args, queue=queue, **kw)

    monkeypatch.setattr(bt, "run_pool", spy)
    queued = bt.closings(d, r, init, o, lanes=lanes, burst=burst)
    assert False in drains and True in drains
    np.testing.assert_array_equal(queued.status, ended.status)
    assert np.all(np.abs(queued.k - ended.k) <= 1) and np.all(queued.status[queued.k != ended.k] == gd.ClosingStatus.REST)
    assert np.all(np.abs(queued.q - ended.q).max(axis=1) <= np.where(queued.k != ended.k, 1e-8, 1e-9))
    # the active-set solves from the study's seeds
    study = gd.analyze(design, radius).equilibria
    q, lam, act, pres = (np.asarray(x) for x in jax.vmap(lambda e: sd.study_seeds(e, o))(study))
    i, j = np.nonzero(pres)
    d_t, r_t = jax.tree_util.tree_map(lambda f: f[i], d), r[i]
    z_ref, act_ref = jax.jit(jax.vmap(lambda q, l, a, d, r: kk.active_set_solve(q, l, a, d, r, o)))(q[i, j], lam[i, j], act[i, j], d_t, r_t)
    monkeypatch.undo()
    st = bt.solves(d_t, r_t, kk.solve_init(q[i, j], lam[i, j], act[i, j]), o, lanes=lanes)
    monkeypatch.setattr(bt, "QUEUE_MIN_LANES", lanes[0])
    monkeypatch.setattr(bt, "run_pool", spy)
    assert st.done.all() and i.size > 10
    np.testing.assert_array_equal(st.active, np.asarray(act_ref))
    np.testing.assert_allclose(st.z, np.asarray(z_ref), rtol=0, atol=1e-12)
    drains.clear()
    queued = bt.solves(d_t, r_t, kk.solve_init(q[i, j], lam[i, j], act[i, j]), o, lanes=lanes)
    assert False in drains and True in drains and queued.done.all()
    np.testing.assert_array_equal(queued.active, st.active)
    np.testing.assert_allclose(queued.z, st.z, rtol=0, atol=1e-12)
