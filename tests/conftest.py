import os
from pathlib import Path

# A persistent XLA cache shared by the test process, the notebook kernels and the 4-device
# subprocess saves compiles on repeated local runs, but is opt-in (GRIPDESIGN_TEST_CACHE=1):
# on a cold cache, writing one large executable (test_profile's implicit-gradient kernel)
# aborted the whole pytest process inside jax's compilation_cache.put_executable_and_time
# (JAX 0.10.2, fresh-ci of 2026-12-13), which a clean CI run cannot afford.
if os.environ.get("GRIPDESIGN_TEST_CACHE") == "1":
    os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", str(Path(__file__).resolve().parents[1] / ".jax_cache"))
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.5")

import jax

jax.config.update("jax_enable_x64", True)
