"""Settings for the whole test session.

- float64 everywhere (simulation and fitting run in double precision).
- Compiled programs are released after a test when the worker's resident size is above
  ``JAXDRILL_TEST_RELEASE_ABOVE_GB`` (default 1.0; ``jax.clear_caches``): a worker otherwise
  keeps every executable of every module it has run (measured: 4-5 GB resident by the end of
  the fast tier). Releasing only then keeps the many small programs of eager code (one per
  operation and shape) for the next tests, which otherwise compile them again (about 4000
  compilations, 140 s of the fast tier, when every module released). A program needed again
  after a release is read back from the persistent compilation cache (``jaxdrill.cache``,
  which keeps every program). A test that compiles its own large program releases after
  itself (:func:`release_compiled_programs`, tests/test_block_solve.py).
"""

import ctypes
import gc
import os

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


def _resident_bytes() -> int:
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 1 << 62  # unknown: release every time


# resident size above which the programs compiled so far are released, checked after each
# test: the largest growth of one test measured ~0.35 GB, so a worker stays under ~1.4 GB
RELEASE_ABOVE_BYTES = int(float(os.environ.get("JAXDRILL_TEST_RELEASE_ABOVE_GB", "1.0")) * 2**30)


@pytest.fixture(autouse=True)
def _release_when_large():
    yield
    if _resident_bytes() > RELEASE_ABOVE_BYTES:
        release_compiled_programs()
