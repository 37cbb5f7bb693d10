"""The compass search (gripdesign/drivers/optimize/compass.py) on functions whose maximum is known."""

import numpy as np

from gripdesign.drivers.optimize.compass import compass_search, point_key


def test_finds_the_maximum_of_a_concave_function_and_scores_each_point_once():
    c = np.array([0.3, 0.7, 0.55])
    seen = []

    def score(us):
        seen.extend(point_key(u) for u in us)
        return -np.sum((us - c) ** 2, axis=1)

    res = compass_search(score, 3, starts=3, steps=60, seed=1, min_step=0.005)
    assert len(seen) == len(set(seen)) == res.evaluations
    assert res.converged
    best = res.u[np.argmax(res.best)]
    assert np.max(np.abs(best - c)) <= 0.01  # within twice the smallest step of the true maximum
    assert res.history == sorted(res.history)  # the best score never falls


def test_a_step_limit_and_a_plateau():
    # a plateau: no neighbour is strictly better, so every step halves h and the starts never move
    res = compass_search(lambda us: np.zeros(len(us)), 2, starts=2, steps=3, seed=0)
    assert res.steps == 3 and not res.converged
    assert np.array_equal(res.u, res.u0) and np.allclose(res.h, 0.25 / 8)
