"""One XLA setting for CPU, applied when jaxdrill is imported (before JAX starts its backend).

XLA on CPU executes a program as a sequence of "thunks", one per fused operation, dispatched by
a runtime at roughly 0.1 µs each. A ``while`` loop (``lax.scan``, ``lax.while_loop``, the
diffrax step loop) is compiled into a single call only when one of its iterations touches less
than ``xla_cpu_small_while_loop_byte_threshold`` bytes (1 KiB by default); otherwise each
operation of each iteration is dispatched separately. One implicit step of a 20-element string is
a few hundred small operations, so the time-stepping loop was dominated by dispatch: measured on
the 2-core development machine (``experiments/benchmarks/xla_threshold.py``), the raised limit
makes a 20-element simulation about 7x faster and its reverse-mode gradient about 10x faster;
large vmapped batches gain less (1.2-1.6x at 64-512 scenarios), none measured slower.

The limit is raised for this process unless the user has chosen it (``XLA_FLAGS`` already names
``xla_backend_extra_options``) or set ``JAXDRILL_KEEP_XLA_FLAGS=1``. It only takes effect if
JAX has not yet created its CPU backend; :func:`status` says whether it did.
"""

from __future__ import annotations

import os
import sys
import warnings

KEY = "xla_cpu_small_while_loop_byte_threshold"
# bytes per loop iteration below which XLA:CPU compiles a loop into one call; large enough for
# forward-mode Jacobians of a few tens of parameters through the step loop
THRESHOLD = 1_000_000_000

_state = {"applied": False, "reason": ""}


def _backend_started() -> bool:
    if "jax" not in sys.modules:  # JAX not imported: no backend (and no import of it here)
        return False
    try:
        from jax._src import xla_bridge

        return bool(xla_bridge.backends_are_initialized())
    except Exception:  # private API moved: assume not started (the flag may then be ignored)
        return False


def configure() -> None:
    """Add the loop-hoisting limit to ``XLA_FLAGS`` (see the module docstring)."""
    flags = os.environ.get("XLA_FLAGS", "")
    if os.environ.get("JAXDRILL_KEEP_XLA_FLAGS", "") not in ("", "0"):
        _state["reason"] = "JAXDRILL_KEEP_XLA_FLAGS is set"
        return
    if "xla_backend_extra_options" in flags:
        _state["reason"] = "XLA_FLAGS already sets xla_backend_extra_options"
        _state["applied"] = KEY in flags
        return
    if _backend_started():
        _state["reason"] = "JAX's backend was started before jaxdrill was imported"
        warnings.warn(
            "jaxdrill: JAX ran a computation before jaxdrill was imported, so the XLA setting "
            "that makes CPU simulations several times faster was not applied. Import jaxdrill "
            f"first, or set XLA_FLAGS=--xla_backend_extra_options={KEY}={THRESHOLD}.",
            RuntimeWarning, stacklevel=3)
        return
    os.environ["XLA_FLAGS"] = f"{flags} --xla_backend_extra_options={KEY}={THRESHOLD}".strip()
    _state["applied"] = True
    _state["reason"] = "added to XLA_FLAGS at import"


def status() -> dict:
    """Whether the loop-hoisting limit is in effect for this process, and why (or why not)."""
    return dict(_state, xla_flags=os.environ.get("XLA_FLAGS", ""))
