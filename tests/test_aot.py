"""Exported kernels (gripdesign/_aot.py): same values as the jitted function, one file per key, robust to a bad file.

A small stand-in kernel keeps the compiles cheap; the solver's own exported path is covered by
every test that calls ``analyze`` with concrete inputs against ``analyze_point`` under ``jit``/``vmap``
(tests/test_kernels.py, tests/test_sweep.py).
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import gripdesign as gd
from gripdesign import _aot, _cache


def _kernel(d, r):
    return {"reach": d.base * r + jnp.sin(d.rho), "design": d._replace(l1=d.l1 + r)}


FN = jax.jit(_kernel)


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setattr(_cache, "cache_dir", str(tmp_path))
    monkeypatch.setattr(_aot, "_MEMO", {})
    return tmp_path


def _args(n=4):
    d = gd.Design(*(np.full(n, v, float) for v in (6.0, 1.0, 12.0, 12.0, 0.5, 0, 0, -np.inf, -np.inf, 0, *[np.nan] * 6)))
    return d, np.linspace(4.0, 7.0, n)


def test_exported_call_equals_the_jitted_function(cache):
    d, r = _args()
    got = _aot.call("test.kernel", FN, ("static", 1), d, r)
    want = FN(d, r)
    jax.tree_util.tree_map(lambda a, b: np.testing.assert_array_equal(np.asarray(a), np.asarray(b)), got, want)
    assert isinstance(got["design"], gd.Design)
    files = list((cache / "export").glob("test.kernel-*.jaxexport"))
    assert len(files) == 1
    # another shape or another static value is another entry; the same call is not
    _aot.call("test.kernel", FN, ("static", 1), *_args(8))
    _aot.call("test.kernel", FN, ("static", 2), d, r)
    _aot.call("test.kernel", FN, ("static", 1), d, r)
    assert len(list((cache / "export").glob("*.jaxexport"))) == 3


def test_a_corrupt_entry_is_exported_again(cache):
    d, r = _args()
    _aot.call("test.kernel", FN, "s", d, r)
    (f,) = (cache / "export").glob("*.jaxexport")
    f.write_bytes(b"not an export")
    _aot._MEMO.clear()
    got = _aot.call("test.kernel", FN, "s", d, r)
    np.testing.assert_array_equal(np.asarray(got["reach"]), np.asarray(FN(d, r)["reach"]))
    assert f.stat().st_size > 100 and not list((cache / "export").glob(".tmp-*"))


def test_traced_inputs_and_no_cache_take_the_jitted_path(cache, monkeypatch):
    d, r = _args()
    out = jax.jit(lambda d, r: _aot.call("test.kernel", FN, "s", d, r)["reach"])(d, r)
    np.testing.assert_array_equal(np.asarray(out), np.asarray(FN(d, r)["reach"]))
    g = jax.grad(lambda b: _aot.call("test.kernel", FN, "s", d._replace(base=b), r)["reach"].sum())(d.base)
    np.testing.assert_allclose(np.asarray(g), r)  # d(base * r)/d base
    monkeypatch.setattr(_cache, "cache_dir", None)
    _aot.call("test.kernel", FN, "t", d, r)
    assert not (cache / "export").exists() or not list((cache / "export").glob("*.jaxexport"))


class _Unregistered(NamedTuple):
    x: jnp.ndarray


def test_an_export_that_fails_is_reported_and_still_gives_the_values(cache, monkeypatch):
    """A kernel whose output type was never registered cannot be exported (jax.export refuses the
    pytree): the call falls back to the jitted function with the same values, and ``fallbacks``
    names it with the reason (tests/conftest.py fails the suite on any such kernel)."""
    monkeypatch.setattr(_aot, "_FALLBACKS", {})
    fn = jax.jit(lambda d, r: _Unregistered(d.base * r))
    d, r = _args()
    got = _aot.call("test.unregistered", fn, "s", d, r)
    np.testing.assert_array_equal(np.asarray(got.x), np.asarray(d.base * r))
    assert list(_aot.fallbacks()) == ["test.unregistered"]
    assert "_Unregistered" in _aot.fallbacks()["test.unregistered"]
    assert not list((cache / "export").glob("test.unregistered-*"))


def test_compile_options_reach_xla(cache):
    d, r = _args()
    got = _aot.call("test.kernel", FN, "o", d, r, compile_options={"xla_backend_optimization_level": 0})
    np.testing.assert_allclose(np.asarray(got["reach"]), np.asarray(FN(d, r)["reach"]), rtol=1e-14)
    assert isinstance(got["design"], gd.Design)
    # passed to XLA, not dropped on the way: XLA rejects an option it does not know
    with pytest.raises(Exception, match="xla_no_such_option"):
        _aot.call("test.kernel", FN, "o", d, r, compile_options={"xla_no_such_option": 1})


def test_the_smallest_bucket_compiles_with_its_options(monkeypatch):
    from gripdesign._xla import SMALL_BATCH_OPTIONS, small_batch_options

    gd.analyze(gd.Design(base=6.0, rho=1.0), 8.0)
    options = tuple(sorted(SMALL_BATCH_OPTIONS.items()))
    assert any(k[1] == options for k in _aot._COMPILED)
    monkeypatch.setenv("GRIPDESIGN_XLA_TUNING", "0")  # XLA's defaults, as for the compiler flag
    assert small_batch_options() is None
