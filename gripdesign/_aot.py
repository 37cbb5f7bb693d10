"""Kernels exported ahead of time, so that a warm process skips tracing (issue #19).

The persistent XLA cache (:mod:`gripdesign._cache`) saves the *compilation* of a kernel, but
every new process still traces and lowers it before it can even look the compiled program up:
for the study model's batched analysis that is about 4 s of Python (trace 3.9 s, lower 0.8 s on
2 cores), four times the latency budget of one ``gripdesign analyze``. :func:`call` therefore
keeps, next to the XLA cache, each kernel's ``jax.export`` serialization (StableHLO plus the
input/output pytree structure) under a key made of the kernel's name, its static settings, the
shapes and dtypes of its inputs, the JAX version, the platform and a hash of gripdesign's own
source files (any edit of the package invalidates every entry). A warm call deserializes it
(milliseconds), and its compilation is found in the XLA cache.

Entries are written to a temporary file and published with ``os.replace`` (atomic), so
processes that share the folder (pytest-xdist workers, parallel CLI calls) never read a partial
one; an unreadable entry is re-exported. Anything unusual -- traced inputs (inside ``jit`` or
``grad``), several devices (the batch is sharded), the cache switched off, an export that fails
-- takes the ordinary jitted path, which computes the same values.
"""

from __future__ import annotations

import functools
import hashlib
import os
import tempfile
from pathlib import Path

import jax

from . import _cache

_MEMO: dict = {}  # key -> the jitted call of its export (False: its export failed)
_COMPILED: dict = {}  # (key, compile options) -> the executable compiled with them
_FALLBACKS: dict = {}  # kernel name -> why its export failed (it runs jitted: traced in every process)
_SOURCE_HASH = None
_registered_types: set = set()


def source_hash() -> str:
    """sha256 of every ``gripdesign/*.py`` file (the exported kernels are a function of the code)."""
    global _SOURCE_HASH
    if _SOURCE_HASH is None:
        h = hashlib.sha256()
        for p in sorted(Path(__file__).resolve().parent.glob("*.py")):
            h.update(p.name.encode())
            h.update(p.read_bytes())
        _SOURCE_HASH = h.hexdigest()
    return _SOURCE_HASH


def register_pytrees(*types) -> None:
    """Make the NamedTuple pytrees of the kernels' inputs and outputs serializable (once per type)."""
    from jax import export

    for t in types:
        name = f"gripdesign.{t.__module__.rsplit('.', 1)[-1]}.{t.__name__}"
        if (t, name) in _registered_types:
            continue
        try:
            export.register_namedtuple_serialization(t, serialized_name=name)
        except ValueError:  # already registered (a reloaded module)
            pass
        _registered_types.add((t, name))



def _key(name, static, args) -> str:
    leaves, tree = jax.tree_util.tree_flatten(args)
    h = hashlib.sha256()
    for part in (name, repr(static), str(tree), jax.__version__, jax.default_backend(), source_hash()):
        h.update(part.encode())
        h.update(b"\0")
    for x in leaves:
        h.update(f"{x.shape}{x.dtype}".encode())
    return h.hexdigest()[:40]


def _usable(args) -> bool:
    if _cache.cache_dir is None or jax.device_count() > 1:
        return False
    return not any(isinstance(x, jax.core.Tracer) for x in jax.tree_util.tree_leaves(args))


def _load_or_export(path: Path, fn, args):
    from jax import export

    try:
        return export.deserialize(bytearray(path.read_bytes()))
    except FileNotFoundError:
        pass
    except Exception:  # a corrupt or foreign entry: export anew
        pass
    exp = export.export(fn)(*args)
    _write_atomic(path, exp.serialize())
    return exp


def _write_atomic(path: Path, data: bytes) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=".partial", dir=str(path.parent))
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(data)
            os.replace(tmp, path)
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
    except OSError:
        pass  # a read-only cache: this process just keeps its export in memory


def call(name: str, fn, static, *args, compile_options: dict | None = None):
    """``fn(*args)`` through a cached ``jax.export`` of ``fn`` (a jitted function of array pytrees).

    ``name`` and ``static`` (a hashable value with a stable ``repr``) identify the kernel and the
    static arguments ``fn`` closes over. ``compile_options`` (XLA debug options, e.g.
    ``{"xla_backend_optimization_level": 0}``) compile the exported kernel with those settings; they
    are part of the XLA cache's key. Falls back to ``fn(*args)`` wherever export cannot be used.
    """
    if not _usable(args):
        return fn(*args)
    key = _key(name, static, args)
    run = _MEMO.get(key)
    if run is None:
        try:
            exp = _load_or_export(Path(_cache.cache_dir) / "export" / f"{name}-{key}.jaxexport", fn, args)
            # jitted: an eager ``exp.call`` dispatched its primitive anew on every call, 1.5-2.9 ms
            # a call more than the jitted function against at most 0.33 ms (benchmarks/README.md
            # "Kernel calls"), and a closing pool makes hundreds of calls
            run = jax.jit(exp.call)
        except Exception as e:  # export unsupported here: the jitted path (same values, traced anew in every process)
            _FALLBACKS[name] = f"{type(e).__name__}: {e}"
            run = False
        _MEMO[key] = run
    if run is False:
        return fn(*args)
    if not compile_options:
        return run(*args)
    ckey = (key, tuple(sorted(compile_options.items())))
    compiled = _COMPILED.get(ckey)
    if compiled is None:
        compiled = _COMPILED[ckey] = run.lower(*args).compile(compiler_options=dict(compile_options))
    return compiled(*args)


def fallbacks() -> dict:
    """{kernel name: the error} of every kernel whose export failed in this process.

    Such a kernel still gives the right values (the jitted path), but a warm process traces it
    again: an input or output type left out of :func:`register_pytrees` silently cost the complete
    model's solve pool ~2 s per pool size in every process until a test checked this list.
    """
    return dict(_FALLBACKS)


class Kernel:
    """A jitted function called through :func:`call` (its name and static settings make the key)."""

    def __init__(self, name: str, static, fn):
        self.name, self.static, self.fn = name, static, fn

    def __call__(self, *args):
        return call(self.name, self.fn, self.static, *args)


def kernel_factory(factory):
    """Decorator for an ``lru_cache``-style factory ``factory(*static) -> jitted function``.

    The factory's result is wrapped in a :class:`Kernel` keyed by the factory's name and its
    arguments, so that a warm process loads its export instead of tracing it.
    """

    @functools.lru_cache(maxsize=None)
    def make(*static):
        return Kernel(f"{factory.__module__.rsplit('.', 1)[-1]}.{factory.__name__}", static, factory(*static))

    make.__doc__ = factory.__doc__
    make.__name__ = factory.__name__
    return make
