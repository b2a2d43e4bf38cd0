"""The persistent compilation cache: compiled simulations kept on disk between processes.

JAX compiles every new program shape (a string of N elements, a drive with K knots, a solver
setting) with XLA, which takes seconds to tens of seconds on a small CPU; the same program in a
new process is compiled again. JAX's persistent compilation cache stores the compiled
executables on disk and reads them back in a later process. Tracing the Python program to find
the cache key would still take about 4 s for a simulation, so :func:`jaxdrill.simulate` also
keeps its traced programs in the same folder (``jaxdrill-exports``, :mod:`jaxdrill._export`;
off alone with ``JAXDRILL_EXPORTS=0``): a second process neither traces nor compiles the solve.
jaxdrill switches both on at import, for the whole process:

- directory: ``$JAXDRILL_CACHE_DIR``, else ``$XDG_CACHE_HOME/jaxdrill/jax``, else
  ``~/.cache/jaxdrill/jax``;
- off: ``JAXDRILL_CACHE=0`` (or ``off``/``false``/``no``);
- left alone when JAX is already told where to cache (``JAX_COMPILATION_CACHE_DIR`` or
  ``jax.config.jax_compilation_cache_dir`` set by the user);
- executables that took at least ``JAXDRILL_CACHE_MIN_COMPILE_S`` (default 0: all) to
  compile are written, so the many small programs of one run are kept too (building the
  63-element benchmark model runs ~70 of them, each under 0.05 s: 3.2-3.7 s in a new process
  with a threshold of 0.05 s or more, 0.9-1.1 s with 0, measured 2026-12-18); when the
  ``filelock`` package is installed the folder is bounded to ``JAXDRILL_CACHE_MAX_BYTES``
  (default 2 GiB; least recently used entries go), else it grows until cleared.

Programs with host callbacks (``jax.debug.print``, diffrax's progress meter) are never
written by JAX, which is why :func:`jaxdrill.simulate` draws its progress bar between
segments of the solve instead of from inside it. ``jaxdrill cache`` prints the state and
``jaxdrill cache --clear`` empties the folder. Settings are applied through JAX's environment
variables before JAX is imported, or through ``jax.config`` when it already is (then they
only take effect if JAX has not compiled anything yet: import jaxdrill first).
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import sys
from pathlib import Path

__all__ = ["configure", "settings", "status", "directory", "clear", "OFF_VALUES"]

OFF_VALUES = ("0", "off", "false", "no")
MIN_COMPILE_S = 0.0
MAX_BYTES = 2 * 1024**3

_state = {"enabled": False, "directory": None, "reason": ""}


def directory() -> Path:
    """The cache folder jaxdrill uses (whether or not it is enabled)."""
    own = os.environ.get("JAXDRILL_CACHE_DIR")
    if own:
        return Path(own).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "jaxdrill" / "jax"


def _set(option: str, value) -> None:
    """A JAX option: its environment variable before JAX is imported, jax.config after."""
    if "jax" in sys.modules:
        import jax

        jax.config.update(option, value)
    else:
        os.environ[option.upper()] = str(value)


def configure() -> None:
    """Switch the persistent compilation cache on (see the module docstring)."""
    if os.environ.get("JAXDRILL_CACHE", "").strip().lower() in OFF_VALUES:
        _state.update(enabled=False, directory=None, reason="JAXDRILL_CACHE is off")
        return
    user = os.environ.get("JAX_COMPILATION_CACHE_DIR")
    if not user and "jax" in sys.modules:
        import jax

        user = jax.config.jax_compilation_cache_dir
    if user:
        _state.update(enabled=True, directory=str(user),
                      reason="the user's own JAX cache directory")
        return
    path = directory()
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as e:  # read-only home, a file in the way: run without the cache
        _state.update(enabled=False, directory=None, reason=f"cannot create {path}: {e}")
        return
    _set("jax_compilation_cache_dir", str(path))
    _set("jax_persistent_cache_min_compile_time_secs",
         float(os.environ.get("JAXDRILL_CACHE_MIN_COMPILE_S", MIN_COMPILE_S)))
    if importlib.util.find_spec("filelock") is not None:  # JAX's LRU eviction needs it
        _set("jax_compilation_cache_max_size",
             int(os.environ.get("JAXDRILL_CACHE_MAX_BYTES", MAX_BYTES)))
    _state.update(enabled=True, directory=str(path), reason="set by jaxdrill at import")


def settings() -> dict:
    """Whether the cache is on, its folder and why, without reading the folder."""
    return dict(_state)


def status() -> dict:
    """Whether the cache is on, its folder, why, and its size on disk [bytes]."""
    out = dict(_state)
    d = out["directory"]
    files = [f for f in Path(d).rglob("*") if f.is_file()] if d and Path(d).is_dir() else []
    kept = [f for f in files if f.parent.name == "jaxdrill-exports" and f.suffix == ".bin"]
    out["entries"] = len(files) - 2 * len(kept)  # compiled programs (and JAX's own files)
    out["traced_programs"] = len(kept)
    out["bytes"] = int(sum(f.stat().st_size for f in files))
    return out


def clear() -> int:
    """Delete the cache folder's contents; returns the number of entries removed."""
    d = _state["directory"] or str(directory())
    p = Path(d)
    if not p.is_dir():
        return 0
    n = 0
    for f in p.iterdir():
        if f.is_dir():
            shutil.rmtree(f, ignore_errors=True)
        else:
            f.unlink(missing_ok=True)
        n += 1
    return n
