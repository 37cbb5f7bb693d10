r"""A compass (coordinate pattern) search, for the objectives that have no useful gradient.

Piecewise-constant objectives (a bisection's answer: the safe closing speed, the smallest mu)
cannot be climbed by gradient ascent. The search runs in box-normalized variables
u in [0, 1]^n: from each of ``starts`` random points (``seed``) every step scores the 2n
neighbours u +- h e_i (clipped to the box) of every live start in one call, moves a start to its
best neighbour when that is strictly better, and halves its h otherwise (h starts at ``step``);
it stops after ``steps`` steps or when every h is below ``min_step``. A scored point is cached
(keyed by :func:`point_key`), never scored twice.
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import numpy as np

#: First and smallest compass step (box-normalized units).
COMPASS_STEP, COMPASS_MIN_STEP = 0.25, 0.03


class Compass(NamedTuple):
    """A finished :func:`compass_search`: the starts ``u0`` and the final points ``u`` (starts, n),
    their scores ``best``, steps ``h``, the best score after each step (``history``), the steps
    taken, the number of points scored (``evaluations``), and whether every step fell below the
    smallest (``converged``)."""

    u0: np.ndarray
    u: np.ndarray
    best: np.ndarray
    h: np.ndarray
    history: list
    steps: int
    evaluations: int
    converged: bool


def point_key(u) -> tuple:
    """The cache key of a box-normalized point."""
    return tuple(np.round(u, 9))


def compass_search(score: Callable, n: int, *, starts: int, steps: int, seed: int = 0, step: float = COMPASS_STEP,
                   min_step: float = COMPASS_MIN_STEP, progress=None) -> Compass:
    """Maximize ``score(us (k, n)) -> (k,)`` over [0, 1]^n (module docstring); ``score`` is called
    once per step on the points not scored before. ``progress(step, best score, evaluations)``."""
    cache: dict = {}

    def evaluate(us):
        keys = [point_key(u) for u in us]
        new = sorted({k for k in keys if k not in cache})
        if new:
            for k, v in zip(new, score(np.array(new))):
                cache[k] = float(v)
        return np.array([cache[k] for k in keys])

    u0 = np.random.default_rng(seed).uniform(size=(starts, n))
    u, best = u0.copy(), evaluate(u0)
    h = np.full(starts, float(step))
    eye = np.concatenate([np.eye(n), -np.eye(n)])
    history, done = [], 0
    for k in range(steps):
        live = np.flatnonzero(h >= min_step)
        if live.size == 0:
            break
        nb = np.clip(u[live, None, :] + h[live, None, None] * eye[None], 0.0, 1.0)  # (live, 2n, n)
        vals = evaluate(nb.reshape(-1, n)).reshape(live.size, -1)
        j = np.argmax(vals, axis=1)
        better = vals[np.arange(live.size), j] > best[live]
        u[live[better]], best[live[better]] = nb[better, j[better]], vals[better, j[better]]
        h[live[~better]] *= 0.5
        done = k + 1
        history.append(float(np.max(best)))
        if progress is not None:
            progress(done, float(np.max(best)), len(cache))
    return Compass(u0, u, best, h, history, done, len(cache), bool(np.all(h < min_step)))
