"""How a batch of closings is stepped: the C engine's threaded ``mujoco.rollout`` or MJX.

An engine takes the compiled models of every case, the indices of those still running, their
physics states (time, qpos, qvel) and the motor's control over the next ``nstep`` steps (the
same tension ramp for every case: they all started at t = 0), and returns every step's state of
the running cases. It knows no hand:
:mod:`.closing` decides what the states mean.
"""

from __future__ import annotations

import os
from typing import NamedTuple

import numpy as np


def default_threads(n: int) -> int:
    """The CPUs this process may use, at most ``n``."""
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return max(1, min(cpus, n))


class Trajectory(NamedTuple):
    """Every step's state of a batch: ``time`` (n, nstep), ``qpos`` (n, nstep, nq), ``qvel`` (n, nstep, nv)."""

    time: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray


class RolloutEngine:
    """``mujoco.rollout``: the C engine, one model per case, ``threads`` threads (default: the CPUs)."""

    name = "rollout"

    def __init__(self, threads: int | None = None):
        self.threads = threads
        self._pool = None
        self._datas = None

    def run(self, models, idx, time, qpos, qvel, control, qfrc=None) -> Trajectory:
        """``nstep = len(control)`` steps of the cases ``idx`` (n of them) of ``models`` from
        (time (n,), qpos (n, nq), qvel (n, nv)); ``control`` (nstep, nu) the motor's, the same for
        every case, or (n, nstep, nu) one per case; ``qfrc`` (n, nstep, nv) applied generalized forces, or None."""
        import mujoco
        from mujoco import rollout

        models = [models[i] for i in idx]
        n, nq, nv = len(models), qpos.shape[1], qvel.shape[1]
        threads = self.threads or default_threads(n)
        if self._pool is None or self._pool_threads != threads:
            self.close()
            self._pool, self._pool_threads = rollout.Rollout(nthread=threads), threads
            self._datas = [mujoco.MjData(models[0]) for _ in range(threads)]
        state0 = np.concatenate([np.asarray(time, float)[:, None], qpos, qvel], axis=1)
        ctrl = np.asarray(control, float)
        ctrl = ctrl[None, :, :] if ctrl.ndim == 2 else ctrl
        spec = int(mujoco.mjtState.mjSTATE_CTRL)
        if qfrc is not None:
            ctrl = np.concatenate([np.broadcast_to(ctrl, (n,) + ctrl.shape[1:]), qfrc], axis=2)
            spec |= int(mujoco.mjtState.mjSTATE_QFRC_APPLIED)
        state, _ = self._pool.rollout(list(models), self._datas, state0, ctrl, control_spec=spec, nstep=ctrl.shape[1])
        return Trajectory(state[:, :, 0], state[:, :, 1:1 + nq], state[:, :, 1 + nq:1 + nq + nv])

    def close(self):
        if self._pool is not None:
            self._pool.close()
            self._pool = None


class MjxEngine:
    """MJX (MuJoCo in JAX): every case's model stacked along one batch axis, ``jax.vmap`` of
    ``mjx.step`` under a ``lax.scan`` of ``nstep`` steps, compiled once per batch and nstep. The
    whole batch is stepped every chunk (a finished case repeats a running one's state, and its
    result is dropped), so that the shapes, and the compiled program, stay the same."""

    name = "mjx"

    def __init__(self):
        self._key = None
        self._fn = None
        self._batched = None
        self._data0 = None
        self._tree = self._axes = None

    def _prepare(self, models):
        import jax
        import jax.numpy as jnp
        from mujoco import mjx

        key = id(models)
        if key == self._key:
            return
        ms = [mjx.put_model(m) for m in models]
        leaves0, tree = jax.tree_util.tree_flatten(ms[0])
        all_leaves = [jax.tree_util.tree_flatten(m)[0] for m in ms]
        stacked, axes = [], []
        for i, leaf in enumerate(leaves0):
            vals = [lv[i] for lv in all_leaves]
            same = all(np.array_equal(np.asarray(v), np.asarray(leaf)) for v in vals[1:]) if hasattr(leaf, "shape") else True
            stacked.append(leaf if same else jnp.stack([jnp.asarray(v) for v in vals]))
            axes.append(None if same else 0)
        self._batched = jax.tree_util.tree_unflatten(tree, stacked)
        self._data0 = mjx.make_data(ms[0])
        self._tree, self._axes = tree, tuple(axes)
        self._key = key

    def run(self, models, idx, time, qpos, qvel, control, qfrc=None) -> Trajectory:
        """As :meth:`RolloutEngine.run`."""
        import jax.numpy as jnp

        self._prepare(models)
        n = len(models)
        rows = np.zeros(n, int)  # every case of the batch steps the state of a running one
        rows[idx] = np.arange(len(idx))
        control = np.asarray(control, float)
        per_case = control.ndim == 3
        self._fn = _mjx_program(self._tree, self._axes, per_case)
        qf = np.zeros((len(idx), control.shape[-2], qvel.shape[1])) if qfrc is None else qfrc
        t, q, v = self._fn(self._batched, self._data0, jnp.asarray(time[rows]), jnp.asarray(qpos[rows]), jnp.asarray(qvel[rows]),
                           jnp.asarray(control[rows] if per_case else control), jnp.asarray(qf[rows]))
        return Trajectory(np.asarray(t)[idx], np.asarray(q)[idx], np.asarray(v)[idx])

    def close(self):
        self._key = self._fn = self._batched = self._data0 = None


_MJX_PROGRAMS: dict = {}


def _mjx_program(tree, axes: tuple, per_case: bool = False):
    """The jitted batched chunk of MJX steps for models of this structure (cached: one per structure, batch axes and
    control layout: ``per_case`` controls (n, nstep, nu), else one (nstep, nu) for every case)."""
    import jax
    from mujoco import mjx

    key = (tree, axes, per_case)
    if key not in _MJX_PROGRAMS:
        in_axes = jax.tree_util.tree_unflatten(tree, list(axes))

        def one(model, data0, t, q, v, ctrl, qfrc):
            def step(d, cf):
                new = mjx.step(model, d.replace(ctrl=cf[0], qfrc_applied=cf[1]))
                new = jax.tree_util.tree_map(lambda a, b: a.astype(b.dtype), new, d)  # x64: keep the carry's integer dtypes
                return new, (new.time, new.qpos, new.qvel)

            d = data0.replace(time=t, qpos=q, qvel=v)
            return jax.lax.scan(step, d, (ctrl, qfrc))[1]

        _MJX_PROGRAMS[key] = jax.jit(jax.vmap(one, in_axes=(in_axes, None, 0, 0, 0, 0 if per_case else None, 0)))
    return _MJX_PROGRAMS[key]


#: The engines by name; the default is the faster on this CPU (docs/dynamics.md).
ENGINES = {"rollout": RolloutEngine, "mjx": MjxEngine}
DEFAULT_ENGINE = "rollout"


def get_engine(engine, threads: int | None = None):
    """An engine object from its name (or the object itself); ``ValueError`` for an unknown name or a missing MJX."""
    if not isinstance(engine, str):
        return engine
    if engine not in ENGINES:
        raise ValueError(f"invalid engine: must be one of {sorted(ENGINES)} (got {engine!r})")
    if engine == "mjx":
        try:
            __import__("mujoco.mjx")
        except ImportError:
            raise ValueError("invalid engine: 'mjx' needs the package mujoco-mjx (pip install mujoco-mjx)") from None
        return MjxEngine()
    return RolloutEngine(threads)
