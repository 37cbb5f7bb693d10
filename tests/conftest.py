import os
import sys
from pathlib import Path

# The persistent XLA cache is on in tests, as for every user (gripdesign/runtime/cache.py):
# one repository-local folder (.jax_cache/, git-ignored; delete it at any time) shared by both
# pytest-xdist workers, the CLI subprocesses, the notebook kernels and the 4-device subprocess,
# all of which inherit this environment.  It used to be opt-in (GRIPDESIGN_TEST_CACHE=1) because
# a cold-cache write aborted the then single-process pytest run inside jax's
# compilation_cache.put_executable_and_time (JAX 0.10.2, a fresh clone).  It did not
# reproduce (a cold single-process run of test_profile.py with the cache wrote that kernel fine);
# JAX turns every Python-level cache failure into a warning, so it was native, most likely the
# resource exhaustion of one process holding every kernel of the suite that crashed XLA without
# any cache too and was fixed by the two workers (commit 55201ed).  gripdesign's cache also
# writes entries atomically and takes no eviction lock; the _cache.py docstring has the analysis.
# GRIPDESIGN_CACHE=0 runs the suite uncached, GRIPDESIGN_CACHE_DIR moves the folder (e.g. a fresh
# temporary one for a cold-cache run).
os.environ.setdefault("GRIPDESIGN_CACHE_DIR", str(Path(__file__).resolve().parents[1] / ".jax_cache"))

# The suite is compile-bound: XLA:CPU's LLVM backend at -O0 compiles the solver's kernels in ~30-45%
# less CPU time (test_gradients.py: 139 s of CPU against 187 s at the default -O2, jaxlib 0.10.2) and
# runs them ~1.4x slower, which the suite's tiny batches never feel. The level changes code generation,
# not floating-point semantics (no fast-math either way): outcomes are identical and values agree to
# ~1e-11 relative. Inherited by every subprocess the suite starts.
# GRIPDESIGN_TEST_OPT=1 runs the suite at XLA's default level instead.
if os.environ.get("GRIPDESIGN_TEST_OPT", "0") != "1" and "xla_backend_optimization_level" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " --xla_backend_optimization_level=0").strip()

# No warm answer server (gripdesign/cli/_server.py) for the suite's CLI subprocesses: each would
# start one in the background. tests/cli/test_server.py switches it on for its own processes.
os.environ.setdefault("GRIPDESIGN_SERVER", "0")

import jax
import pytest

jax.config.update("jax_enable_x64", True)

import gripdesign  # noqa: E402,F401  (turns the cache on before any test compiles)


# --- the two workers' balance ------------------------------------------------------------------
# With ``--dist loadfile`` (README, .ci/run) xdist hands out whole files, by default the files with
# the most *tests* first (its ``--loadscope-reorder``): test_fuzz.py's 478 fast tests went first
# and the compile-heavy files came in alphabetical order, so one worker could be left with a heavy
# file at the end while the other sat idle. Instead the files go out heaviest first (CPU seconds of
# a cold-cache run, benchmarks/README.md "Test suite"), which is longest-processing-time-first
# list scheduling over the two workers; files not named here follow in collection order. Only the
# order changes: every test still runs, in its file's own order.
HEAVY_FIRST = (
    "test_friction_model.py",  # deep: the friction model compiles for minutes
    "test_friction_batched.py",
    "test_friction_gradients.py",
    "test_pad.py",  # deep: friction closings at several mu
    "test_friction_study.py",  # deep: study 8 --quick
    "test_explorer_friction.py",
    "test_min_mu.py",
    "test_shape_grasps.py",  # the shape kernel compiles for minutes (deep)
    "test_batched.py",
    "test_pipeline.py",
    "test_optimize.py",
    "test_complete_analysis.py",
    "test_closing.py",
    "test_complete_model.py",
    "test_readme.py",
    "test_beyond.py",
    "test_equilibrium.py",
    "test_stiffness.py",
    "test_kkt.py",
    "test_profile.py",
    "test_signals.py",  # deep: real explore, Dask, MuJoCo and helper processes under each signal
    "test_explorer_kernels.py",
    "test_server.py",  # mostly waits on its CLI and server processes: better early, beside CPU-bound work, than last
    "test_cache.py",
    "test_properties.py",
    "test_reproduce.py",
    "test_kernels.py",
    "test_gradients.py",
    "test_distributed.py",
    "test_sweep.py",
    "test_explorer.py",
    "test_fuzz.py",
    "test_validate.py",
    "test_asymmetric.py",
    "test_storage.py",
    "test_cli.py",
)


def pytest_configure(config):
    # the controller schedules in the workers' collection order (below), not by test count
    if hasattr(config.option, "loadscopereorder"):
        config.option.loadscopereorder = False


# --- two tiers (the README command in six minutes, every check still run by CI) ---------
# A test marked ``deep`` is a reference check that compiles a program no other test needs (the
# asymmetric solver's jacfwd, its float32 stop search, the complete model's objective programs, the
# reject_collisions search, check_grads of the closed-form kernels) or reruns a whole search for its
# finite differences, or an end-to-end run in processes of its own (the three notebooks' kernels,
# the CLI processes on a cache folder of their own, the explorer in a browser, two first calls at
# once and their server, four host devices, a Dask cluster). Skipping one removes its cost: no core
# test takes its compiles over. The README command runs the core tier and reports each deep test as
# skipped; .ci/run runs the deep tier right after it, on the same warm cache, so CI makes every
# check. ``--tier all`` runs both.
TIERS = ("core", "deep", "all")
DEEP_SKIP = "deep tier: python -m pytest --tier deep (.ci/run runs it after the README command)"


def pytest_addoption(parser):
    parser.addoption("--tier", choices=TIERS, default="core",
                     help="core: every test not marked deep (the default, README.md's command); deep: only those; all: both")


def pytest_collection_modifyitems(session, config, items):
    rank = {name: i for i, name in enumerate(HEAVY_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: a file's tests keep their order
    tier = config.getoption("tier")
    deep = [item.get_closest_marker("deep") is not None for item in items]
    if tier == "deep":
        config.hook.pytest_deselected(items=[item for item, d in zip(items, deep) if not d])
        items[:] = [item for item, d in zip(items, deep) if d]
    elif tier == "core":
        for item, d in zip(items, deep):
            if d:
                item.add_marker(pytest.mark.skip(reason=DEEP_SKIP))


@pytest.fixture(scope="session", autouse=True)
def every_kernel_exports():
    """After the session: no kernel of the suite fell back from its ``jax.export`` to the jitted path.

    A fallback still computes the right values, so no other test notices one; but the kernel is then
    traced again in every process (the complete model's solve pool lost ~2 s per pool size that way,
    its SolveState never registered for serialization)."""
    from gripdesign.runtime import aot as _aot

    yield
    failed = {k: v for k, v in _aot.fallbacks().items() if not k.startswith("test.")}
    assert not failed, f"kernels that could not be exported: {failed}"


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config):
    # An xdist worker used to take 10-12 s to exit after its last test, and the controller waits for
    # its slowest worker: faulthandler dumps showed jax's atexit ``clean_up`` clearing every
    # compilation and staging cache object by object, pytest's final ``gc_collect_harder`` and the
    # interpreter's teardown, each walking the worker's heap of thousands of jaxprs and executables.
    # By now the worker has sent every report and its exit status (xdist's ``workerfinished``, in
    # pytest_sessionfinish) and the fixtures are torn down, so it leaves at once and lets the OS
    # free its memory. Single-process runs exit the ordinary way, and so does a pytest started from
    # inside a worker (it inherits PYTEST_XDIST_WORKER, not xdist's ``workerinput``; its exit status counts).
    if hasattr(config, "workerinput"):
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(0)
