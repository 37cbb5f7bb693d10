import jax
import pytest

import gripdesign as gd

jax.config.update("jax_enable_x64", True)


@pytest.fixture(scope="session")
def point_solver():
    """One jitted single-point analysis shared by every test (one compile per session)."""
    return jax.jit(gd.analyze_point, static_argnames=("options",))
