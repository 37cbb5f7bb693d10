import os
from pathlib import Path

# One persistent XLA cache for the whole run: the notebook kernel and the 4-device
# subprocess reuse what the test process compiled (same functions, same shapes).
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", str(Path(__file__).resolve().parents[1] / ".jax_cache"))
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.5")

import jax

jax.config.update("jax_enable_x64", True)


