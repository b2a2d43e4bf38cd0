"""Settings for the whole test session.

- float64 everywhere (simulation and fitting run in double precision).
- Compiled programs are released after each test module (``jax.clear_caches``): a worker
  otherwise keeps every executable of every module it has run (measured: 4-5 GB resident by
  the end of the fast tier). A program needed again in a later module is read back from the
  persistent compilation cache (``jaxdrill.cache``) instead of compiled again. A module whose
  tests each compile their own large program (tests/test_block_solve.py) releases after every
  test (:func:`release_compiled_programs`).
"""

import ctypes
import gc

import jax
import pytest

jax.config.update("jax_enable_x64", True)

def _malloc_trim():
    """Hand freed heap pages back to the system (glibc), so the resident size really falls."""
    try:
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):  # not glibc: the memory is still reused by the process
        pass


def release_compiled_programs():
    """Drop every compiled program and staging cache of this process and return the memory."""
    jax.clear_caches()
    gc.collect()
    _malloc_trim()


@pytest.fixture(scope="module", autouse=True)
def _release_after_module():
    yield
    release_compiled_programs()
