"""Strict test configuration (cf. diffrax ``test/conftest.py``).

* float64 everywhere unless a test asks for float32 explicitly (the library itself never
  changes global JAX config; tests may);
* implicit rank promotion is an error, so a silent ``(3,) + (3, 1)`` broadcast in library
  code fails loudly instead of producing a (3, 3) array.
"""

import jax
import numpy as np
import pytest

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_rank_promotion", "raise")


@pytest.fixture
def rng():
    """A fresh, seeded NumPy generator per test (reproducible, independent of order)."""
    return np.random.default_rng(20210918)


@pytest.fixture(autouse=True, scope="module")
def _release_compiled_programs():
    """After each test module, drop the compiled programs if the process holds a third of
    the kernel's memory-mapping limit (``quadjax.core._resources``): the suite compiles
    thousands of programs, and past the limit XLA's next compile segfaults."""
    yield
    from quadjax.core._resources import release_if_near_limit

    release_if_near_limit(1 / 3, force=True)
